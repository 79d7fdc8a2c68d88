"""The benchmark scripts still run and print what they promise (no timing is asserted:
speed targets live in the benchmarks, not in tests; see benchmarks/README.md).

The ``--json`` runs call each script's ``main`` in this process (a subprocess would pay
the interpreter start and numba's cache load, more than the 0.05 s runs themselves);
``test_closed_loop_options_run`` runs ``closed_loop.py`` as the script it is.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mmctrl.studies import assembly

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def run_json(script: str, *args: str) -> Any:
    """``python benchmarks/SCRIPT --json ARGS``: its ``main`` here, what it printed read."""
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    module = importlib.import_module(Path(script).stem)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = module.main(["--json", *args])
    assert code == 0, out.getvalue()[-2000:]
    return json.loads(out.getvalue())


def test_closed_loop_prints_the_issue_shape() -> None:
    data = run_json(
        "closed_loop.py", "--controllers", "ctc", "hsmnn", "--duration", "0.05", "--repeat", "1"
    )
    assert set(data) == {"case-a", "case-b"}
    for case in data.values():
        assert set(case) == {"ctc", "hsmnn"}
        for row in case.values():
            assert set(row) == {"wall_s", "realtime_factor", "us_per_step", "pinocchio_ratio"}
            assert all(isinstance(v, float) and v > 0 for v in row.values())


def test_closed_loop_features_all_rows_beside_the_bare_ones() -> None:
    data = run_json(
        "closed_loop.py", "--cases", "case-a", "--controllers", "hsmnn", "--features", "bare",
        "all", "--duration", "0.05", "--repeat", "1",
    )  # fmt: skip
    assert set(data["case-a"]) == {"hsmnn", "hsmnn/all"}
    bare, full = data["case-a"]["hsmnn"], data["case-a"]["hsmnn/all"]
    assert all(isinstance(v, float) and v > 0 for v in (*bare.values(), *full.values()))


def test_closed_loop_features_all_turns_every_model_on() -> None:
    sys.path.insert(0, str(BENCH))
    from closed_loop import scenario_for

    scenario = scenario_for("case-a", ["hsmnn"], 0.05, "all")
    robot = assembly.load_robot(scenario)
    act, sen = assembly.make_actuators(scenario, robot), assembly.make_sensors(scenario, robot)
    assert act.latency == 1 and sen.latency == 2
    assert np.isfinite(act.effort).all() and np.isfinite(act.velocity).all()
    assert np.all(act.lag_a < 1.0) and np.isfinite(act.rate).all()
    assert np.all(sen.sigma > 0) and np.all(sen.delta > 0)
    assert assembly.make_actuators(scenario_for("case-a", ["hsmnn"], 0.05), robot).is_identity


@pytest.mark.parametrize(
    "extra",
    [
        ["--breakdown", "--floor"],
        ["--paths", "interpreted", "pure"],
        ["--paper"],
        ["--command-filter"],
    ],
)
def test_closed_loop_options_run(extra: list[str]) -> None:
    done = subprocess.run(
        [
            sys.executable,
            str(BENCH / "closed_loop.py"),
            "--cases",
            "case-b",
            "--controllers",
            "smnn",
            "--duration",
            "0.05",
            "--repeat",
            "1",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "case-b  smnn" in done.stdout
    if "--paper" in extra:  # the paper's law beside the aware one, and the cost ratio
        assert "case-b  smnn/paper" in done.stdout
        assert "case-b bare smnn: " in done.stdout and "ratio" in done.stdout
    if "--command-filter" in extra:  # the filter's cost per step over none
        assert "command filter on per step over off" in done.stdout
        assert "case-b bare smnn: " in done.stdout and "ratio" in done.stdout


def test_open_loop_runs_on_every_plant_path() -> None:
    data = run_json(
        "open_loop.py", "--robots", "diff-drive-base", "--duration", "0.05", "--repeat", "1"
    )
    paths = {r["path"] for r in data["results"]}
    assert paths == {"compiled", "interpreted", "numpy"}
    assert all(r["ratio"] > 0 and r["relative_energy_drift"] < 1e-6 for r in data["results"])


def test_sweep_throughput_runs() -> None:
    data = run_json(
        "sweep_throughput.py",
        "--scenario",
        "case-b",
        "--samples",
        "2",
        "--duration",
        "0.05",
        "--workers",
        "1",
    )
    (row,) = data["results"]
    assert row["runs"] == 4 and row["statuses"] == ["ok"] and row["ratio"] == 1.0


def test_mujoco_plant_benchmark_prints_both_plants() -> None:
    pytest.importorskip("mujoco")
    data = run_json(
        "mujoco_plant.py", "--robots", "diff-drive-base", "--number", "20", "--repeat", "2"
    )
    row = data["results"]["diff-drive-base"]
    assert {"reduced_us", "mujoco_us", "ratio", "mj_step_us", "validity_us"} <= set(row)
    assert all(row[key] > 0 for key in ("reduced_us", "mujoco_us", "ratio"))


def test_mujoco_closed_loop_benchmark_times_both_plants() -> None:
    pytest.importorskip("mujoco")
    data = run_json("mujoco_plant.py", "--closed-loop", "--duration", "0.05", "--repeat", "1")
    for row in data["closed_loop"].values():
        for plant in ("reduced", "mujoco"):
            assert row[plant]["status"] == "ok" and row[plant]["us_per_step"] > 0
            assert row[plant]["cpu_us_per_step"] > 0
        assert row["mujoco"]["max_slip"] is not None and row["reduced"]["max_slip"] is None
        cpu = row["mujoco"]["cpu_us_per_step"] / row["reduced"]["cpu_us_per_step"]
        assert row["cpu_ratio"] == pytest.approx(cpu)


def test_tune_throughput_runs() -> None:
    data = run_json(
        "tune_throughput.py",
        "--trials",
        "2",
        "--train",
        "1",
        "--duration",
        "0.05",
        "--workers",
        "1",
    )
    (row,) = data["results"]
    assert row["trials"] == 2 and row["ratio"] == 1.0 and row["trials_per_minute"] > 0


@pytest.mark.slow  # 12 short TIAGo closed loops (warm-up, ticks, loop; CTC and QP): ~40 s
def test_qp_tick_prints_the_tick_times() -> None:
    data = run_json("qp_tick.py", "--duration", "0.02")
    assert set(data["results"]) == {"tiago-dual-realistic", "tiago-ee"}
    for row in data["results"].values():
        qp, ctc = row["qp"], row["ctc"]
        assert qp["tick_us"] > 0 and ctc["tick_us"] > 0 and 0.0 <= qp["solver_share"] <= 1.0
        assert qp["us_per_step"] > 0 and row["tick_ratio"] > 0 and row["closed_loop_ratio"] > 0
    assert data["target_us"] == 60.0


@pytest.mark.slow  # two fresh mmctrl processes (imports, numba's cache, matplotlib): 10-70 s
def test_commands_splits_each_command_into_its_phases() -> None:
    data = run_json(
        "commands.py", "--cases", "case-b", "--commands", "run", "--duration", "0.02",
        "--repeat", "1",
    )  # fmt: skip
    rows = data["results"]["case-b"]
    assert set(rows) == {"run", "run --no-figures"}
    phases = ("startup", "import", "build", "kernels", "simulation", "studies", "figures")
    phases += ("writing", "other")
    for row in rows.values():
        assert all(row[p] >= 0 and row[f"{p}_cpu"] >= 0 for p in phases)
        assert abs(sum(row[p] for p in phases) - row["wall"]) < 0.05  # every second billed
        assert abs(sum(row[f"{p}_cpu"] for p in phases) - row["cpu"]) < 0.05
        assert row["simulation"] > 0 and row["import"] > 0 and row["studies"] == 0
        assert row["build"] > 0 and row["kernels"] > 0  # billed where they happen
        assert 0 < row["overhead_cpu"] < row["cpu"]
    assert data["overhead_target"] == {}  # checked on compare --no-figures only
    assert rows["run"]["figures"] > 0 and rows["run --no-figures"]["figures"] == 0
    assert rows["run"]["figures_ratio"] > 0
