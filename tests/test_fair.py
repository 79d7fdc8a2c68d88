"""Issue 16, fair comparisons: the alternative metric readings (closed forms), the claims
under every reading and gains, ``compare --gains``, ``tune --scheduler`` with workers dying
mid-trial, and the built-in ``paper-fair`` study at a tiny scale."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from mmctrl.cli import main
from mmctrl.errors import ScenarioError
from mmctrl.reports.claims import claims_matrix, matrix_table, readings, row_results
from mmctrl.signals.log import SimulationLog
from mmctrl.sim.metrics import metrics
from mmctrl.studies.scenario import load_scenario
from mmctrl.studies.tune import TuneError, load_gains, run_tune

# ------------------------------------------------------------------ metric readings


def constant_log(duration: float = 2.0, rows: int = 201) -> SimulationLog:
    """A log with constant errors: platform (1, 0, 0) m, arm joint 0.5 rad, velocity
    ``(0.2, 0, 0)`` against the reference ``(1, 0.5, 0)``, ``e_s = (0.1, 0, 0)``."""
    t = np.linspace(0.0, duration, rows)
    ones = np.ones((rows, 1))
    return SimulationLog(
        t=t,
        coords=np.zeros((rows, 6)),
        eta=np.hstack([0.2 * ones, 0 * ones, 0 * ones]),
        tau=np.ones((rows, 3)),
        ref_pose=np.hstack([ones, 0 * ones, 0 * ones]),
        ref_velocity=np.hstack([ones, 0.5 * ones]),
        q_d=0.5 * ones,
        dq_d=0 * ones,
        signals={"e_s": np.hstack([0.1 * ones, 0 * ones, 0 * ones])},
        meta={
            "coordinate_names": ["x", "y", "theta", "w_r", "w_l", "lift"],
            "eta_names": ["v", "omega", "lift"],
        },
    )


def test_readings_have_their_closed_forms() -> None:
    m = metrics(constant_log(duration=2.0))
    assert m["sse_position_base"] == pytest.approx(1.0 * 2.0)  # e1 = 1 for 2 s
    assert m["sse_position"] == pytest.approx((1.0 + 0.25) * 2.0)  # + the arm joint's 0.5²
    assert m["sse_velocity"] == pytest.approx(0.01 * 2.0)  # e_s, against V_cd
    assert m["sse_velocity_ref"] == pytest.approx((0.8**2 + 0.5**2) * 2.0)  # vs (v_r, w_r)
    assert m["sse_total"] == m["sse_position"] + m["sse_velocity"]
    diverged = constant_log()
    diverged.meta["status"] = "diverged"
    assert {metrics(diverged)[k] for k in ("sse_velocity_ref", "sse_total")} == {None}


# ------------------------------------------------------------------ claims


def results(**values: dict[str, float]) -> dict[str, Any]:
    return {n: SimpleNamespace(metrics={"status": "ok", **m}) for n, m in values.items()}


def test_each_claim_is_re_read_with_its_alternatives() -> None:
    got = readings("hsmnn.sse_velocity < 2 * bsc.sse_velocity")
    assert got == [
        ("sse_velocity", "hsmnn.sse_velocity < 2 * bsc.sse_velocity"),
        ("sse_velocity_ref", "hsmnn.sse_velocity_ref < 2 * bsc.sse_velocity_ref"),
        ("sse_total", "hsmnn.sse_total < 2 * bsc.sse_total"),
    ]
    assert [m for m, _ in readings("a.sse_position < b.sse_position")] == [
        "sse_position",
        "sse_position_base",
        "sse_total",
    ]
    assert readings("a.effort < b.effort") == [("effort", "a.effort < b.effort")]
    assert readings("a.sse_position < b.sse_velocity") == [
        ("sse_position", "a.sse_position < b.sse_velocity")
    ]
    with pytest.raises(ScenarioError, match="unknown metric 'speed'"):
        readings("a.speed < b.speed")


def test_claims_matrix_flips_with_reading_and_gains() -> None:
    # the Case A case: against V_cd HSMNN wins, against the reference BSC does
    default = results(
        hsmnn={"sse_velocity": 12.0, "sse_velocity_ref": 108.0, "sse_total": 33.0},
        bsc={"sse_velocity": 759.0, "sse_velocity_ref": 98.0, "sse_total": 813.0},
    )
    tuned = results(
        hsmnn={"sse_velocity": 12.0, "sse_velocity_ref": 90.0, "sse_total": 30.0},
        bsc={"sse_velocity": 10.0, "sse_velocity_ref": 98.0, "sse_total": 20.0},
    )
    diverged = {"status": "diverged", "t_end": 0.5, "cause": "NaN"}
    held = [default, tuned, {**tuned, "bsc": SimpleNamespace(metrics=diverged)}]
    matrix = claims_matrix(
        ["hsmnn.sse_velocity < bsc.sse_velocity"],
        {"default": default, "tuned": tuned, "held out": held},
    )
    verdicts = {
        (item["metric"], label): cell["holds"]
        for item in matrix
        for label, cell in item["cells"].items()
    }
    assert verdicts == {
        ("sse_velocity", "default"): True,
        ("sse_velocity", "tuned"): False,
        ("sse_velocity", "held out"): False,  # holds on 1 of the 2 judged samples
        ("sse_velocity_ref", "default"): False,
        ("sse_velocity_ref", "tuned"): True,
        ("sse_velocity_ref", "held out"): False,
        ("sse_total", "default"): True,
        ("sse_total", "tuned"): False,
        ("sse_total", "held out"): False,
    }
    cell = matrix[0]["cells"]["held out"]
    assert (cell["held"], cell["judged"]) == (1, 2) and "1 not comparable" in cell["text"]
    table = matrix_table(matrix)
    assert table[0] == ["claim", "reading", "default gains", "tuned gains", "held out gains"]
    assert table[2][1] == "velocity vs reference"
    assert table[2][2] == "does not hold (108 vs 98)"
    off = results(hsmnn={"sse_velocity": 1.0})  # bsc not run: not comparable
    assert (
        claims_matrix(["hsmnn.sse_velocity < bsc.sse_velocity"], {"d": off})[0]["cells"]["d"][
            "holds"
        ]
        is None
    )


def test_row_results_read_sweep_rows() -> None:
    rows = [
        {"controller": "a", "status": "ok", "effort": 1.0, "message": ""},
        {"controller": "b", "status": "diverged", "effort": None, "t_end": 0.2, "message": "x"},
    ]
    cell = claims_matrix(["a.effort < b.effort"], {"g": [row_results(rows)]})[0]["cells"]["g"]
    assert cell["holds"] is None and "0 of 1" in cell["text"]


def test_compare_gains_judges_claims_under_both(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gains = tmp_path / "best.toml"
    gains.write_text("[controllers.ctc]\nK4 = 40.0\n", encoding="utf-8")
    out = tmp_path / "b"
    argv = ["compare", "case-b", "--controllers", "ctc,hsmnn", "--duration", "0.5"]
    argv += ["--no-studies", "--no-figures", "--quiet", "--json", "--out", str(out)]
    assert main([*argv, "--gains", str(gains)]) == 0
    data = json.loads(capsys.readouterr().out)
    rows = [
        r for r in data["claims_readings"] if r["claim"] == "hsmnn.sse_velocity < ctc.sse_velocity"
    ]
    assert [r["metric"] for r in rows] == ["sse_velocity", "sse_velocity_ref", "sse_total"]
    default, tuned = rows[0]["cells"]["default"]["text"], rows[0]["cells"]["tuned"]["text"]
    assert default != tuned  # the right-hand side (CTC) ran with K4 = 40
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "| claim | reading | default gains | tuned gains |" in report
    for bad, word in [
        ("[controllers.ctc]\nK4 = 'x'\n", "expected a number"),
        ("[robot]\nurdf = 'x'\n", "unknown key 'robot'"),
        ("[controllers.bsc]\nK4 = 1.0\n", "not a compared controller"),
        ("[controllers.ctc]\nK4 = -1.0\n", "K4"),
        ("[controllers\n", "not TOML"),
    ]:
        gains.write_text(bad, encoding="utf-8")
        assert main([*argv, "--gains", str(gains)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and word in err, err


def test_load_gains_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TuneError, match="cannot read"):
        load_gains(tmp_path / "none.toml")


# ------------------------------------------------------------------ tune on Dask

VARY = {"uncertainty.0.link_mass.base_link": "uniform(0, 40)"}


def tiny_tune(out: Path, **kw: Any) -> Any:
    scenario = load_scenario("case-b").with_value("duration", 0.2)
    return run_tune(
        scenario,
        ["ctc"],
        4,
        "sse_position",
        out=out,
        vary=VARY,
        train=2,
        workers=2,
        figures=False,
        **kw,
    )


def test_tune_on_dask_retries_or_records_a_dying_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    distributed = pytest.importorskip("distributed")
    import dask

    local = tiny_tune(tmp_path / "local")
    # trial 1's first run kills its worker once (retried); trial 2's second run every time
    once = tmp_path / "killed-once"
    monkeypatch.setenv("MMCTRL_TUNE_TEST_WORKER_KILL", f"ctc:1:0@{once},ctc:2:1")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # read at start
        cluster = distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
    with cluster:
        remote = tiny_tune(tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert once.exists()
    a, b = local.curves["ctc"], remote.curves["ctc"]
    assert len(b) == 4
    assert b[0] == a[0] and b[1] == a[1]  # the retried trial: as if no worker died
    assert b[2] is None and a[2] is not None  # recorded: one of its two runs failed
    assert b[3] == a[3]  # asked in the same batch: the same gains, the same value
    import optuna

    study = optuna.load_study(
        study_name="ctc", storage=f"sqlite:///{tmp_path / 'dask' / 'study.db'}"
    )
    trials = sorted(study.trials, key=lambda t: t.number)
    states = [(t.number, t.state.name) for t in trials]
    assert states == [(0, "COMPLETE"), (1, "COMPLETE"), (2, "PRUNED"), (3, "COMPLETE")]
    assert [t.user_attrs["failed_runs"] for t in trials] == [0, 0, 1, 0]
    assert remote.summary["controllers"]["ctc"]["failed_trials"] == 1


# ------------------------------------------------------------------ the paper-fair study


def test_paper_fair_study_at_a_tiny_scale(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fair"
    argv = ["tune", "--study", "paper-fair", "--trials", "2", "--train", "1", "--test", "2"]
    argv += ["--duration", "0.5", "--plant", "reduced", "--no-figures", "--json", "--out", str(out)]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary == json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["budget"] == {"trials": 2, "train": 1, "test": 2, "seed": 0}
    cases = summary["plants"]["reduced"]
    assert list(cases) == ["case-a", "case-b"]
    assert cases["case-a"]["controllers"] == ["hsmnn", "bsc"]
    assert cases["case-b"]["controllers"] == ["ctc", "nn", "smnn", "hsmnn"]
    for case, c in cases.items():
        tune = json.loads((out / "reduced" / case / "tune.json").read_text(encoding="utf-8"))
        assert tune["objective"] == "sse_position + sse_velocity" and tune["train"] == 1
        assert set(tune["vary"]) == set(c["vary"])
        for name in c["controllers"]:  # the same budget for every controller
            assert c["tuning"][name]["trials"] == 2
            assert c["tuned_vs_default"][name]["comparison"]["n"] == 2
        labels = {label for item in c["claims"] for label in item["cells"]}
        assert labels == {"default", "tuned", "default gains, held out", "tuned gains, held out"}
        between = {v["metric"] for v in c["between_controllers"]["tuned"]}
        assert between == {"sse_total", "sse_position", "sse_velocity", "effort"}
    assert "initial.velocity.0" in cases["case-b"]["vary"]  # Case B's eta(0) varied
    # the shipped Case B velocity claim, re-read against the reference velocities
    readings_b = {(i["claim"], i["metric"]) for i in cases["case-b"]["claims"]}
    assert ("hsmnn.sse_velocity < ctc.sse_velocity", "sse_velocity_ref") in readings_b
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Plant: reduced" in report and "### case-b: ctc, nn, smnn, hsmnn" in report
    assert (out / "report.html").is_file()
    # a study defines its own scenario, controllers and objective
    assert main(["tune", "case-b", "--study", "paper-fair", "--out", str(out)]) == 2
    assert "takes no scenario" in capsys.readouterr().err
    assert main(["tune", "case-b", "--out", str(tmp_path / "x")]) == 2
    assert "--controllers is required" in capsys.readouterr().err


def test_plants_other_than_reduced_set_plant_engine() -> None:
    from mmctrl.studies.fair import _scenario  # noqa: PLC2701 - the study's own helper

    shipped = load_scenario("case-b")
    assert _scenario("case-b", "reduced", None).table == shipped.table
    other = _scenario("case-b", "mujoco", 1.0)
    assert other.table["plant"]["engine"] == "mujoco" and other.duration == 1.0
    from mmctrl.studies.fair import PLANTS

    assert PLANTS == ("reduced", "mujoco")  # both plants unless --plant names one


@pytest.mark.slow
def test_a_second_plant_joins_the_combined_report(tmp_path: Path) -> None:
    out = tmp_path / "fair"
    base = ["tune", "--study", "paper-fair", "--trials", "1", "--train", "1", "--test", "1"]
    base += ["--duration", "0.2", "--no-figures", "--quiet", "--out", str(out)]
    assert main([*base, "--plant", "mujoco"]) == 0
    first = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert list(first["plants"]) == ["mujoco"]
    assert main([*base, "--plant", "reduced"]) == 0
    both = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert list(both["plants"]) == ["reduced", "mujoco"]  # in the study's order
    assert both["plants"]["mujoco"] == first["plants"]["mujoco"]
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Plant: reduced" in report and "## Plant: mujoco" in report
    # another budget starts a new combined report: nothing of a different study is mixed in
    assert main([*base[:3], "--trials", "2", *base[5:], "--plant", "reduced"]) == 0
    other = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert list(other["plants"]) == ["reduced"]


def test_the_fair_report_counts_failed_runs_rather_than_printing_a_score(
    tmp_path: Path,
) -> None:
    from mmctrl.studies import fair

    verdict = "objective: ctc tuned lower on 2 of 2 samples; failed runs (not compared): ..."
    case = {
        "controllers": ["ctc"],
        "vary": {"initial.pose.0": "uniform(1.8, 2.2)"},
        "folder": "reduced/case-b",
        "tuning": {
            "ctc": {
                "trials": 4,
                "best_objective": 3.5,
                "best_failed_runs": 0,
                "default_objective": None,
                "default_failed_runs": 2,
            }
        },
        "tuned_vs_default": {
            "ctc": {
                "tuned_objective": 2.25,
                "tuned_failed_runs": 1,
                "default_objective": None,
                "default_failed_runs": 3,
                "comparison": {"verdict": verdict},
            }
        },
        "between_controllers": {"tuned": [], "default": []},
        "claims": [],
    }
    summary = {
        "study": "paper-fair",
        "objective": fair.OBJECTIVE,
        "budget": {"trials": 4, "train": 2, "test": 3, "seed": 0},
        "duration": None,
        "plants": {"reduced": {"case-b": case}},
    }
    fair._write(tmp_path, summary)  # type: ignore[arg-type]
    report = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "every run failed (2 of 2)" in report and "every run failed (3 of 3)" in report
    assert "2.25 (1 of 3 runs failed)" in report and "1e+09" not in report
    assert fair._earlier_plants(tmp_path, {**summary, "plants": {}}) == summary["plants"]
    # an earlier summary that scored failed runs 1e9 is not merged into the report
    old = json.loads(json.dumps(summary))
    del old["plants"]["reduced"]["case-b"]["tuning"]["ctc"]["best_failed_runs"]
    (tmp_path / "summary.json").write_text(json.dumps(old), encoding="utf-8")
    assert fair._earlier_plants(tmp_path, {**summary, "plants": {}}) == {}
