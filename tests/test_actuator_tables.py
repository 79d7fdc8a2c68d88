"""The actuator columns of the comparison tables: the run and compare summary, the report
(markdown and HTML from one document) and the sweep's table, summary and report carry the
peak commanded and applied torque and the most saturated actuator (docs/scenarios.md#plant)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mmctrl.cli import main
from mmctrl.reports.document import Table
from mmctrl.reports.report import ACTUATOR_HEADERS, MISSING, report_document, saturation_cell
from mmctrl.sim.metrics import saturation_peak
from mmctrl.studies.experiment import run_scenario
from mmctrl.studies.scenario import load_scenario
from mmctrl.studies.sweep.engines import actuator_columns
from mmctrl.studies.sweep.report import report_document as sweep_document
from mmctrl.studies.sweep.report import summarize, summary_lines
from mmctrl.studies.sweep.table import METRICS


def test_saturation_peak_names_the_most_saturated_actuator() -> None:
    fractions = {"a": 0.1, "b": None, "c": 0.4, "d": 0.4}
    assert saturation_peak(fractions) == (0.4, "c")  # ties: the first in tau order
    assert saturation_peak({"a": None}) == (None, "")
    assert saturation_peak(None) == (None, "")
    assert saturation_cell({"saturation": fractions}) == "40 % c"
    assert saturation_cell({"saturation": {"a": None}}) == "no limits"
    assert saturation_cell({"saturation": None}) == MISSING


@pytest.fixture(scope="module")
def limited() -> tuple[object, dict[str, object]]:
    scenario = load_scenario("case-a-limited").with_value("duration", 0.3)
    return scenario, run_scenario(scenario)


def test_report_table_has_the_actuator_columns(limited) -> None:  # type: ignore[no-untyped-def]
    scenario, results = limited
    table = next(b for b in report_document(scenario, results, {}) if isinstance(b, Table))
    header, rows = table.rows[0], table.rows[1:]
    assert header[5:8] == list(ACTUATOR_HEADERS)
    for row in rows:
        m = results[row[0]].metrics
        fraction, name = saturation_peak(m["saturation"])
        assert row[5] == f"{m['peak_tau_cmd']:.4g}" and row[6] == f"{m['peak_tau']:.4g}"
        assert row[7] == f"{100 * fraction:.3g} % {name}"
        # the arms' 330 N m limit acted (the saturation-aware laws command at most the limit)
        assert m["peak_tau"] <= 330.0 <= m["peak_tau_cmd"]


def test_run_summary_prints_the_actuator_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", "case-a-limited", "--duration", "0.3", "--no-figures", "--out"]
    assert main([*args, str(tmp_path / "out"), "--controller", "bsc"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.strip().startswith("bsc:"))
    assert "peak tau_cmd" in line and "peak tau " in line
    assert "saturation" in line and "%" in line and "joint" in line


def test_sweep_rows_summary_and_report_carry_them(limited, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _, results = limited
    rows = []
    for sample in range(3):
        for name, result in results.items():
            row = {"sample": sample, "controller": name, "status": "ok", "message": ""}
            row.update({k: result.metrics[k] for k in METRICS})
            row.update(actuator_columns(result.metrics), t_end=0.3, wall_s=0.1)
            rows.append(row)
    assert actuator_columns(None) == {
        "peak_tau_cmd": None,
        "peak_tau": None,
        "saturation": None,
        "saturated": "",
    }
    spec = {"controllers": list(results), "samples": 3, "scenario": "case-a-limited"}
    summary = summarize(rows, spec)
    for name, result in results.items():
        c = summary["controllers"][name]
        fraction, actuator = saturation_peak(result.metrics["saturation"])
        assert c["metrics"]["saturation"]["median"] == fraction
        assert c["metrics"]["peak_tau"]["median"] == result.metrics["peak_tau"]
        assert c["saturated"] == actuator
    assert all("peak tau_cmd" in line for line in summary_lines(summary)[: len(results)])
    spec.update(scenario_source="s.toml", seed=0, vary={}, rows=6, expected_rows=6)
    summary.update(scenario_source="s.toml", vary={})
    table = next(b for b in sweep_document(summary, tmp_path) if isinstance(b, Table))
    assert table.rows[0][-3:] == [
        "peak tau_cmd [N m; N if prismatic]",
        "peak tau [N m; N if prismatic]",
        "saturation (most, fraction)",
    ]
    assert all(
        row[-1].endswith(summary["controllers"][row[0]]["saturated"]) for row in table.rows[1:]
    )
