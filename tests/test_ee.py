"""End-effector references (mmctrl.signals.ee), their scenario keys ([reference.ee.NAME])
and the IK layer (mmctrl.signals.ik) that turns them into arm joint references."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mmctrl.errors import ParameterError, ScenarioError
from mmctrl.kernels.layout import arm_columns
from mmctrl.signals import ik
from mmctrl.signals.ee import CirclePath, LinePath, PathTask, WaypointPath
from mmctrl.signals.reference import Lemniscate
from mmctrl.studies import assembly
from mmctrl.studies.scenario import Scenario, load_scenario

# ------------------------------------------------------------------ the maths


def _rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


PATHS = {
    "circle": CirclePath((0.5, -0.6, 0.9), 0.1, 0.2, (0.3, 1.0, 0.2)),
    "line": LinePath((0.0, 0.0, 1.0), (1.0, 2.0, 0.0), 0.4),  # moving until t = 5.6 s
    "waypoints": WaypointPath(((0, 0, 0, 1), (1, 1, 0, 1), (2, 1, 1, 0), (3, 0, 0, 0))),
}


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("relative_to", ["world", "base"])
@pytest.mark.parametrize("ramp", [0.0, 1.5])
def test_target_rates_are_the_derivatives_of_the_target(path, relative_to, ramp):
    """Central differences of target(t): the velocity of the position, the acceleration of
    the velocity, the angular velocity of the rotation (R' R^T = [w]x) and its rate, for
    a path in the world and one moving with a cart on a lemniscate (turning, speeding up)
    whose root joint is turned and lifted, with and without the start ramp."""
    root = (_rotation(1), np.array([0.1, 0.2, 0.3]))
    task = PathTask(
        "a",
        "f",
        ("j",),
        1.0,
        PATHS[path],
        relative_to,
        Lemniscate((0.0, 1.0), 2.0, 20.0),
        root,
        _rotation(0),
        ramp,
    )
    h = 1e-5
    for t in (0.3, 1.1, 2.2):
        a, b, c = task.target(t - h), task.target(t), task.target(t + h)
        assert np.allclose((c.position - a.position) / (2 * h), b.velocity, atol=1e-8)
        assert np.allclose((c.velocity - a.velocity) / (2 * h), b.acceleration, atol=1e-7)
        skew = (c.rotation @ a.rotation.T - a.rotation @ c.rotation.T) / (4 * h)
        omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
        assert np.allclose(omega, b.angular_velocity, atol=1e-8)
        rate = (c.angular_velocity - a.angular_velocity) / (2 * h)
        assert np.allclose(rate, b.angular_acceleration, atol=1e-7)
        assert np.allclose(task.positions(np.array([t]))[0], b.position)
    if relative_to == "base":  # the path turns with the cart: its velocity is not the path's
        assert not np.allclose(
            task.target(2.2).velocity, PATHS[path].derivatives(np.array([2.2]))[1][0] @ root[0].T
        )


def test_paths_closed_forms():
    """The circle starts at its top (center + R u, u = +z projected on the plane), runs at
    its speed at the radius; the line holds its end on arrival; the waypoints hold their
    first and last points outside their times; free orientation gives no rotation."""
    circle = CirclePath((1.0, 2.0, 3.0), 0.5, 0.25, (0.0, 1.0, 0.0))
    p, dp, ddp = circle.derivatives(np.array([0.0, 1.0]))
    assert np.allclose(p[0], (1.0, 2.0, 3.5))
    assert np.allclose(np.linalg.norm(dp, axis=1), 0.25)
    assert np.allclose(np.linalg.norm(ddp, axis=1), 0.25**2 / 0.5)
    assert np.allclose(np.linalg.norm(p - (1.0, 2.0, 3.0), axis=1), 0.5)
    line = LinePath((0.0, 0.0, 0.0), (3.0, 4.0, 0.0), 1.0)
    p, dp, _ = line.derivatives(np.array([2.0, 7.0]))
    assert np.allclose(p, [(1.2, 1.6, 0.0), (3.0, 4.0, 0.0)])
    assert np.allclose(dp, [(0.6, 0.8, 0.0), (0.0, 0.0, 0.0)])
    points = WaypointPath(((1.0, 0, 0, 0), (2.0, 1, 1, 1), (3.0, 2, 0, 0)))
    p, dp, ddp = points.derivatives(np.array([0.0, 4.0]))
    assert np.allclose(p, [(0, 0, 0), (2, 0, 0)]) and not dp.any() and not ddp.any()
    free = PathTask("a", "f", ("j",), 0.0, circle)
    assert free.target(1.0).rotation is None


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: CirclePath((0, 0, 0), 0.1, 0.1, (0, 0, 0)), "circle normal"),
        (lambda: LinePath((0, 0, 0), (0, 0, 0), 0.1), "coincide"),
        (lambda: WaypointPath(((0, 0, 0, 0), (0, 1, 1, 1))), "strictly increase"),
        (lambda: PathTask("a", "f", ("j",), 0.0, PATHS["line"], "base"), "base reference"),
        (lambda: PathTask("a", "f", ("j",), 0.0, PATHS["line"], "arm"), "relative_to"),
    ],
)
def test_bad_paths(make, message):
    with pytest.raises(ParameterError, match=message):
        make()


# ------------------------------------------------------------ scenario keys

CIRCLE = {
    "frame": "right_arm_tool",
    "type": "circle",
    "center": [1.0, -0.5, 0.8],  # the right arm moves in the base's x-z plane at y = -0.5
    "radius": 0.1,
    "speed": 0.2,
    "normal": [0.0, 1.0, 0.0],
    "relative_to": "base",
    "orientation": "free",
    "settle": 0.5,
}


def _table(**ee: Any) -> dict[str, Any]:
    """case-a shortened to 1.5 s, from the reference's start without uncertainty, the left
    arm on its sinusoid, ``ee`` its EE tasks."""
    table = copy.deepcopy(load_scenario("case-a").table)
    table["duration"] = 1.5
    table["uncertainty"] = []
    table["reference"]["ramp"] = 0.5
    del table["reference"]["arms"]["right"]
    table["initial"]["arms"] = {"right": [-0.6, -1.0], "left": -1.0}
    table["initial"]["pose"] = [2.0, 0.0, 0.0]  # the reference's start
    table["reference"]["ee"] = ee
    return table


def _scenario(tmp_path: Path | None = None, **ee: Any) -> Scenario:
    return Scenario.from_dict(_table(**ee), source="ee.toml", base_dir=tmp_path)


def _with(**changes: Any) -> dict[str, Any]:
    spec = {**CIRCLE, **changes}
    return {k: v for k, v in spec.items() if v is not None}


@pytest.mark.parametrize(
    "spec, message",
    [
        (_with(type="square"), "reference.ee.pen.type: must be one of circle, line, waypoints"),
        (_with(radius=None), "reference.ee.pen.radius: missing value"),
        (_with(start=[0, 0, 0]), "reference.ee.pen.start: unknown key; allowed: frame, type"),
        (_with(radius=-1.0), "reference.ee.pen.radius: must be"),
        (_with(speed=0.0), "reference.ee.pen.speed: must be a finite number > 0"),
        (_with(settle=-1.0), "reference.ee.pen.settle: must be a finite number >= 0"),
        (_with(center=[1, 2]), "reference.ee.pen.center: must have 3 entries, got 2"),
        (_with(normal=[0, 0, 0]), "reference.ee.pen.normal: must not be zero"),
        (_with(relative_to="arm"), "reference.ee.pen.relative_to: must be one of world, base"),
        (_with(orientation="keep"), "reference.ee.pen.orientation: must be one of hold, free"),
        (_with(frame=3), "reference.ee.pen.frame: must be text"),
        (
            {
                "frame": "right_arm_tool",
                "type": "line",
                "start": [1, 0, 0],
                "end": [1, 0, 0],
                "speed": 1,
            },
            "reference.ee.pen.end: must differ from start",
        ),
        (
            {"frame": "right_arm_tool", "type": "waypoints"},
            r"reference.ee.pen: give points = \[\[t, x, y, z\], \.\.\.\] or file \(one of",
        ),
        (
            {"frame": "right_arm_tool", "type": "waypoints", "points": [[0, 1, 2, 3], [1, 2, 3]]},
            r"reference.ee.pen.points\[1\]: must have 4 entries, got 3",
        ),
        (
            {
                "frame": "right_arm_tool",
                "type": "waypoints",
                "points": [[0, 1, 2, 3], [0, 2, 3, 4]],
            },
            r"reference.ee.pen.points\[1\]: t = 0 s must be after the previous row's 0 s",
        ),
        (
            {"frame": "right_arm_tool", "type": "waypoints", "points": [[0, 1, 2, 3]]},
            "reference.ee.pen.points: must be a list of 2 or more",
        ),
    ],
)
def test_bad_ee_tables_are_one_line_errors(spec, message):
    with pytest.raises(ScenarioError, match=f"^ee.toml: {message}") as info:
        _scenario(pen=spec)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "spec, message",
    [
        (
            _with(frame="right_arm_tol"),
            "reference.ee.pen.frame: no frame 'right_arm_tol' on dual-arm.*right_arm_tool",
        ),
        (
            _with(frame="left_arm_tool"),
            "reference.ee.pen.frame: frame 'left_arm_tool' has no joint to move: its chain",
        ),
        (
            _with(frame="base_link"),
            "reference.ee.pen.frame: frame 'base_link' has no joint to move: its chain holds no",
        ),
        (_with(radius=2.0), "reference.ee.pen: frame right_arm_tool cannot reach its target"),
        (_with(speed=4.0, radius=0.3), "reference.ee.pen: frame right_arm_tool cannot reach"),
        (
            {"frame": "right_arm_tool", "type": "waypoints", "file": "../x.csv"},
            "reference.ee.pen.file: ../x.csv: lies outside the scenario's folder",
        ),
        (
            {"frame": "right_arm_tool", "type": "waypoints", "file": "bad.csv"},
            "reference.ee.pen.file: bad.csv line 2: expected 4 columns",
        ),
        (
            {"frame": "right_arm_tool", "type": "waypoints", "file": "back.csv"},
            "reference.ee.pen.file: back.csv: the times must strictly increase",
        ),
    ],
)
def test_bad_ee_tasks_against_the_robot(tmp_path, spec, message):
    """The frame (close matches named), its joints (none left to move), an unreachable
    target (too far; too fast for the joints' speed limits) and the waypoint file (confined,
    its columns, its times) fail when the scenario is built, on one line."""
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "bad.csv").write_text("t,x,y,z\n0,1,2\n")
    (folder / "back.csv").write_text("t,x,y,z\n0,1,-0.5,0.8\n0,1,-0.5,0.9\n")
    (tmp_path / "x.csv").write_text("0,1,2,3\n1,1,2,3\n")
    scenario = _scenario(folder, pen=spec)
    with pytest.raises(ScenarioError, match=f"^ee.toml: {message}") as info:
        assembly.build(scenario)
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------- the IK layer


@pytest.fixture(scope="module")
def built() -> assembly.Built:
    return assembly.build(_scenario(pen=CIRCLE))


def _fk(built: assembly.Built, frame: str, t: np.ndarray) -> np.ndarray:
    """The frame's world position at the joint references (the base on its reference)."""
    robot = built.robot
    model, data = robot.model, robot.model.createData()
    rows = built.reference.table(t)
    q_d = arm_columns(len(robot.arm_joints))[0]
    out = []
    for row in rows:
        coords = robot.coordinates(row[:3])
        coords[robot.arm_coordinate_indices()] = row[q_d]
        pin.framesForwardKinematics(model, data, robot.configuration(coords))
        out.append(data.oMf[model.getFrameId(frame)].translation.copy())
    return np.array(out)


def test_ik_references_put_the_frame_on_its_path(built):
    """After the settle time the joint references (splines through the IK's samples, the
    base at its reference pose) put the frame within the IK's tolerance of its target; the
    moved joints stay within their ranges and the sampled speeds within SPEED_FRACTION of
    the velocity limits; the task moves the right arm only (the left keeps its sinusoid)."""
    (task,) = built.ee_tasks
    assert task.joints == ("right_arm_joint1", "right_arm_joint2")
    t = np.arange(0.0, 1.5, 0.01)
    miss = np.linalg.norm(_fk(built, task.frame, t) - task.positions(t), axis=1)
    assert miss[t >= task.settle].max() < ik.TOLERANCE
    robot = built.robot
    rows = built.reference.table(t)
    q_d, dq_d, _ = arm_columns(len(robot.arm_joints))
    right = [robot.arm_joints.index(j) for j in task.joints]
    for k, name in zip(right, task.joints):
        _, low, high = robot.joint_ranges()[name]
        assert low <= rows[:, q_d][:, k].min() and rows[:, q_d][:, k].max() <= high
    samples = np.abs(np.diff(np.asarray(built.reference.arms.values), axis=0)) / ik.STEP
    assert samples.max() <= ik.SPEED_FRACTION * 10.0 + 1e-9  # dual-arm: 10 rad/s
    left = robot.arm_joints.index("left_arm_joint1")
    # the left arm's reference is the scenario's sinusoid, sin t at the ramp's warped time
    plain = assembly.build(
        Scenario.from_dict({**_table(), "reference": {**_table()["reference"], "ee": {}}})
    )
    assert np.array_equal(rows[:, q_d][:, left], plain.reference.table(t)[:, q_d][:, left])
    assert np.abs(rows[:, dq_d][:, right]).max() > 0.1  # the arm moves


def test_ik_is_deterministic_and_starts_at_the_initial_pose(built):
    again = assembly.build(_scenario(pen=CIRCLE))
    assert np.array_equal(
        again.reference.table(np.linspace(0, 1.5, 31)),
        built.reference.table(np.linspace(0, 1.5, 31)),
    )
    start = built.reference.table(np.array([0.0]))[0]
    q_d, dq_d, _ = arm_columns(len(built.robot.arm_joints))
    assert np.allclose(start[q_d][2:], [-0.6, -1.0])  # the right arm's initial joints
    assert not start[dq_d].any()  # from rest (ramp)


class _Dummy:
    """A controller class that takes end-effector tasks (as qp does)."""

    takes_ee_tasks = True

    def __init__(
        self, nominal: Any, params: Any, *, path: str | None, ee_tasks: tuple[Any, ...]
    ) -> None:
        self.params, self.ee_tasks = params, ee_tasks


def test_make_controller_passes_ee_tasks_to_classes_that_take_them(built, monkeypatch):
    from mmctrl.controllers import CONTROLLERS
    from mmctrl.model.dynamics import ReducedDynamics

    monkeypatch.setitem(CONTROLLERS, "dummy", (_Dummy, CONTROLLERS["ctc"][1]))
    scenario = _scenario(pen=CIRCLE)
    nominal = ReducedDynamics(built.robot)
    made = assembly.make_controller(scenario, "dummy", nominal, built.ee_tasks)
    assert made.ee_tasks == built.ee_tasks and made.ee_tasks[0].name == "pen"
    ctc = assembly.make_controller(scenario, "ctc", nominal, built.ee_tasks)
    assert not hasattr(ctc, "ee_tasks")


# ------------------------------------------------- metrics, figures, replays


@pytest.fixture(scope="module")
def ctc_run(built):
    from mmctrl.studies.experiment import run_controller

    scenario = _scenario(pen=CIRCLE)
    return run_controller(scenario, "ctc", built=built)


def test_ee_metrics_are_the_frames_error_after_the_settle_time(built, ctc_run):
    """The EE metrics: forward kinematics of the logged coordinates against the task's
    reference at the logged times, from the settle time on; the worst task at the top
    level; the summary (``--json``) carries both."""
    from mmctrl.sim.metrics import EE_METRICS, ee_metrics
    from mmctrl.studies.experiment import summary

    (task,) = built.ee_tasks
    log, m = ctc_run.log, ctc_run.metrics
    assert log.status == "ok"
    robot, model = built.robot, built.robot.model
    data = model.createData()
    frame = model.getFrameId(task.frame)
    error = []
    for coords in log.coords:
        pin.framesForwardKinematics(model, data, robot.configuration(coords))
        error.append(data.oMf[frame].translation.copy())
    error = np.linalg.norm(np.array(error) - task.positions(log.t), axis=1)
    after = log.t >= task.settle
    assert m["ee"]["pen"]["ee_max_position_error"] == pytest.approx(error[after].max())
    assert m["ee"]["pen"]["ee_final_position_error"] == pytest.approx(error[-1])
    assert m["ee"]["pen"]["ee_sse_position"] == pytest.approx(
        np.trapezoid(error[after] ** 2, log.t[after])
    )
    assert error[after].max() < error.max()  # the start is off the path: settle matters
    for key in EE_METRICS:
        assert m[key] == m["ee"]["pen"][key]
    assert m["ee_max_position_error"] < 0.05  # CTC with the IK layer on the nominal plant
    out = summary(_scenario(pen=CIRCLE), {"ctc": ctc_run})["controllers"]["ctc"]
    assert out["ee"] == m["ee"] and out["ee_max_position_error"] == m["ee_max_position_error"]
    two = copy.deepcopy(log)
    two.meta["ee_tasks"]["tray"] = dict(two.meta["ee_tasks"]["pen"])
    for what in ("position", "reference"):
        two.signals[f"ee.tray.{what}"] = log.signals[f"ee.pen.{what}"] + 0.5 * (what == "position")
    worst = ee_metrics(two)
    assert worst["ee_final_position_error"] == worst["ee"]["tray"]["ee_final_position_error"]
    assert worst["ee_final_position_error"] > 0.4
    plain = assembly.build(
        Scenario.from_dict({**_table(), "reference": {**_table()["reference"], "ee": {}}})
    )
    assert not plain.ee_tasks
    assert "ee" not in ee_metrics(copy.deepcopy(log).__class__(**{**vars(log), "meta": {}}))


def test_ee_figure_and_replay_line(tmp_path, built, ctc_run, monkeypatch):
    """A figure per end effector (``ee_<name>.png``, beside the others: they are skipped
    here) and the reference path drawn in the replay as a line."""
    from mmctrl.reports import plotting
    from mmctrl.viz.replay import ReplayRobot, build_replay

    monkeypatch.setattr(plotting, "FIGURES", {})
    written = plotting.all_figures({"ctc": ctc_run}, tmp_path)
    assert "ee_pen.png" in written and (tmp_path / "ee_pen.png").stat().st_size > 1000
    log = ctc_run.log
    idx = np.arange(0, len(log.t), 100)
    robot = assembly.load_robot(_scenario(pen=CIRCLE), visuals=True)
    scene = ReplayRobot(
        label="ctc",
        model=robot.model,
        visual_model=robot.visual_model,
        t=log.t[idx],
        q=np.array([robot.configuration(c) for c in log.coords[idx]]),
        ee_references={"pen": log.signals["ee.pen.reference"][idx]},
    )
    commands = build_replay(scene, fps=10.0).recorder.window.commands
    lines = [c for c in commands if c["type"] == "set_object" and "overlays/ee" in c["path"]]
    assert len(lines) == 1 and lines[0]["object"]["object"]["type"] == "Line"
    with pytest.raises(ValueError, match="ee_references"):
        ReplayRobot(
            label="x",
            model=robot.model,
            visual_model=robot.visual_model,
            t=log.t[idx],
            q=scene.q,
            ee_references={"pen": np.zeros((2, 3))},
        )


def test_tiago_ee_references_reach_both_tasks():
    """The built-in tiago-ee (shortened): the pen moves the right arm, the tray the left
    (the torso keeps its own reference); the IK's references put both hands within the IK's
    tolerance after the settle time, hold the tray's orientation in the base's frame, and
    start at the initial arm pose."""
    scenario = load_scenario("tiago-ee").with_value("duration", 3.0)
    built = assembly.build(scenario)
    pen, tray = built.ee_tasks
    assert pen.joints == tuple(f"arm_right_{i}_joint" for i in range(1, 8))
    assert tray.joints == tuple(f"arm_left_{i}_joint" for i in range(1, 8))
    assert pen.rotation is None and tray.rotation is not None
    robot = built.robot
    model, data = robot.model, robot.model.createData()
    t = np.arange(0.0, 3.0, 0.05)
    rows = built.reference.table(t)
    q_d = arm_columns(len(robot.arm_joints))[0]
    assert np.allclose(rows[0, q_d], built.coords0[robot.arm_coordinate_indices()])
    torso = robot.arm_joints.index("torso_lift_joint")
    assert np.all(rows[:, q_d][:, torso] == 0.15)
    rotations = tray.rotations(t)
    for k, row in enumerate(rows):
        coords = robot.coordinates(row[:3])
        coords[robot.arm_coordinate_indices()] = row[q_d]
        pin.framesForwardKinematics(model, data, robot.configuration(coords))
        if t[k] < 2.0:
            continue
        for task in (pen, tray):
            frame = data.oMf[model.getFrameId(task.frame)]
            assert (
                np.linalg.norm(frame.translation - task.positions(t[k : k + 1])[0]) < ik.TOLERANCE
            )
        tilt = pin.log3(data.oMf[model.getFrameId(tray.frame)].rotation.T @ rotations[k])
        assert np.linalg.norm(tilt) < 1e-3


def test_unreachable_names_a_time_after_the_settle_time():
    """The refusal of an unreachable target names the scenario time (not the ramp's warped
    time): at or after the settle time, where the error starts to count."""
    import re

    with pytest.raises(ScenarioError, match="cannot reach") as info:
        assembly.build(_scenario(pen=_with(radius=2.0, settle=0.3)))
    when = float(re.search(r"at t = ([0-9.e+-]+) s", str(info.value)).group(1))
    assert 0.3 <= when < 0.3 + 2 * ik.STEP
