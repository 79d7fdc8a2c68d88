"""``mmctrl tune``: the objective grammar, a short CTC tuning that beats the shipped gains,
reproducibility, kill and resume, the TOML fragment through ``run --set``, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import tomllib
from conftest import MmctrlCli

from mmctrl.cli import main
from mmctrl.controllers import CONTROLLERS
from mmctrl.controllers._params import tunable_gains
from mmctrl.errors import ParameterError
from mmctrl.studies.scenario import Scenario, load_scenario
from mmctrl.studies.tune import TuneError, parse_objective, run_tune, tunable_table

ROOT = Path(__file__).resolve().parents[1]
TRIALS = 10
#: the tuning every test here shares: 10 trials of CTC on 0.5 s of Case B
ARGS = {"trials": TRIALS, "objective": "sse_position", "seed": 3}


def short_case_b() -> Scenario:
    return load_scenario("case-b").with_value("duration", 0.5)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("tune") / "ctc"
    return run_tune(short_case_b(), ["ctc"], out=out, **ARGS)  # type: ignore[arg-type]


def study_trials(out: Path) -> list[tuple[int, str, dict[str, float], float | None]]:
    import optuna

    storage = optuna.storages.RDBStorage(f"sqlite:///{out / 'study.db'}")
    study = optuna.load_study(study_name="ctc", storage=storage)
    return [(t.number, t.state.name, dict(t.params), t.value) for t in study.trials]


# ------------------------------------------------------------------ objective


def test_objective_grammar() -> None:
    obj = parse_objective("sse_position + 0.001 * effort - (sse_velocity / 2)")
    value = obj({"sse_position": 1.0, "effort": 1000.0, "sse_velocity": 4.0})
    assert value == pytest.approx(0.0)
    assert parse_objective("-effort")({"effort": 2.0}) == -2.0
    for bad, word in [
        ("sse_position + speed", "unknown metric"),
        ("__import__('os').system('true')", "function calls"),
        ("sse_position ** 2", "and parentheses"),
        ("sse_position.real", "attribute"),
        ("2 + 3", "names no metric"),
        ("sse_position +", "not an expression"),
        ("True * effort", "not a number"),
        ("effort * 1" + "0" * 400, "too large"),
        ("effort < 2", "compare is not allowed"),
    ]:
        with pytest.raises(ParameterError, match=word):
            parse_objective(bad)


def test_every_controller_declares_gains_and_docs_list_them() -> None:
    for name, entry in CONTROLLERS.items():
        if name == "kinematic":
            continue
        assert tunable_gains(entry[1]), name
    text = (ROOT / "docs" / "tuning.md").read_text(encoding="utf-8")
    assert tunable_table() in text, "docs/tuning.md: regenerate the table from tunable_table()"
    assert "ranks after every trial whose runs all finished" in text


# ------------------------------------------------------------------ tuning


def test_ten_trials_beat_the_shipped_gains(tuned: Any) -> None:
    ctc = tuned.summary["controllers"]["ctc"]
    assert ctc["trials"] == TRIALS
    assert ctc["best_objective"] < ctc["default_objective"]
    assert set(ctc["best_params"]) == {"K4"}
    for name in ("best.toml", "summary.json", "report.md", "report.html", "study.db"):
        assert (tuned.out / name).is_file(), name
    assert "tuning_curve.png" in (tuned.out / "report.md").read_text(encoding="utf-8")


def test_same_seed_same_best_gains(tuned: Any, tmp_path: Path) -> None:
    again = run_tune(short_case_b(), ["ctc"], out=tmp_path / "again", **ARGS)  # type: ignore[arg-type]
    assert again.summary["controllers"] == tuned.summary["controllers"]
    assert again.curves == tuned.curves


def test_two_workers_reproducible(tmp_path: Path) -> None:
    vary = {"uncertainty.0.link_mass.base_link": "uniform(0, 40)"}
    runs = [
        run_tune(
            short_case_b().with_value("duration", 0.2),
            ["ctc"],
            4,
            "sse_position + 0.001 * effort",
            out=tmp_path / str(i),
            vary=vary,
            train=2,
            workers=2,
            figures=False,
        )
        for i in range(2)
    ]
    assert runs[0].curves == runs[1].curves and len(runs[0].curves["ctc"]) == 4
    assert runs[0].summary == runs[1].summary


def test_held_out_samples_compare_tuned_and_shipped_gains(tmp_path: Path) -> None:
    vary = {"uncertainty.0.link_mass.base_link": "uniform(0, 40)"}
    scenario = short_case_b().with_value("duration", 0.2)
    with pytest.raises(TuneError, match="--test needs --vary"):
        run_tune(scenario, ["ctc"], 2, "sse_position", out=tmp_path / "no", test=2)
    result = run_tune(
        scenario, ["ctc"], 3, "sse_position", out=tmp_path / "t", vary=vary, train=2, test=3
    )
    held = result.summary["heldout"]
    assert held["samples"] == 3 and held["seed"] == 1
    ctc = held["controllers"]["ctc"]
    assert ctc["comparison"]["n"] == 3 and "ctc tuned" in ctc["comparison"]["verdict"]
    assert (tmp_path / "t" / "heldout-tuned" / "runs.csv").is_file()
    assert "Held out" in (tmp_path / "t" / "report.md").read_text(encoding="utf-8")


def test_a_folder_another_command_holds_is_refused(tmp_path: Path) -> None:
    from mmctrl.errors import OutputError
    from mmctrl.outputs import folder_lock

    with folder_lock(tmp_path / "held"), pytest.raises(OutputError, match="another mmctrl"):
        run_tune(short_case_b(), ["ctc"], 1, "sse_position", out=tmp_path / "held")


def test_another_spec_in_the_folder_is_refused(tuned: Any) -> None:
    with pytest.raises(TuneError, match="another objective"):
        run_tune(short_case_b(), ["ctc"], TRIALS, "effort", out=tuned.out, seed=3)


@pytest.mark.parametrize("when", ["asked", "mid-ask", "mid-ask, params lost"])
def test_killed_tuning_resumes_with_no_trial_lost_or_repeated(
    when: str, tuned: Any, tmp_path: Path, mmctrl_cli: MmctrlCli
) -> None:
    """SIGKILL once trial 4 is asked (all its parameters stored), or while it is asked
    (none stored yet: the hook ``ctc:4:0``, or the parameters of a trial killed after its
    ask removed from study.db, the state a kill mid-ask leaves): the resumed tuning is the
    uninterrupted one, the same parameters and objectives in the same order. (The killed
    tuning is a process of its own; the resumed one runs in this process.)"""
    import sqlite3

    out = tmp_path / "killed"
    argv = [
        sys.executable,
        "-c",
        "import sys; from mmctrl.cli import main; sys.exit(main(sys.argv[1:]))",
        "tune",
        "case-b",
        "--controllers",
        "ctc",
        "--duration",
        "0.5",
        "--trials",
        str(TRIALS),
        "--objective",
        "sse_position",
        "--seed",
        "3",
        "--quiet",
        "--no-figures",
        "--out",
        str(out),
    ]
    hook = "ctc:4:0" if when == "mid-ask" else "ctc:4"  # SIGKILL once trial 4 is asked
    killed = subprocess.run(
        argv,
        env={**os.environ, "MMCTRL_TUNE_TEST_KILL": hook},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert killed.returncode == -9, killed.stderr[-2000:]
    if when == "mid-ask, params lost":
        with sqlite3.connect(out / "study.db") as con:
            con.execute(
                "DELETE FROM trial_params WHERE trial_id = "
                "(SELECT trial_id FROM trials WHERE number = 4)"
            )
        con.close()
    before = study_trials(out)
    assert [(n, s) for n, s, _, _ in before] == [(n, "COMPLETE") for n in range(4)] + [
        (4, "RUNNING")
    ]
    assert "MMCTRL_TUNE_TEST_KILL" not in os.environ  # the resumed tuning runs to its end
    done = mmctrl_cli(*argv[3:], "--json")
    assert done.returncode == 0, done.stderr[-2000:]
    after = study_trials(out)
    complete = [t for t in after if t[1] == "COMPLETE"]
    if when == "asked":
        assert [(n, s) for n, s, _, _ in after] == [(n, "COMPLETE") for n in range(TRIALS)]
        assert after[4][2] == before[4][2]  # the killed trial ran later with its own parameters
    else:  # the trial killed mid-ask failed, never counted; the next one drew its parameters
        assert [(n, s) for n, s, _, _ in after] == [(n, "COMPLETE") for n in range(4)] + [
            (4, "FAIL")
        ] + [(n, "COMPLETE") for n in range(5, TRIALS + 1)]
    assert len({t[2]["K4"] for t in complete}) == TRIALS  # none repeated
    # one worker: the same trials as a tuning never interrupted, exactly
    assert [t[3] for t in complete] == tuned.curves["ctc"]
    summary = json.loads(done.stdout)
    assert summary["controllers"] == tuned.summary["controllers"]


def test_best_toml_round_trips_through_run_set(
    tuned: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.studies.experiment import run_controller

    fragment = tomllib.loads((tuned.out / "best.toml").read_text(encoding="utf-8"))
    sets: list[str] = []
    for key, value in fragment["controllers"]["ctc"].items():
        sets += ["--set", f"controllers.ctc.{key}={value!r}"]
    argv = ["run", "case-b", "--controller", "ctc", "--duration", "0.5", *sets]
    code = main([*argv, "--json", "--quiet", "--no-figures", "--out", str(tmp_path / "r")])
    assert code == 0
    by_set = json.loads(capsys.readouterr().out)["controllers"]["ctc"]
    base = short_case_b()
    table = {**base.table}
    table["controllers"] = {
        **table["controllers"],
        "ctc": {**table["controllers"]["ctc"], **fragment["controllers"]["ctc"]},
    }
    merged = Scenario.from_dict(table, source="merged", base_dir=str(base.base_dir))
    metrics = run_controller(merged, "ctc").metrics
    for key in ("sse_position", "sse_velocity", "effort", "final_position_error"):
        assert by_set[key] == float(metrics[key]), key
    assert by_set["sse_position"] == tuned.summary["controllers"]["ctc"]["best_objective"]


def test_lambda_is_written_as_the_scenario_spells_it() -> None:
    from mmctrl.studies.tune import best_toml

    text = best_toml({"hsmnn": {"lambda": 12.5, "k_v": 3.0}})
    table = tomllib.loads(text)["controllers"]["hsmnn"]
    scenario = load_scenario("case-b")
    for key, value in table.items():
        scenario = scenario.with_value(f"controllers.hsmnn.{key}", value)
    assert scenario.controller_params("hsmnn")["lambda"] == 12.5


@pytest.mark.parametrize(
    ("extra", "word"),
    [
        (["--controllers", "pid", "--trials", "2", "--objective", "effort"], "unknown controller"),
        (["--controllers", "ctc", "--trials", "2", "--objective", "speed"], "unknown metric"),
        (["--controllers", "ctc", "--trials", "2", "--objective", "abs(effort)"], "function"),
        (["--controllers", "ctc", "--trials", "0", "--objective", "effort"], "--trials"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    extra: list[str], word: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        code = main(["tune", "case-b", *extra, "--out", str(tmp_path / "t")])
    except SystemExit as exc:  # argparse refuses the number
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err, err
    assert not (tmp_path / "t" / "study.db").exists()


def test_the_shipped_gains_are_kept_when_no_trial_beats_them_on_the_training_samples() -> None:
    import optuna
    from optuna.distributions import FloatDistribution

    from mmctrl.studies import tune

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize")
    dist = {"K4": FloatDistribution(1.0, 200.0, log=True)}
    for value in (5.0, 4.0):
        study.tell(study.ask(dist), value)
    study.set_user_attr("default_objective", 3.5)
    params, place, kept = tune._selected(study)
    assert (params, place.objective, kept) == ({}, 3.5, True)
    study.set_user_attr("default_objective", 4.5)
    params, place, kept = tune._selected(study)
    assert kept is False and place.objective == 4.0 and set(params) == {"K4"}


def test_an_empty_gains_table_round_trips(tmp_path: Path) -> None:
    from mmctrl.studies import tune

    path = tmp_path / "best.toml"
    path.write_text(tune.best_toml({"ctc": {}, "nn": {"F": 50.0}}), encoding="utf-8")
    assert "shipped gains" in path.read_text(encoding="utf-8")
    assert tune.load_gains(path) == {"ctc": {}, "nn": {"F": 50.0}}


# ------------------------------------------------------------------ failed runs rank last


def fake_runs(
    monkeypatch: pytest.MonkeyPatch, scale: float, default_fails: bool = False, none: bool = False
) -> list:
    """Training runs without simulating: a CTC run with K4 > 20 tips over, one with a lower
    K4 finishes with ``sse_position = scale * (30 - K4)`` (the higher K4, the lower, up to
    the edge where it tips); the shipped gains (no K4 given) score ``scale * 29`` or tip
    (``default_fails``); with ``none`` any run raises. Returns the K4 values run, in order."""
    from mmctrl.studies import tune

    seen: list = []

    def run_task(task: Any) -> dict[str, Any]:
        k4 = task.values.get("controllers.ctc.K4")
        seen.append(k4)
        if none:
            raise RuntimeError("a run started")
        row = {"sample": task.sample, "controller": task.controller}
        if (k4 is None and default_fails) or (k4 is not None and k4 > 20):
            return {**row, "status": "tipped"}
        return {**row, "status": "ok", "sse_position": scale * (30 - (k4 or 1.0))}

    monkeypatch.setattr(tune, "run_task", run_task)
    return seen


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e12])
@pytest.mark.parametrize("default_fails", [False, True])
def test_a_trial_with_a_failed_run_is_never_best_whatever_the_scale(
    scale: float, default_fails: bool, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    seen = fake_runs(monkeypatch, scale, default_fails)
    result = run_tune(
        short_case_b(), ["ctc"], 12, "sse_position", out=tmp_path / "t", seed=1, figures=False
    )
    ctc = result.summary["controllers"]["ctc"]
    trials = [k for k in seen if k is not None]
    assert any(k > 20 for k in trials) and any(k <= 20 for k in trials)  # both kinds ran
    assert not ctc["shipped_kept"] and ctc["best_params"]["K4"] <= 20
    assert ctc["best_objective"] == scale * (30 - max(k for k in trials if k <= 20))
    assert ctc["best_failed_runs"] == 0
    assert ctc["failed_trials"] == sum(k > 20 for k in trials) > 0
    if default_fails:  # the shipped gains' honest place: after every finished trial
        assert (ctc["default_objective"], ctc["default_failed_runs"]) == (None, 1)
    else:
        assert (ctc["default_objective"], ctc["default_failed_runs"]) == (scale * 29, 0)
    assert 1e9 not in (ctc["best_objective"], ctc["default_objective"])
    assert "1e+09" not in (tmp_path / "t" / "report.md").read_text(encoding="utf-8")
    # Optuna's record: the failed trials PRUNED, ranked after every complete one by TPE too
    states = {(s, k4["K4"] > 20) for _, s, k4, _ in study_trials(tmp_path / "t")}
    assert states == {("COMPLETE", False), ("PRUNED", True)}
    best = tomllib.loads((tmp_path / "t" / "best.toml").read_text(encoding="utf-8"))
    assert best["controllers"]["ctc"]["K4"] == ctc["best_params"]["K4"]


def test_the_shipped_gains_failing_every_run_are_reported_as_such(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake_runs(monkeypatch, 1e12, default_fails=True)
    argv = ["tune", "case-b", "--controllers", "ctc", "--trials", "3", "--no-figures"]
    assert main([*argv, "--objective", "sse_position", "--out", str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    assert "default gains every run failed (1 of 1)" in out and "1e+09" not in out
    report = (tmp_path / "t" / "report.md").read_text(encoding="utf-8")
    assert "every run failed (1 of 1)" in report


# ------------------------------------------------------------------ a crafted study.db

#: a parameter name that would add tables to best.toml if written as it is
INJECTED = 'K4 = 1.0\n[controllers.bsc]\nK1 = 1.0\n[robot]\nsource = "/etc/passwd"\n#'


def craft(db: Path, how: str) -> None:
    """Make ``db`` (a study mmctrl wrote) into one of the crafted inputs ``how``."""
    import sqlite3

    if how == "not a database":
        db.write_bytes(b"not a database, just text\n" * 100)
        return
    if how == "truncated":
        data = db.read_bytes()
        db.write_bytes(data[: len(data) // 2])
        return
    sql = {
        "string default_objective": "UPDATE study_user_attributes SET value_json = '\"low\"' "
        "WHERE key = 'default_objective'",
        "NULL parameter": "UPDATE trial_params SET param_value = NULL",
        "alembic v999": "UPDATE alembic_version SET version_num = 'v999'",
        "unknown parameter": "UPDATE trial_params SET param_name = ?",
        "-inf objective": "UPDATE trial_values SET value = NULL, value_type = 'INF_NEG'",
        "huge parameter": "UPDATE trial_params SET param_value = 1e300",
        "unknown state": "UPDATE trials SET state = 'DONE'",
    }[how]
    with sqlite3.connect(db) as con:
        con.execute(sql, (INJECTED,) if "?" in sql else ())
    con.close()


CRAFTED = {
    "not a database": "not an SQLite database",
    "truncated": "damaged",
    "string default_objective": "default_objective = 'low', expected a finite number or null",
    "NULL parameter": "parameter K4 = None is not a number in [1, 200]",
    "alembic v999": "Optuna schema 'v999'",
    "unknown parameter": "unknown parameter 'K4 = 1.0\\n[controllers.bsc]",
    "-inf objective": "objective 'INF_NEG' is not finite",
    "huge parameter": "parameter K4 = 1e+300 is not a number in [1, 200]",
    "unknown state": "unknown state 'DONE'",
}


@pytest.mark.parametrize("how", list(CRAFTED))
def test_a_crafted_study_db_is_one_line_exit_2_and_nothing_written(
    how: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fake_runs(monkeypatch, 1.0)
    out = tmp_path / "t"
    argv = ["tune", "case-b", "--controllers", "ctc", "--trials", "3", "--objective"]
    argv += ["sse_position", "--no-figures", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    capsys.readouterr()
    written = {p.name: p.read_bytes() for p in out.iterdir() if p.name != "study.db"}
    craft(out / "study.db", how)
    assert main([*argv[:5], "4", *argv[6:]]) == 2  # resume and extend it
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert str(out / "study.db") in err and CRAFTED[how] in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name != "study.db"} == written


@pytest.mark.parametrize("name", [INJECTED, 'K"4', "K\\4", "K4\x00\x1f\x7f", "[robot]", "ключ", ""])
def test_best_toml_quotes_every_key(name: str) -> None:
    from mmctrl.studies import tune

    text = tune.best_toml({"ctc": {name: 2.5}, 'b"a]d': {"K4": 1.5}})
    assert tomllib.loads(text) == {"controllers": {"ctc": {name: 2.5}, 'b"a]d': {"K4": 1.5}}}


# ------------------------------------------------------------------ sizes, before the work


@pytest.mark.parametrize(
    ("flag", "value", "word"),
    [
        ("--trials", "10001", "mmctrl.limits.MAX_TRIALS"),
        ("--train", "10001", "mmctrl.limits.MAX_TRAIN"),
        ("--test", "2000000", "mmctrl.limits.MAX_SAMPLES"),
    ],
)
def test_every_size_argument_is_refused_before_any_run(
    flag: str,
    value: str,
    word: str,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import time

    seen = fake_runs(monkeypatch, 1.0, none=True)
    sizes = {"--trials": "2", "--train": "2", "--test": "2", flag: value}
    argv = ["tune", "case-b", "--controllers", "ctc", "--objective", "sse_position"]
    argv += ["--vary", "uncertainty.0.link_mass.base_link=uniform(0, 40)", "--no-figures"]
    argv += [a for k, v in sizes.items() for a in (k, v)]
    start = time.perf_counter()
    assert main([*argv, "--out", str(tmp_path / "t")]) == 2
    assert time.perf_counter() - start < 5
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and flag in err and word in err, err
    assert seen == [] and not (tmp_path / "t").exists()


def test_a_study_db_of_too_many_trials_is_refused_before_loading(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import sqlite3

    fake_runs(monkeypatch, 1.0)
    out = tmp_path / "t"
    argv = ["tune", "case-b", "--controllers", "ctc", "--trials", "3", "--objective"]
    argv += ["sse_position", "--no-figures", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    with sqlite3.connect(out / "study.db") as con:  # 100,000 more trials, each with K4
        con.execute(
            "WITH RECURSIVE n(i) AS (SELECT 3 UNION ALL SELECT i + 1 FROM n WHERE i < 100002) "
            "INSERT INTO trials (number, study_id, state, datetime_start, datetime_complete) "
            "SELECT i, 1, 'COMPLETE', '2026-01-01', '2026-01-01' FROM n"
        )
        con.execute(
            "INSERT INTO trial_params (trial_id, param_name, param_value, distribution_json) "
            "SELECT t.trial_id, p.param_name, p.param_value, p.distribution_json "
            "FROM trials t, (SELECT * FROM trial_params LIMIT 1) p WHERE t.number >= 3"
        )
    con.close()
    code = (
        "import resource, sys, time; from mmctrl.cli import main; t = time.perf_counter(); "
        "c = main(sys.argv[1:]); "
        "print(c, time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120
    )
    status, seconds, kilobytes = done.stdout.split()
    assert status == "2" and float(seconds) < 5 and int(kilobytes) < 1_000_000, done.stdout
    assert done.stderr.count("\n") == 1, done.stderr
    assert "holds 100003 trials, over the limit of 10000" in done.stderr


@pytest.mark.slow
def test_the_mujoco_tuning_that_picked_tipping_gains(tmp_path: Path) -> None:
    """Issue 28's reproducer: at this scale a failed run's old fixed 1e9 beat every
    finished run, and the tuner picked a K4 that tips the robot over at 0.57 s."""
    scenario = short_case_b().with_value("duration", 1.0).with_value("plant.engine", "mujoco")
    scenario = scenario.with_value("controllers.ctc.K4", 1.02)
    result = run_tune(
        scenario, ["ctc"], 6, "1e12 * sse_position", out=tmp_path / "t", figures=False
    )
    ctc = result.summary["controllers"]["ctc"]
    assert ctc["failed_trials"] > 0  # the search met gains that tip over
    assert ctc["best_failed_runs"] == 0 and ctc["best_objective"] > 1e9
    assert ctc["best_objective"] == min(v for v in result.curves["ctc"] if v is not None)
