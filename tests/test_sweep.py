"""Sweeps: distributions, seeded plans, local and Dask engines, resume after a kill."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mmctrl.cli import EXIT_REFUSED
from mmctrl.errors import MmctrlError, ParameterError, ScenarioError
from mmctrl.studies.scenario import load_scenario
from mmctrl.studies.sweep import (
    Distribution,
    SweepError,
    parse_distribution,
    parse_vary,
    plan_samples,
    run_sweep,
    validate_key,
    write_parquet,
)

SAMPLES = 20
SEED = 7
DURATION = 0.3
EVENT = 0.1  # the uncertainty event of case-b moved into the short horizon
CONTROLLERS = ["ctc", "hsmnn"]
VARY = {
    "uncertainty.0.link_mass.base_link": "uniform(0,40)",
    "controllers.hsmnn.k_v": "uniform(2,20)",
}

#: the metric columns of a row, spelled out (the four primary metrics, then the readings)
ROW_METRICS = (
    "sse_position",
    "sse_velocity",
    "effort",
    "final_position_error",
    "sse_velocity_ref",
    "sse_position_base",
    "sse_total",
)


def scenario() -> Any:
    return (
        load_scenario("case-b")
        .with_value("uncertainty.0.time", EVENT)
        .with_value("duration", DURATION)
    )


def cli_args(out: Path, *extra: str) -> list[str]:
    args = [sys.executable, "-m", "mmctrl.cli", "sweep", "case-b", "--samples", str(SAMPLES)]
    for key, dist in VARY.items():
        args += ["--vary", f"{key}={dist}"]
    args += ["--controllers", ",".join(CONTROLLERS), "--seed", str(SEED)]
    args += ["--set", f"uncertainty.0.time={EVENT}", "--duration", str(DURATION)]
    return [*args, "--out", str(out), "--quiet", "--no-figures", *extra]


def read_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a CSV file (a torn last line left out)."""
    text = path.read_text()
    return list(csv.DictReader(io.StringIO(text[: text.rfind("\n") + 1])))


def comparable(rows: list[dict[str, str]]) -> list[tuple[tuple[str, str], ...]]:
    """Rows without their wall time, sorted by (sample, controller)."""
    out = [tuple((k, v) for k, v in row.items() if k != "wall_s") for row in rows]
    return sorted(out, key=lambda r: (int(dict(r)["sample"]), dict(r)["controller"]))


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("sweep-local")
    return run_sweep(
        scenario(), VARY, SAMPLES, CONTROLLERS, workers=2, out=out, seed=SEED, progress=False
    )


# ------------------------------------------------------------------ parsing and plans


def test_distributions_parse() -> None:
    assert parse_distribution("uniform(0, 40)") == Distribution("uniform", (0.0, 40.0))
    assert parse_distribution(" normal(1.5,0.2) ") == Distribution("normal", (1.5, 0.2))
    d = parse_distribution('choice(1, 2.5, tsai, "kanayama", [1, 2], true)')
    assert d.args == (1, 2.5, "tsai", "kanayama", [1, 2], True)
    assert not d.numeric and parse_distribution("choice(1, 2)").numeric
    for text in ("uniform(0,40)", "normal(-1,2)", "choice(1,[2,3],x)"):
        dist = parse_distribution(text)
        assert parse_distribution(str(dist)) == dist
    assert parse_vary("controllers.hsmnn.k_v=uniform(2,20)") == (
        "controllers.hsmnn.k_v",
        Distribution("uniform", (2.0, 20.0)),
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("uniform(2, 1)", "a < b"),
        ("uniform(1, 1)", "a < b"),
        ("normal(0, 0)", "sigma > 0"),
        ("normal(0, -1)", "sigma > 0"),
        ("uniform(1)", "uniform(a, b)"),
        ("uniform(a, 2)", "not a number"),
        ("uniform(0, inf)", "finite"),
        ("choice()", "at least one"),
        ("choice(1,,2)", "empty argument"),
        ("gauss(0, 1)", "unknown distribution"),
        ("uniform 0 1", "expected uniform"),
    ],
)
def test_distribution_errors(text: str, message: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(message)):
        parse_distribution(text)


def test_vary_errors() -> None:
    with pytest.raises(ParameterError, match="KEY=DIST"):
        parse_vary("controllers.hsmnn.k_v")
    with pytest.raises(ParameterError, match="--vary controllers.hsmnn.k_v: .*a < b"):
        parse_vary("controllers.hsmnn.k_v=uniform(3,2)")


def test_keys_are_validated_against_the_scenario() -> None:
    sc = load_scenario("case-b")
    validate_key(sc, "uncertainty.0.link_mass.base_link")
    validate_key(sc, "initial.pose.2")
    validate_key(sc, "controllers.hsmnn.k_v")  # absent from the table: a default
    validate_key(sc, "initial.pose", parse_distribution("choice([0, 0, 0], [1, 1, 0])"))
    bad = {
        "uncertainty.0.link_mass.arm": "no such key",
        "uncertainty.3.friction": "out of range",
        "controllers.hsmnn.kv": "no parameter 'kv'",
        "controllers.bcs.k_v": "no controller of mmctrl",
        "uncertainty.0.link_mass": "holds a table",
        "initial.pose": "holds a list",
    }
    for key, message in bad.items():
        with pytest.raises(ScenarioError, match=message):
            validate_key(sc, key, parse_distribution("uniform(0, 1)"))
    with pytest.raises(ScenarioError, match="foo: no such key"):
        plan_samples(sc, {"foo.bar": "uniform(0, 1)"}, 3)


def test_plans_are_seeded() -> None:
    sc = load_scenario("case-b")
    vary = {
        **VARY,
        "initial.pose.2": "normal(26.56, 2)",
        "controllers.ctc.kinematic": "choice(kanayama, tsai)",
    }
    a = plan_samples(sc, vary, 50, seed=3)
    assert a == plan_samples(sc, vary, 50, seed=3)
    assert a != plan_samples(sc, vary, 50, seed=4)
    assert len(a) == 50 and all(list(s) == list(vary) for s in a)
    assert all(0 <= s["uncertainty.0.link_mass.base_link"] < 40 for s in a)
    assert all(type(s["controllers.hsmnn.k_v"]) is float for s in a)
    assert {s["controllers.ctc.kinematic"] for s in a} == {"kanayama", "tsai"}
    with pytest.raises(ParameterError, match="samples"):
        plan_samples(sc, vary, 0)
    # a longer plan starts with the shorter one (a sweep can be extended)
    assert plan_samples(sc, vary, 80, seed=3)[:50] == a


# ------------------------------------------------------------------ the sweep itself


def test_local_sweep_table_and_summary(local_sweep: Any) -> None:
    out = local_sweep.out
    rows = read_rows(out / "runs.csv")
    assert len(rows) == SAMPLES * len(CONTROLLERS)
    assert [(int(r["sample"]), r["controller"]) for r in rows] == [
        (i, c) for i in range(SAMPLES) for c in CONTROLLERS
    ]
    assert list(rows[0]) == [
        "sample",
        "controller",
        *VARY,
        *ROW_METRICS,
        "peak_tau_cmd",
        "peak_tau",
        "saturation",
        "saturated",
        "t_end",
        "status",
        "message",
        "wall_s",
    ]
    assert {r["status"] for r in rows} == {"ok"}
    # case-b says limits = "none": the applied torque is the command, nothing saturates
    for r in rows:
        assert float(r["peak_tau"]) == float(r["peak_tau_cmd"]) > 0.0
        assert r["saturation"] == "" and r["saturated"] == ""
    plan = plan_samples(scenario(), VARY, SAMPLES, SEED)
    for r in rows:  # every controller saw the same values: paired samples
        for key in VARY:
            assert float(r[key]) == plan[int(r["sample"])][key]
    # the varied values matter (the event is inside the horizon)
    assert len({r["sse_velocity"] for r in rows if r["controller"] == "ctc"}) > 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary == local_sweep.summary
    for name in CONTROLLERS:
        c = summary["controllers"][name]
        assert (c["ok"], c["diverged"], c["error"]) == (SAMPLES, 0, 0)
        band = c["metrics"]["sse_position"]
        assert band["p05"] <= band["median"] <= band["p95"]
    comp = {c["metric"]: c for c in summary["comparisons"]}
    assert set(comp) == set(ROW_METRICS)
    by = {(int(r["sample"]), r["controller"]): r for r in rows}
    for metric, c in comp.items():  # the paired figures, recomputed from the table
        diffs = [
            float(by[i, "ctc"][metric]) - float(by[i, "hsmnn"][metric]) for i in range(SAMPLES)
        ]
        assert c["n"] == SAMPLES
        assert c["a_lower"] == pytest.approx(sum(d < 0 for d in diffs) / SAMPLES)
        assert c["median_difference"] == pytest.approx(float(np.median(diffs)))
        assert c["ci95"][0] <= c["median_difference"] <= c["ci95"][1]
        if c["better"] is None:
            assert c["verdict"].startswith(f"no significant difference in {metric}")
        else:
            other = "hsmnn" if c["better"] == "ctc" else "ctc"
            assert c["wilcoxon_p"] < 0.05
            share = max(c["a_lower"], c["b_lower"])
            assert c["verdict"].startswith(
                f"{c['better']} has lower {metric} than {other} in {100 * share:.0f}% of "
                f"{SAMPLES} paired samples (Wilcoxon p = "
            )
    assert any(c["better"] for c in comp.values())
    vel = comp["effort"]
    report = (out / "report.md").read_text()
    assert vel["verdict"] in report and "figures/sse_position.png" in report
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert len(figures) == 4 + len(VARY)
    assert all((out / "figures" / f).stat().st_size > 5000 for f in figures)


def test_dask_cluster_gives_the_same_table(local_sweep: Any, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        result = run_sweep(
            scenario(),
            VARY,
            SAMPLES,
            CONTROLLERS,
            scheduler=cluster.scheduler_address,
            out=tmp_path,
            seed=SEED,
            progress=False,
            figures=False,
        )
    assert result.ran == SAMPLES * len(CONTROLLERS)
    dask_rows = read_rows(tmp_path / "runs.csv")
    local_rows = read_rows(local_sweep.out / "runs.csv")
    assert comparable(dask_rows) == comparable(local_rows)
    assert [r["sample"] for r in dask_rows] == [r["sample"] for r in local_rows]  # sorted


def test_killed_sweep_resumes(local_sweep: Any, tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "killed"
    runs = out / "runs.csv"
    err = (tmp_path / "stderr.txt").open("w")
    proc = subprocess.Popen(cli_args(out, "--workers", "2"), stdout=subprocess.DEVNULL, stderr=err)
    children: list[Any] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            with contextlib.suppress(psutil.NoSuchProcess):
                children = psutil.Process(proc.pid).children(recursive=True)
            if runs.exists() and len(runs.read_text().splitlines()) > 1 + 6:
                break
            time.sleep(0.02)
        assert proc.poll() is None, (tmp_path / "stderr.txt").read_text()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        err.close()
    kept = read_rows(runs)
    assert 6 <= len(kept) < SAMPLES * len(CONTROLLERS)
    # the workers notice that the sweep died and exit
    _, alive = psutil.wait_procs(children, timeout=10)
    alive = [p for p in alive if _running(psutil, p)]
    assert not alive, f"orphaned workers: {alive}"
    with runs.open("a") as f:  # a torn last line, as if killed in the middle of a write
        f.write("15,ctc,12.5,3.0,0.61")

    done = subprocess.run(
        cli_args(out, "--workers", "2", "--json"), capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "dropped 1 incomplete line" in done.stderr
    summary = json.loads(done.stdout)
    assert summary["rows"] == SAMPLES * len(CONTROLLERS)
    final = read_rows(runs)
    pairs = [(r["sample"], r["controller"]) for r in final]
    assert len(pairs) == len(set(pairs)) == SAMPLES * len(CONTROLLERS)
    assert comparable(final) == comparable(read_rows(local_sweep.out / "runs.csv"))
    kept_pairs = {(r["sample"], r["controller"]): r["wall_s"] for r in kept}
    assert all(kept_pairs[p] == r["wall_s"] for p, r in zip(pairs, final) if p in kept_pairs)


def _running(psutil: Any, process: Any) -> bool:
    try:
        return bool(process.status() != psutil.STATUS_ZOMBIE)
    except psutil.NoSuchProcess:
        return False


def test_a_different_spec_is_refused(local_sweep: Any) -> None:
    out = local_sweep.out
    with pytest.raises(
        SweepError, match=r"different sweep \(samples 20 > 19: ask for 20 or more\)"
    ):
        run_sweep(scenario(), VARY, SAMPLES - 1, CONTROLLERS, out=out, seed=SEED, progress=False)
    with pytest.raises(SweepError, match="a resume may add controllers, not drop them"):
        run_sweep(scenario(), VARY, SAMPLES, ["hsmnn"], out=out, seed=SEED, progress=False)
    with pytest.raises(SweepError, match=r"the scenario.s values differ at duration, dt\)"):
        run_sweep(
            scenario().with_value("duration", 0.4).with_value("dt", 0.002),
            VARY,
            SAMPLES,
            CONTROLLERS,
            out=out,
            seed=SEED,
        )
    with pytest.raises(SweepError, match="seed 7 != 8"):
        run_sweep(scenario(), VARY, SAMPLES, CONTROLLERS, out=out, seed=8, progress=False)
    # the same spec again: nothing left to run, the table is unchanged
    before = (out / "runs.csv").read_text()
    again = run_sweep(
        scenario(), VARY, SAMPLES, CONTROLLERS, out=out, seed=SEED, progress=False, figures=False
    )
    assert (again.ran, again.resumed) == (0, SAMPLES * len(CONTROLLERS))
    assert (out / "runs.csv").read_text() == before


def test_a_sweep_is_extended_by_more_samples_and_controllers(
    local_sweep: Any, tmp_path: Path
) -> None:
    """More samples and one more controller on the same folder: only the new pairs run,
    every old row is kept as it was, and the new rows are those a fresh sweep would give."""
    out = tmp_path / "extended"
    shutil.copytree(local_sweep.out, out)
    old = {(r["sample"], r["controller"]): r for r in read_rows(out / "runs.csv")}
    more, names = SAMPLES + 4, [*CONTROLLERS, "smnn"]
    grown = run_sweep(
        scenario(), VARY, more, names, workers=2, out=out, seed=SEED, progress=False, figures=False
    )
    assert (grown.ran, grown.resumed) == (more * 3 - SAMPLES * 2, SAMPLES * 2)
    rows = read_rows(out / "runs.csv")
    assert [(int(r["sample"]), r["controller"]) for r in rows] == [
        (i, c) for i in range(more) for c in names
    ]
    for r in rows:
        if (r["sample"], r["controller"]) in old:
            assert r == old[(r["sample"], r["controller"])]  # wall_s included: not rerun
    plan = plan_samples(scenario(), VARY, more, SEED)
    assert all(float(r[key]) == plan[int(r["sample"])][key] for r in rows for key in VARY)
    assert json.loads((out / "sweep.json").read_text())["samples"] == more
    fresh = run_sweep(
        scenario(),
        VARY,
        more,
        ["ctc"],
        workers=1,
        out=tmp_path / "fresh",
        seed=SEED,
        progress=False,
        figures=False,
    )
    assert comparable([r for r in rows if r["controller"] == "ctc"]) == comparable(
        read_rows(fresh.out / "runs.csv")
    )


def test_cli_refuses_a_different_spec(local_sweep: Any) -> None:
    from mmctrl.cli import main

    args = cli_args(local_sweep.out)[3:]
    args[args.index("--seed") + 1] = "8"
    assert main(args) == 2


def test_diverged_and_failed_runs_are_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.cli import main

    code = main(
        [
            "sweep",
            "case-b",
            "--samples",
            "6",
            "--vary",
            "uncertainty.0.disturbance.1=choice(50, 1e9)",
            "--vary",
            "controllers.hsmnn.k_v=normal(2, 4)",  # a choice of an invalid value is refused
            "--controllers",
            "hsmnn",
            "--set",
            "uncertainty.0.time=0.1",
            "--duration",
            "0.3",
            "--seed",
            "0",  # a seed whose 6 draws give all three statuses
            "--workers",
            "1",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert code == EXIT_REFUSED == 4  # results written, some runs refused
    captured = capsys.readouterr()
    # --quiet: one line (stderr), naming the refused runs and the exit code
    assert captured.out == "" and captured.err.count("\n") == 1, captured
    assert captured.err.startswith("mmctrl sweep: exit code 4: ") and "refused" in captured.err
    assert (tmp_path / "report.html").is_file() and len(list(tmp_path.glob("figures/*"))) == 6
    rows = read_rows(tmp_path / "runs.csv")
    assert len(rows) == 6
    for r in rows:
        if float(r["controllers.hsmnn.k_v"]) < 0:
            assert r["status"] == "error", r
            assert r["message"].startswith("invalid draw: --vary controllers.hsmnn.k_v: "), r
            assert r["sse_position"] == ""
        elif float(r["uncertainty.0.disturbance.1"]) > 1e6:
            assert r["status"] == "diverged" and "diverged at t =" in r["message"], r
            assert float(r["t_end"]) < 0.3
        else:
            assert r["status"] == "ok" and r["message"] == ""
    assert {r["status"] for r in rows} == {"ok", "diverged", "error"}
    summary = json.loads((tmp_path / "summary.json").read_text())
    c = summary["controllers"]["hsmnn"]
    assert c["ok"] + c["diverged"] + c["error"] == 6 and c["diverged"] >= 1 and c["error"] >= 1
    assert summary["invalid_draws"] == c["invalid_draws"] == c["error"] and summary["failed"] == 0
    assert summary["comparisons"] == []
    assert summary["invalid_samples"] == c["error"]  # one controller: one run per sample
    refused = f"{c['error']} run(s) refused ({c['error']} of 6 samples): a drawn value"
    assert refused in (tmp_path / "report.md").read_text()
    assert refused in (tmp_path / "report.html").read_text()


def test_quiet_prints_nothing_when_every_run_is_fine(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.cli import main

    args = ["sweep", "case-b", "--samples", "2", "--vary", "controllers.ctc.K4=uniform(5, 6)"]
    args += ["--controllers", "ctc,hsmnn", "--duration", "0.05", "--workers", "1"]
    assert main([*args, "--out", str(tmp_path), "--quiet", "--no-figures"]) == 0
    assert capsys.readouterr() == ("", "")


def test_vary_key_errors_name_the_argument_not_the_file() -> None:
    from mmctrl.studies.scenario import builtin_scenario_path

    sc = load_scenario("case-b")
    path = str(builtin_scenario_path("case-b"))
    for key in ("foo.bar", "controllers.hsmnn.kv", "uncertainty.0.link_mass", "initial.pose.9"):
        with pytest.raises(ScenarioError) as info:
            plan_samples(sc, {key: "uniform(0, 1)"}, 2)
        assert str(info.value).startswith(f"--vary {key}=uniform(0.0, 1.0): "), info.value
        assert not str(info.value).startswith(path)


def test_engine_options_are_checked() -> None:
    sc = scenario()
    with pytest.raises(ParameterError, match="not both"):
        run_sweep(sc, VARY, 2, workers=2, scheduler="tcp://127.0.0.1:1", out="unused")
    with pytest.raises(ParameterError, match="workers"):
        run_sweep(sc, VARY, 2, workers=0, out="unused")
    with pytest.raises(ScenarioError, match="'bcs' is no controller of mmctrl"):
        run_sweep(sc, VARY, 2, ["bcs"], out="unused")
    assert issubclass(SweepError, MmctrlError)


def test_one_sweep_at_a_time_per_folder(tmp_path: Path) -> None:
    fcntl = pytest.importorskip("fcntl")
    with (tmp_path / ".lock").open("w") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(MmctrlError, match="another mmctrl command"):
            run_sweep(scenario(), VARY, 2, CONTROLLERS, out=tmp_path, progress=False)
    assert not (tmp_path / "runs.csv").exists()


def test_paired_comparison_edge_cases() -> None:
    from mmctrl.studies.sweep.report import compare_paired

    none = compare_paired("a", "b", "effort", [])
    assert none["n"] == 0 and none["better"] is None and "no sample" in none["verdict"]
    ties = compare_paired("a", "b", "effort", [0.0] * 8)
    assert ties["wilcoxon_p"] == 1.0 and ties["better"] is None
    clear = compare_paired("a", "b", "effort", [-1.0 - 0.1 * i for i in range(30)], seed=1)
    assert clear["better"] == "a" and clear["a_lower"] == 1.0 and clear["wilcoxon_p"] < 1e-5
    assert clear["verdict"].startswith("a has lower effort than b in 100% of 30 paired samples")
    assert clear == compare_paired("a", "b", "effort", [-1.0 - 0.1 * i for i in range(30)], seed=1)
    flipped = compare_paired("a", "b", "effort", [1.0 + 0.1 * i for i in range(30)])
    assert flipped["better"] == "b" and flipped["median_difference"] > 0


def test_parquet_table_is_the_typed_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pq = pytest.importorskip("pyarrow.parquet")  # a dev dependency: runs in CI
    vary = {**VARY, "controllers.ctc.kinematic": "choice(kanayama, tsai)"}
    result = run_sweep(
        scenario(),
        vary,
        3,
        ["ctc"],
        workers=1,
        out=tmp_path / "pq",
        seed=SEED,
        progress=False,
        figures=False,
        parquet=True,
    )
    table = pq.read_table(result.files["runs.parquet"])
    assert table.column_names == list(read_rows(result.table_path)[0])
    assert table.to_pylist() == result.rows
    types = {f.name: str(f.type) for f in table.schema}
    assert types["sample"] == "int64" and types["sse_position"] == "double"
    assert types["controllers.ctc.kinematic"] == "string"
    # a column of mixed types is stored as strings; missing values stay null
    path = write_parquet(
        [{"sample": 0, "k": 1.5}, {"sample": 1, "k": "a"}, {"sample": 2, "k": None}],
        ["sample", "k"],
        tmp_path / "mixed.parquet",
    )
    assert pq.read_table(path).to_pylist() == [
        {"sample": 0, "k": "1.5"},
        {"sample": 1, "k": "a"},
        {"sample": 2, "k": None},
    ]
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # as if pyarrow were not installed
    with pytest.raises(ParameterError, match="needs pyarrow"):
        run_sweep(scenario(), VARY, 2, ["ctc"], out=tmp_path / "none", parquet=True)
    assert not (tmp_path / "none").exists()  # refused before anything ran


@pytest.mark.parametrize("command", ["run", "compare", "sweep"])
def test_one_set_parser_for_every_command(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--set`` is parsed by mmctrl.studies.scenario.apply_overrides on every path: a blank key is
    refused, and an unknown key names the ``--set`` (not the built-in file)."""
    from mmctrl.cli import main

    extra = ["--samples", "1", "--vary", "controllers.ctc.K4=uniform(5, 6)"]
    base = [command, "case-b", *(extra if command == "sweep" else []), "--out", str(tmp_path)]
    for item, message in ((" =1", "--set ' =1': expected KEY=VALUE"), ("bogus=1", "--set bogus=1")):
        assert main([*base, "--set", item]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"mmctrl: error: {message}"), err


def test_a_finished_rows_message_says_what_it_sat_at() -> None:
    """A sweep's row of a run that finished held at a limit is not a bare ``ok``: its
    message carries the status line's notes (here the QP at its traction bound on Case B;
    a CTC run of the same sample sat at nothing: empty)."""
    from mmctrl.studies.sweep.engines import SweepTask, run_task

    sc = load_scenario("case-b").with_value("duration", 0.5)
    rows = {
        name: run_task(SweepTask(0, name, {}, sc.table, sc.source, str(sc.base_dir)))
        for name in ("qp", "ctc")
    }
    assert rows["qp"]["status"] == "ok"
    assert rows["qp"]["message"].startswith("at its traction bound "), rows["qp"]["message"]
    assert rows["ctc"]["status"] == "ok" and rows["ctc"]["message"] == ""
