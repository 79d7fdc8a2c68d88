"""Every metric of the shipped scenarios, pinned to the values the code gave before the
kernel refactor (issue 13): a refactor of the fast path must leave them bit for bit.

The values were printed with ``repr`` from ``run_scenario`` on the unmodified code (the
default path: compiled when numba imports). HSMNN's adaptation amplifies a last-bit
difference, so anything short of equality means the arithmetic changed.
"""

from __future__ import annotations

import pytest

from mmctrl import load_scenario, run_scenario

KEYS = ("sse_position", "sse_velocity", "effort", "final_position_error", "status")

PINNED = {
    "case-a": {
        "hsmnn": (
            20.97562755331229,
            12.261546872504393,
            7189.243721436513,
            0.0001844038412718337,
            "ok",
        ),
        "bsc": (53.81318602885679, 758.9893640702775, 5700.206764338697, 0.5224890520603576, "ok"),
    },
    "case-b": {
        "ctc": (
            5.247232487759962,
            21.02672225432523,
            60.213135513395464,
            0.12795289227319806,
            "ok",
        ),
        "nn": (1.3879683857436118, 12.003887985401693, 63.25378714076354, 0.01564157610751, "ok"),
        "smnn": (
            2.000463938466533,
            5.067596928483957,
            62.49043784655638,
            3.504285350649794e-07,
            "ok",
        ),
        "hsmnn": (
            2.194275881318263,
            3.2968189883035066,
            62.087030013352916,
            3.9442261961601595e-08,
            "ok",
        ),
    },
    "tiago-dual-circle": {
        "ctc": (
            1.0473859909874494,
            19.190593158495734,
            4390.846345597463,
            0.3433254950184908,
            "ok",
        ),
        "hsmnn": (
            0.3057270747571932,
            0.2488604037694527,
            4409.6287860613675,
            0.00018197802213777988,
            "ok",
        ),
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(PINNED))
def test_every_metric_is_pinned(scenario: str) -> None:
    expected = PINNED[scenario]
    results = run_scenario(load_scenario(scenario))
    assert sorted(results) == sorted(expected)
    for name, values in expected.items():
        got = tuple(results[name].metrics[k] for k in KEYS)
        assert got == values, f"{scenario}/{name}: {dict(zip(KEYS, got))}"
