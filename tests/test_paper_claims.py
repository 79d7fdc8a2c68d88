"""The paper's claims, checked on full-horizon runs with the shipped defaults.

What holds is asserted; what does not hold is asserted too, as the finding the reports and
docs state (docs/controllers.md, the scenarios' report notes): if one of those flips, the
notes must change with it. The full runs are the session's shared ones
(``cases.shipped_runs``: the same runs the pinned metrics and README's tables check).
"""

from __future__ import annotations

import numpy as np
import pytest
from cases import shipped_runs

from mmctrl.studies.experiment import run_controller
from mmctrl.studies.scenario import load_scenario

pytestmark = pytest.mark.slow  # full horizons of Case A and Case B


@pytest.fixture(scope="module")
def case_a() -> dict:  # type: ignore[type-arg]
    return shipped_runs("case-a", ["hsmnn", "bsc"])


@pytest.fixture(scope="module")
def case_b() -> dict:  # type: ignore[type-arg]
    return shipped_runs("case-b", ["ctc", "nn", "smnn", "hsmnn"])


def m(results: dict, name: str, key: str) -> float:  # type: ignore[type-arg]
    return float(results[name].metrics[key])


def test_case_a_hsmnn_has_lower_position_and_velocity_sse_than_bsc(case_a: dict) -> None:  # type: ignore[type-arg]
    assert all(r.status == "ok" for r in case_a.values())
    assert m(case_a, "hsmnn", "sse_position") < m(case_a, "bsc", "sse_position")
    assert m(case_a, "hsmnn", "sse_velocity") < m(case_a, "bsc", "sse_velocity")
    # and it settles: the final overall position error is small after the 0.5 s change
    assert m(case_a, "hsmnn", "final_position_error") < 1e-2


def test_case_a_effort_claim_does_not_hold(case_a: dict) -> None:  # type: ignore[type-arg]
    """Reported finding: HSMNN spends more effort than BSC (it holds the unmodelled payload)."""
    assert m(case_a, "hsmnn", "effort") > m(case_a, "bsc", "effort")


def test_case_b_hsmnn_tracks_velocity_best_and_ends_closest(case_b: dict) -> None:  # type: ignore[type-arg]
    assert all(r.status == "ok" for r in case_b.values())
    others = ("ctc", "nn", "smnn")
    for other in others:
        assert m(case_b, "hsmnn", "sse_velocity") < m(case_b, other, "sse_velocity"), other
        assert (
            m(case_b, "hsmnn", "final_position_error")
            <= m(case_b, other, "final_position_error") * 1.0 + 1e-9
        ), other
    assert m(case_b, "hsmnn", "sse_position") < m(case_b, "ctc", "sse_position")


def test_case_b_position_sse_claim_and_its_trade_off(case_b: dict) -> None:  # type: ignore[type-arg]
    """Reported finding: NN has a lower position SSE than HSMNN; tighter velocity tracking
    (larger k_v) lowers HSMNN's velocity SSE and raises its position SSE."""
    assert m(case_b, "nn", "sse_position") < m(case_b, "hsmnn", "sse_position")
    scenario = load_scenario("case-b")
    loose = run_controller(scenario.with_value("controllers.hsmnn.k_v", 2.0), "hsmnn").metrics
    tight = run_controller(scenario.with_value("controllers.hsmnn.k_v", 40.0), "hsmnn").metrics
    assert tight["sse_velocity"] < loose["sse_velocity"]
    assert tight["sse_position"] > loose["sse_position"]


def test_case_a_comparison_replay_is_small_self_contained_and_moves(
    case_a: dict,  # type: ignore[type-arg]
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """The replay of the full 20 s Case A comparison: < 20 MB, no remote loads, and in a real
    browser the HSMNN robot (red) is drawn and is elsewhere at two animation times."""
    import re

    from conftest_viz import OFFLINE_FLAGS, centroid, red_mask, screenshot

    from mmctrl.viz.runs import replay_results

    folder = tmp_path_factory.mktemp("replay")
    path = replay_results(case_a, folder / "case-a.html")
    assert path.stat().st_size < 20e6
    page = path.read_text(encoding="utf-8")
    remote = r"""<(script|link|img|iframe)\b[^>]*\b(src|href)\s*=\s*["']?\s*(https?:)?//"""
    assert not re.search(remote, page, re.I)
    early = screenshot(f"{path.as_uri()}#t=1", folder / "t1.png", extra=OFFLINE_FLAGS)
    late = screenshot(f"{path.as_uri()}#t=12", folder / "t12.png", extra=OFFLINE_FLAGS)
    m0, m1 = red_mask(early), red_mask(late)
    assert m0.sum() > 100 and m1.sum() > 100, (m0.sum(), m1.sum())
    assert float(np.linalg.norm(centroid(m0) - centroid(m1))) > 20.0
