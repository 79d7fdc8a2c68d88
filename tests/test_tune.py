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

from mmctrl.cli import main
from mmctrl.controllers import CONTROLLERS
from mmctrl.controllers._params import tunable_gains
from mmctrl.errors import ParameterError
from mmctrl.scenario import Scenario, load_scenario
from mmctrl.tune import TuneError, parse_objective, run_tune, tunable_table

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


def test_killed_tuning_resumes_with_no_trial_lost_or_repeated(tuned: Any, tmp_path: Path) -> None:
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
    env = {**os.environ, "MMCTRL_TUNE_TEST_KILL": "ctc:4"}  # SIGKILL once trial 4 is asked
    killed = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr[-2000:]
    before = study_trials(out)
    assert [(n, s) for n, s, _, _ in before] == [(n, "COMPLETE") for n in range(4)] + [
        (4, "RUNNING")
    ]
    done = subprocess.run([*argv, "--json"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    after = study_trials(out)
    assert [(n, s) for n, s, _, _ in after] == [(n, "COMPLETE") for n in range(TRIALS)]
    assert after[4][2] == before[4][2]  # the killed trial ran later with its own parameters
    assert len({t[2]["K4"] for t in after}) == TRIALS  # none repeated
    # one worker: the same trials as a tuning never interrupted
    assert [t[3] for t in after] == tuned.curves["ctc"]
    summary = json.loads(done.stdout)
    assert summary["controllers"] == tuned.summary["controllers"]


def test_best_toml_round_trips_through_run_set(
    tuned: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.experiment import run_controller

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
    from mmctrl.tune import best_toml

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

    from mmctrl import tune

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize")
    dist = {"K4": FloatDistribution(1.0, 200.0, log=True)}
    for value in (5.0, 4.0):
        study.tell(study.ask(dist), value)
    study.set_user_attr("default_objective", 3.5)
    params, value, kept = tune._selected(study)
    assert (params, value, kept) == ({}, 3.5, True)
    study.set_user_attr("default_objective", 4.5)
    params, value, kept = tune._selected(study)
    assert kept is False and value == 4.0 and set(params) == {"K4"}


def test_an_empty_gains_table_round_trips(tmp_path: Path) -> None:
    from mmctrl import tune

    path = tmp_path / "best.toml"
    path.write_text(tune.best_toml({"ctc": {}, "nn": {"F": 50.0}}), encoding="utf-8")
    assert "shipped gains" in path.read_text(encoding="utf-8")
    assert tune.load_gains(path) == {"ctc": {}, "nn": {"F": 50.0}}
