"""README's result tables are what fresh runs of the shipped scenarios give.

Each number in README's Case A and Case B tables (and those of the two limited scenarios,
case-a-limited and tiago-dual-realistic) is compared with the metric of a fresh
run at the precision it is printed with (``20.98`` to 2 decimals, ``1.8e-4`` to 2
significant digits). The runs are the session's shared ones (``cases.shipped_runs``: each
shipped run made once for this file, the pinned metrics and the paper's claims). Marked
slow: the two full cases take a few seconds once compiled.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from cases import shipped_runs
from drift import DRIFT, ONE_ULP, tolerance

import mmctrl

README = Path(__file__).resolve().parents[1] / "README.md"
COLUMNS = {
    "SSE position": "sse_position",
    "SSE velocity": "sse_velocity",
    "effort [N m s]": "effort",
    "final position error": "final_position_error",
}
#: the order of tests/drift.py's sensitivities
METRICS = ("sse_position", "sse_velocity", "effort", "final_position_error")
CASES = {
    "Case A": "case-a",
    "Case B": "case-b",
    "Case A limited": "case-a-limited",
    "TIAGo dual realistic": "tiago-dual-realistic",
}


def readme_tables(text: str) -> dict[str, dict[str, dict[str, str]]]:
    """``{scenario: {controller: {metric: printed number}}}`` from README's result tables."""
    out: dict[str, dict[str, dict[str, str]]] = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        case = next((c for c in CASES if line.startswith(f"{c} (")), None)
        if case is None:
            continue
        rows = []
        for row in lines[i + 1 :]:
            if row.startswith("|"):
                rows.append([c.strip() for c in row.strip().strip("|").split("|")])
            elif rows:
                break
        header, body = rows[0], rows[2:]
        metrics = [COLUMNS[h] for h in header[1:]]
        out[CASES[case]] = {r[0].lower(): dict(zip(metrics, r[1:], strict=True)) for r in body}
    return out


def within_drift(value: float, like: str, sensitivity: tuple[float, ...], index: int) -> bool:
    """In drift mode (``make test-latest``): ``value`` within its run's drift tolerance
    (tests/drift.py) of the printed ``like``, plus half a unit of its last printed digit."""
    shown = float(like)
    half = 0.5 * 10.0 ** (int(like.split("e")[1]) if "e" in like else 0)
    digits = len(like.split("e")[0].partition(".")[2])
    return abs(value - shown) <= abs(shown) * tolerance(sensitivity, index) + half * 10.0**-digits


def printed(value: float, like: str) -> str:
    """``value`` printed as ``like`` is: the same decimals, or the same significant digits."""
    if "e" in like:
        mantissa, exponent = like.split("e")
        digits = len(mantissa.partition(".")[2])
        text = f"{value:.{digits}e}"
        m, e = text.split("e")
        return f"{m}e{int(e)}"
    return f"{value:.{len(like.partition('.')[2])}f}"


def PAPER(name: str) -> str:
    """A README row of ``name`` run with ``anti_windup = false`` (the literal paper's law)."""
    return f"{name} (paper's law)"


def fresh_runs(scenario: str, rows: list[str]) -> dict[str, mmctrl.RunResult]:
    """Fresh runs for README's rows: ``name`` as the scenario has it, ``PAPER(name)`` with
    ``anti_windup = false``."""
    plain = [r for r in rows if "(" not in r]
    results = shipped_runs(scenario, plain)
    paper = [r.partition(" ")[0] for r in rows if "(" in r]
    if paper:
        literal = tuple((f"controllers.{name}.anti_windup", False) for name in paper)
        for name, result in shipped_runs(scenario, paper, literal).items():
            results[PAPER(name)] = result
    return results


def test_printed_follows_the_readme_style():
    assert printed(3.504e-7, "3.4e-7") == "3.5e-7"
    assert printed(20.9756, "20.98") == "20.98" and printed(5700.2, "5700") == "5700"
    assert printed(12.0039, "12.0") == "12.0"


def test_readme_has_both_tables():
    tables = readme_tables(README.read_text())
    assert set(tables) == set(CASES.values())
    assert set(tables["case-a"]) == {"hsmnn", "bsc"}
    assert set(tables["case-b"]) == {"ctc", "nn", "smnn", "hsmnn"}
    assert set(tables["case-a-limited"]) == {"hsmnn", PAPER("hsmnn"), "bsc"}
    assert set(tables["tiago-dual-realistic"]) == {
        "ctc",
        *(x for name in ("nn", "smnn", "hsmnn") for x in (name, PAPER(name))),
    }
    for rows in tables.values():
        for row in rows.values():
            assert set(row) == set(COLUMNS.values())


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(CASES.values()))
def test_readme_numbers_match_fresh_runs(scenario):
    table = readme_tables(README.read_text())[scenario]
    results = fresh_runs(scenario, list(table))
    wrong = []
    for name, row in table.items():
        assert results[name].status == "ok"
        for metric, text in row.items():
            value = float(results[name].metrics[metric])
            fresh = printed(value, text)
            if fresh != text and not (
                DRIFT and within_drift(value, text, ONE_ULP[scenario][name], METRICS.index(metric))
            ):
                wrong.append(f"{name} {metric}: README {text}, run {fresh}")
    assert not wrong, f"README's {scenario} table has drifted:\n" + "\n".join(wrong)


# ------------------------------------------------------------------ both plants

PLANT_COLUMNS = {
    "reduced: SSE position": ("reduced", "sse_position"),
    "reduced: final error": ("reduced", "final_position_error"),
    "MuJoCo: SSE position": ("mujoco", "sse_position"),
    "MuJoCo: final error": ("mujoco", "final_position_error"),
    "MuJoCo: status": ("mujoco", "status"),
}


def plants_table(text: str) -> dict[str, dict[str, dict[str, str]]]:
    """``{scenario: {controller: {column: printed}}}`` from README's table on both plants."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("On both plants"))
    rows = []
    for row in lines[start + 1 :]:
        if row.startswith("|"):
            rows.append([c.strip() for c in row.strip().strip("|").split("|")])
        elif rows:
            break
    header, body = rows[0], rows[2:]
    assert header[:2] == ["scenario", "controller"] and set(header[2:]) == set(PLANT_COLUMNS)
    out: dict[str, dict[str, dict[str, str]]] = {}
    for r in body:
        out.setdefault(r[0], {})[r[1].lower()] = dict(zip(header[2:], r[2:], strict=True))
    return out


def test_readme_plants_table_covers_the_four_scenarios():
    table = plants_table(README.read_text())
    assert list(table) == ["case-a", "case-a-limited", "case-b", "tiago-dual-realistic"]
    assert set(table["case-b"]) == {"ctc", "nn", "smnn", "hsmnn"}


def cell(metrics: dict, column: str, like: str) -> str:
    """What README prints in ``column`` for a run with these ``metrics``, in the style of
    ``like`` (a number, ``—`` for a run that did not finish, ``tipped at T s``)."""
    plant, metric = PLANT_COLUMNS[column]
    if metric == "status":
        if metrics["status"] == "ok":
            return "ok"
        t = like.removeprefix(f"{metrics['status']} at ").removesuffix(" s")
        return f"{metrics['status']} at {printed(float(metrics['t_end']), t)} s"
    if metrics[metric] is None:
        return "—"
    return printed(float(metrics[metric]), like) if like != "—" else "(a number)"


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["case-a", "case-a-limited", "case-b", "tiago-dual-realistic"])
def test_readme_plants_numbers_match_fresh_runs(scenario):
    pytest.importorskip("mujoco")
    table = plants_table(README.read_text())[scenario]
    runs = {
        "reduced": shipped_runs(scenario, list(table)),
        "mujoco": shipped_runs(scenario, list(table), (("plant.engine", "mujoco"),)),
    }
    wrong = []
    for name, row in table.items():
        for column, text in row.items():
            plant, _ = PLANT_COLUMNS[column]
            fresh = cell(runs[plant][name].metrics, column, text)
            if DRIFT:  # no one-ulp sensitivity measured on MuJoCo: the status word only
                fresh, text = fresh.split(" at ")[0], text.split(" at ")[0]
                if column != "MuJoCo: status":
                    continue
            if fresh != text:
                wrong.append(f"{name} {column}: README {text}, run {fresh}")
    assert not wrong, f"README's {scenario} row on both plants has drifted:\n" + "\n".join(wrong)


# ------------------------------------------------------------------ the fair study

FAIR = README.parent / "docs" / "results" / "paper-fair" / "summary.json"


def fair_table(text: str) -> list[list[str]]:
    """The rows (plant, case, controller, shipped, tuned, tuned lower on) of README's table
    of the paper-fair study."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| plant | case |"))
    rows = []
    for row in lines[start + 2 :]:
        if not row.startswith("|"):
            break
        rows.append([c.strip() for c in row.strip().strip("|").split("|")])
    return rows


def fair_cell(mean: float, samples: int, like: str) -> str:
    """A held-out mean objective as README prints it: the number, or how many samples
    tipped over (each scores 1e9, so the mean says how many: the others are far below)."""
    failed = int(mean * samples // 1e9)
    return f"{failed} of {samples} tipped" if failed else printed(mean, like)


def test_readme_fair_table_is_the_committed_study():
    import json

    summary = json.loads(FAIR.read_text(encoding="utf-8"))
    assert summary["budget"] == {"trials": 50, "train": 8, "test": 32, "seed": 0}
    assert summary["objective"] == "sse_position + sse_velocity" and summary["duration"] is None
    rows = fair_table(README.read_text())
    expected = [
        (plant, case, name)
        for plant, cases in summary["plants"].items()
        for case, c in cases.items()
        for name in c["controllers"]
    ]
    assert [(r[0], r[1], r[2].lower()) for r in rows] == expected
    wrong = []
    for plant, case, name, shipped, tuned, lower in rows:
        c = summary["plants"][plant][case]
        assert c["tuning"][name.lower()]["trials"] == 50
        held = c["tuned_vs_default"][name.lower()]
        n = held["comparison"]["n"]
        fresh = [
            fair_cell(held["default_objective"], n, shipped),
            fair_cell(held["tuned_objective"], n, tuned),
            f"{round(held['comparison']['a_lower'] * n)} of {n}",
        ]
        if fresh != [shipped, tuned, lower]:
            wrong.append(f"{plant} {case} {name}: README {[shipped, tuned, lower]}, study {fresh}")
    assert not wrong, "README's fair-study table differs from its summary:\n" + "\n".join(wrong)
