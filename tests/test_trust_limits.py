"""Limits checked before anything is allocated (mmctrl.limits): each oversized input is
refused from a subprocess with exit 2, one line on stderr, within 5 s and under 1 GB of
resident memory; a sweep run whose worker dies is an error row and the sweep goes on."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
import tracemalloc
from itertools import islice
from pathlib import Path
from typing import Any

import psutil
import pytest

from mmctrl import limits
from mmctrl.errors import ParameterError, RobotDescriptionError
from mmctrl.studies import assembly
from mmctrl.studies.scenario import Scenario, load_scenario
from mmctrl.studies.sweep import iter_samples, plan_samples, read_table, run_sweep

WALL_S = 5.0
RSS_BYTES = 1_000_000_000

_INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
)


def chain_urdf(path: Path, links: int) -> Path:
    """A differential-drive base carrying one revolute chain of ``links`` links."""
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="chain">',
        f'<link name="base_link">{_INERTIAL}</link>',
    ]
    for side, y in (("right", -0.3), ("left", 0.3)):
        cyl = '<geometry><cylinder radius="0.1" length="0.05"/></geometry>'
        parts.append(
            f'<link name="wheel_{side}">{_INERTIAL}<visual>{cyl}</visual>'
            f"<collision>{cyl}</collision></link>"
        )
        parts.append(
            f'<joint name="wheel_{side}_joint" type="continuous"><parent link="base_link"/>'
            f'<child link="wheel_{side}"/><origin xyz="0 {y} 0" rpy="-1.5707963 0 0"/>'
            '<axis xyz="0 0 1"/></joint>'
        )
    parent = "base_link"
    for i in range(links):
        parts.append(f'<link name="l{i}">{_INERTIAL}</link>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
            '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
        )
        parent = f"l{i}"
    parts.append("</robot>")
    path.write_text("\n".join(parts))
    return path


def run_cli(
    args: list[str], cwd: Path, kill_after: float = 3 * WALL_S
) -> tuple[int, str, float, int]:
    """Run ``mmctrl`` in a subprocess: exit code, stderr, wall time [s], peak RSS [bytes]
    (polled every 10 ms; a child still running after ``kill_after`` seconds, 3x the time
    budget by default, is killed and fails the test)."""
    err = cwd / "stderr.txt"
    start = time.perf_counter()
    with err.open("w") as fh:
        proc = psutil.Popen(
            [sys.executable, "-m", "mmctrl.cli", *args],
            stdout=subprocess.DEVNULL,
            stderr=fh,
            stdin=subprocess.DEVNULL,
            cwd=cwd,
        )
        peak = 0
        while proc.poll() is None:
            with contextlib.suppress(psutil.Error):
                peak = max(peak, proc.memory_info().rss)
            if time.perf_counter() - start > kill_after:
                proc.kill()
            time.sleep(0.01)
    wall = time.perf_counter() - start
    return proc.returncode, err.read_text(), wall, peak


def assert_refused(args: list[str], cwd: Path, *needles: str) -> str:
    code, err, wall, peak = run_cli(args, cwd)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("mmctrl: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert wall < WALL_S, f"{wall:.1f} s"
    assert peak < RSS_BYTES, f"{peak / 1e6:.0f} MB"
    return lines[0]


# ------------------------------------------------------------------ URDF size


def test_10000_link_chain_refused_before_pinocchio(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "chain.urdf", 10_000)
    line = assert_refused(["inspect", str(urdf)], tmp_path, "10002 joints", "limit of 200")
    assert "--max-joints" in line and "max_joints" in line  # says how to raise it


def test_400_link_chain_refused_by_default(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "chain.urdf", 400)
    assert_refused(["inspect", str(urdf), "--json"], tmp_path, "402 joints")


def test_oversized_urdf_never_reaches_pinocchio(tmp_path: Path, monkeypatch: Any) -> None:
    import mmctrl.model.robot as robot_module

    def boom(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("Pinocchio was called")

    monkeypatch.setattr(robot_module.pin, "buildModelFromUrdf", boom)
    urdf = chain_urdf(tmp_path / "chain.urdf", 10_000)
    with pytest.raises(RobotDescriptionError, match="over the limit of 200"):
        robot_module.load_robot(urdf)
    # raising the joint limit leaves the depth limit, which never exceeds the hard one
    with pytest.raises(RobotDescriptionError, match="more than 256 joints deep"):
        robot_module.load_robot(urdf, max_joints=20_000)
    with pytest.raises(RobotDescriptionError, match="hard limit of 1000"):
        robot_module.load_robot(urdf, max_joints=20_000, max_depth=5000)


def test_depth_limit_and_raising_it(tmp_path: Path) -> None:
    from mmctrl.model.robot import load_robot

    urdf = chain_urdf(tmp_path / "chain.urdf", 12)
    with pytest.raises(RobotDescriptionError, match="more than 8 joints deep.*max_depth"):
        load_robot(urdf, max_depth=8, visuals=False)
    with pytest.raises(RobotDescriptionError, match="has 14 joints, over the limit of 10"):
        load_robot(urdf, max_joints=10, visuals=False)
    robot = load_robot(urdf, max_joints=14, max_depth=12, visuals=False)
    assert len(robot.arm_joints) == 12


# ------------------------------------------------------------------ run size


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--duration", "1e9"], "over the memory budget of 2 GB"),
        (["--duration", "1e300"], "more than 2^53"),  # not even countable
        (["--set", "dt=1e-12"], "over the memory budget"),
        (["--duration", "3e4"], "limits.memory="),
        (["--set", "substeps=1000000000"], "limits.substeps="),
        (["--fps", "1e9", "--replay", "r.html"], "over the control rate"),
        (["--controller", "hsmnn", "--set", "controllers.hsmnn.hidden=100000000"], "MAX_HIDDEN"),
        (["--controller", "nn", "--set", "controllers.nn.hidden=1e308"], "MAX_HIDDEN"),
    ],
)
def test_oversized_run_refused(tmp_path: Path, extra: list[str], needle: str) -> None:
    args = ["run", "case-b", "--quiet", "--no-figures", "--out", str(tmp_path / "out"), *extra]
    assert_refused(args, tmp_path, needle)
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_compare_budget_counts_every_controller() -> None:
    from mmctrl.studies.experiment import run_scenario

    # one log of 2000 s at 1 kHz fits 2 GB, four of them do not
    sc = load_scenario("case-b").with_value("duration", 2000.0)
    robot = assembly.load_robot(sc)
    assert assembly.check_run_size(sc, robot, 1) == 2_000_000
    with pytest.raises(ParameterError, match=r"\(4 controllers\)"):
        run_scenario(sc)
    # the budget is raisable by a key
    assert assembly.check_run_size(sc.with_value("limits.memory", 1e10), robot, 4) == 2_000_000


def test_run_size_counts_the_actuator_and_sensor_buffers() -> None:
    """tau_cmd (n per row) counts once actuators are in the loop, the latency FIFOs and the
    sensors' block of normals once per run: a budget of exactly the estimate passes, one
    float less is refused."""
    from mmctrl.limits import estimate_log_bytes
    from mmctrl.plants.sensors import BLOCK

    sc = load_scenario("case-a").with_value("duration", 10.0)
    robot = assembly.load_robot(sc)
    nv, n, na = robot.nv, robot.n, len(robot.arm_joints)
    rows = 10_001

    def fits(scenario: Scenario, budget: float) -> bool:
        try:
            assembly.check_run_size(scenario.with_value("limits.memory", budget), robot, 2)
        except ParameterError as exc:
            assert "memory budget" in str(exc)
            return False
        return True

    bare = 2 * estimate_log_bytes(rows, nv, n, na)
    assert fits(sc, bare) and not fits(sc, bare - 8)  # case-a: limits = "none"
    urdf = sc.with_value("plant.actuators.limits", "urdf")
    assert not fits(urdf, bare)
    with_cmd = 2 * estimate_log_bytes(rows, nv, n, na, actuated=True)
    assert with_cmd - bare == 2 * rows * n * 8
    assert fits(urdf, with_cmd) and not fits(urdf, with_cmd - 8)
    # latencies: the actuators' FIFO (k n), the sensors' (k (nv + n)), normals, previous counts
    k = 7
    late = urdf.with_value("plant.actuators.latency", k).with_value("plant.sensors.latency", k)
    buffers = k * n + k * (nv + n) + BLOCK * (3 + na + n) + (2 + na)
    need = 2 * estimate_log_bytes(rows, nv, n, na, actuated=True, buffers=buffers)
    assert need - with_cmd == 2 * 8 * buffers
    assert fits(late, need) and not fits(late, need - 8)


def test_simulate_checks_before_allocating() -> None:
    from mmctrl.model.dynamics import ReducedDynamics
    from mmctrl.plants.reduced import TruePlant
    from mmctrl.sim.simulate import OpenLoop, simulate

    sc = load_scenario("case-b")
    built = assembly.build(sc)
    plant = TruePlant(built.robot, ())
    ctrl = OpenLoop(ReducedDynamics(built.robot))
    kw: dict[str, Any] = {"duration": 1e300, "dt": 1e-12}
    with pytest.raises(ParameterError, match="memory_budget="):
        simulate(plant, ctrl, built.reference, built.coords0, **kw)
    with pytest.raises(ParameterError, match="max_substeps=2000"):
        simulate(plant, ctrl, built.reference, built.coords0, duration=0.01, substeps=2000)
    with pytest.raises(ParameterError, match="memory budget of 1 kB"):
        simulate(plant, ctrl, built.reference, built.coords0, duration=0.1, memory_budget=1e3)


def test_fps_checked_and_capped() -> None:
    assert limits.check_fps(30.0, 1e-3) == 30.0
    assert limits.check_fps(1e9, 1e-3) == 1000.0  # a replay of saved logs: lowered
    for bad in (0.0, -5.0, float("nan"), float("inf")):
        with pytest.raises(ParameterError, match="finite number > 0"):
            limits.check_fps(bad)
    with pytest.raises(ParameterError, match="at most 1000"):
        limits.check_fps(1e9, 1e-3, refuse=True)


def test_hidden_limit_raisable_in_python(monkeypatch: Any) -> None:
    from mmctrl.controllers.hsmnn import HSMNNParams

    with pytest.raises(ParameterError, match=r"in \[1, 10000\]"):
        HSMNNParams(hidden=10_001)
    monkeypatch.setattr(limits, "MAX_HIDDEN", 20_000)
    assert HSMNNParams(hidden=10_001).hidden == 10_001


# ------------------------------------------------------------------ sweeps


def test_sweep_huge_samples_refused(tmp_path: Path) -> None:
    args = ["sweep", "case-b", "--samples", "1000000000", "--out", str(tmp_path / "s")]
    args += ["--vary", "controllers.hsmnn.k_v=uniform(2,20)", "--quiet", "--no-figures"]
    assert_refused(args, tmp_path, "limit of 1000000 samples")
    assert not (tmp_path / "s" / "runs.csv").exists()


def test_sweep_choice_of_a_huge_network_refused_before_any_worker(tmp_path: Path) -> None:
    """The reported case: one choice of 1e8 hidden units got a worker OOM-killed."""
    args = ["sweep", "case-b", "--samples", "4", "--controllers", "hsmnn"]
    args += ["--vary", "controllers.hsmnn.hidden=choice(3,100000000)", "--quiet", "--no-figures"]
    assert_refused([*args, "--out", str(tmp_path / "s")], tmp_path, "MAX_HIDDEN", "100000000")
    assert not (tmp_path / "s" / "runs.csv").exists()


def test_samples_drawn_lazily() -> None:
    sc = load_scenario("case-b")
    vary = {"controllers.hsmnn.k_v": "uniform(2, 20)", "seed": "choice(1, 2, 3)"}
    tracemalloc.start()
    first = list(islice(iter_samples(sc, vary, limits.MAX_SAMPLES, seed=3), 5000))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 20_000_000  # a chunk of draws, not a million samples
    # chunked draws are the plan of one big draw (sweeps resume on the same values)
    assert first == plan_samples(sc, vary, 5000, seed=3)
    assert first[:4097] == plan_samples(sc, vary, 4097, seed=3)


def test_sweep_worker_killed_is_an_error_row(tmp_path: Path, monkeypatch: Any) -> None:
    sc = load_scenario("case-b").with_value("duration", 0.05).with_value("uncertainty.0.time", 0.01)
    vary = {"controllers.ctc.kinematic": "choice('kanayama')"}
    kw: dict[str, Any] = {"out": tmp_path / "s", "workers": 2, "progress": False}
    kw["figures"] = False
    monkeypatch.setenv("MMCTRL_SWEEP_TEST_KILL", "1:ctc")  # the OOM killer's stand-in
    result = run_sweep(sc, vary, 3, ["ctc"], **kw)
    status = {(r["sample"], r["controller"]): r for r in result.rows}
    assert [status[(i, "ctc")]["status"] for i in range(3)] == ["ok", "error", "ok"]
    assert "killed by SIGKILL" in status[(1, "ctc")]["message"]
    # a resume keeps the error row; --retry-errors runs it again
    again = run_sweep(sc, vary, 3, ["ctc"], **kw)
    assert again.ran == 0 and again.resumed == 3
    monkeypatch.delenv("MMCTRL_SWEEP_TEST_KILL")
    retried = run_sweep(sc, vary, 3, ["ctc"], retry_errors=True, **kw)
    assert retried.ran == 1
    assert [r["status"] for r in read_table(tmp_path / "s")] == ["ok", "ok", "ok"]
    assert os.environ.get("MMCTRL_SWEEP_TEST_KILL") is None


def test_scenario_key_raises_the_joint_limit(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "chain.urdf", 12)
    sc = load_scenario("case-b").with_value("robot.urdf", str(urdf))
    with pytest.raises(Exception, match=r"14 joints, over the limit of 10.*max_joints"):
        assembly.load_robot(sc.with_value("robot.max_joints", 10))
    assert len(assembly.load_robot(sc.with_value("robot.max_joints", 14)).arm_joints) == 12


def test_a_log_cannot_raise_the_joint_limit(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from mmctrl.viz.runs import robot_for_log

    urdf = chain_urdf(tmp_path / "chain.urdf", 400)
    spec = {"source": str(urdf), "max_joints": 100_000, "max_depth": 1000}
    log: Any = SimpleNamespace(meta={"robot_spec": spec})
    with pytest.raises(RobotDescriptionError, match="402 joints, over the limit of 200"):
        robot_for_log(log)


def test_dask_killed_worker_is_an_error_row(tmp_path: Path, monkeypatch: Any) -> None:
    distributed = pytest.importorskip("distributed")
    import dask

    sc = load_scenario("case-b").with_value("duration", 0.05).with_value("uncertainty.0.time", 0.01)
    vary = {"controllers.ctc.kinematic": "choice('kanayama')"}
    monkeypatch.setenv("MMCTRL_SWEEP_TEST_KILL", "0:ctc")
    with (
        dask.config.set(  # one retry: the task killing its worker twice is KilledWorker
            {
                "distributed.scheduler.allowed-failures": 1,
                "distributed.scheduler.worker-saturation": 1.0,
            }
        ),
        distributed.LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
    ):
        result = run_sweep(
            sc,
            vary,
            2,
            ["ctc"],
            scheduler=cluster.scheduler_address,
            out=tmp_path / "s",
            progress=False,
            figures=False,
        )
    assert [r["status"] for r in result.rows] == ["error", "ok"]
    assert "KilledWorker" in result.rows[0]["message"]


# ------------------------------------------------------------------ geometry and meshes


def shapes_urdf(path: Path, boxes: int, extra: str = "") -> Path:
    """The chain robot without links, its base carrying ``boxes`` collision boxes."""
    text = chain_urdf(path, 0).read_text()
    many = "".join(
        f'<collision><origin xyz="{0.001 * i} 0 0"/><geometry><box size="0.1 0.1 0.1"/>'
        "</geometry></collision>"
        for i in range(boxes)
    )
    text = text.replace(
        f'<link name="base_link">{_INERTIAL}', f'<link name="base_link">{_INERTIAL}{many}{extra}'
    )
    path.write_text(text)
    return path


def sparse_stl(path: Path, triangles: int) -> Path:
    """A binary STL of ``triangles`` (degenerate) triangles, its body a hole in the file."""
    with path.open("wb") as fh:
        fh.write(b"\0" * 80 + triangles.to_bytes(4, "little"))
        fh.truncate(84 + 50 * triangles)
    return path


def small_stl(path: Path, triangles: int) -> Path:
    """A binary STL of ``triangles`` small real triangles."""
    import struct

    body = b"".join(
        struct.pack("<12fH", 0, 0, 1, 0, 0, 0.01 * i, 0.1, 0, 0.01 * i, 0, 0.1, 0.01 * i, 0)
        for i in range(triangles)
    )
    path.write_bytes(b"\0" * 80 + struct.pack("<I", triangles) + body)
    return path


@pytest.mark.parametrize("boxes", [5_000, 20_000])
def test_thousands_of_collision_boxes_refused_before_pinocchio(tmp_path: Path, boxes: int) -> None:
    urdf = shapes_urdf(tmp_path / "boxes.urdf", boxes)
    line = assert_refused(["inspect", str(urdf)], tmp_path, f"{boxes + 4} <visual> and")
    assert "over the limit of 1000" in line and "--max-geometries" in line
    assert "max_geometries" in line


def test_geometry_limit_raised(tmp_path: Path) -> None:
    from mmctrl.model.robot import load_robot

    urdf = shapes_urdf(tmp_path / "boxes.urdf", 20)
    with pytest.raises(RobotDescriptionError, match="24 <visual> and <collision> elements"):
        load_robot(urdf, max_geometries=10, visuals=False)
    assert load_robot(urdf, max_geometries=24, visuals=False).radius == pytest.approx(0.1)


def test_a_254_joint_chain_refused_before_pinocchio(tmp_path: Path) -> None:
    urdf = chain_urdf(tmp_path / "chain.urdf", 252)
    line = assert_refused(["inspect", str(urdf)], tmp_path, "254 joints, over the limit of 200")
    assert "--max-joints" in line and "max_joints" in line


def test_fixed_joints_are_not_counted(tmp_path: Path) -> None:
    from mmctrl.model.urdf_check import check_urdf

    chain = chain_urdf(tmp_path / "chain.urdf", 250)
    with pytest.raises(RobotDescriptionError, match="252 joints, over the limit of 200"):
        check_urdf(chain)
    fixed = tmp_path / "fixed.urdf"
    fixed.write_text(chain.read_text().replace('type="revolute"', 'type="fixed"'))
    assert len(check_urdf(fixed).joints) == 252


def test_a_50mb_collision_stl_is_never_opened(tmp_path: Path) -> None:
    """Physics needs no collision mesh: inspect does not read it (it took 29 s and 1.25 GB)."""
    (tmp_path / "robot").mkdir()
    sparse_stl(tmp_path / "robot" / "big.stl", 1_000_000)
    mesh = '<collision><geometry><mesh filename="big.stl"/></geometry></collision>'
    urdf = shapes_urdf(tmp_path / "robot" / "mm.urdf", 0, mesh)
    code, err, wall, peak = run_cli(["inspect", str(urdf)], tmp_path)
    assert code == 0, err
    assert peak < RSS_BYTES, f"{peak / 1e6:.0f} MB"


def test_a_50mb_visual_stl_refused_before_reading(tmp_path: Path) -> None:
    (tmp_path / "robot").mkdir()
    sparse_stl(tmp_path / "robot" / "big.stl", 1_000_000)
    mesh = '<visual><geometry><mesh filename="big.stl"/></geometry></visual>'
    urdf = shapes_urdf(tmp_path / "robot" / "mm.urdf", 0, mesh)
    (tmp_path / "sc.toml").write_text(
        f'name = "big"\nduration = 0.01\ndt = 0.001\n[robot]\nurdf = "{urdf}"\n'
        '[reference.base]\ntype = "line"\nstart = [0.0, 0.0]\nheading_deg = 0.0\n'
        "speed = 0.2\n[initial]\npose = [0.0, 0.05, 0.0]\n"
        '[controllers.ctc]\nkinematic = "kanayama"\n'
    )
    args = ["run", "sc.toml", "--quiet", "--no-figures", "--out", str(tmp_path / "out")]
    args += ["--replay", str(tmp_path / "out" / "r.html")]
    line = assert_refused(args, tmp_path, "50000084 bytes", "over the limit of 32000000")
    assert "max_mesh_bytes" in line
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_the_mesh_files_together_are_limited(tmp_path: Path) -> None:
    from mmctrl.model.robot import load_robot

    (tmp_path / "robot").mkdir()
    meshes = ""
    for name in ("a.stl", "b.stl"):
        small_stl(tmp_path / "robot" / name, 10)
        meshes += f'<visual><geometry><mesh filename="{name}"/></geometry></visual>'
    urdf = shapes_urdf(tmp_path / "robot" / "mm.urdf", 0, meshes)
    with pytest.raises(
        RobotDescriptionError,
        match="2 mesh files take 1168 bytes, over the limit of 1000.*max_mesh_bytes",
    ):
        load_robot(urdf, max_mesh_bytes=1000)
    with pytest.raises(RobotDescriptionError, match="584 bytes, over the limit of 500"):
        load_robot(urdf, max_mesh_bytes=500)
    assert len(load_robot(urdf, max_mesh_bytes=1168).visual_model.geometryObjects) == 4
    assert load_robot(urdf, max_mesh_bytes=10, visuals=False).visual_model is None
