"""Assembly: a validated scenario turned into the parts of a run, in one pass.

:mod:`mmctrl.studies.scenario` holds the scenario as data (the validated table, its overrides and
where each value came from) and knows nothing of robots' kernels, plants or controllers.
This module is the one step that turns that data into objects, stage after stage:

1. the robot (:func:`load_robot`; the URDF checks, Pinocchio) and the size of the run
   (:func:`check_run_size`, before anything is allocated);
2. the reference, the initial state and the uncertainty events (:func:`build`, checked
   against the robot: arm and link names, vector sizes);
3. the nominal model and the controller (:func:`make_controller`);
4. the true plant (:func:`make_plant`, ``[plant] engine``; :func:`mujoco_settings`) with
   its actuator and sensor models (:func:`make_actuators`, :func:`make_sensors`).

:func:`assemble` does all four for one controller and hands back the :class:`Parts` that
:func:`mmctrl.sim.simulate.simulate` runs. Errors name the scenario key and the file (or the
``--set`` that changed it).
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MmctrlError, ScenarioError, ScenarioWarning
from ..model.dynamics import ReducedDynamics
from ..model.robot import Robot, load_robot_spec
from ..plants.actuators import Actuators
from ..plants.reduced import Plant, TruePlant, UncertaintyEvent
from ..plants.sensors import BLOCK, Sensors
from ..signals.ee import CirclePath, EEPath, LinePath, PathTask, WaypointPath
from ..signals.reference import (
    ArmSinusoids,
    ArmSplines,
    Circle,
    Lemniscate,
    Line,
    Ramped,
    Reference,
    Waypoints,
)
from .scenario import EE_SETTLE, Checker, Scenario, event_limit_notes, keys_under

__all__ = [
    "Built",
    "Parts",
    "assemble",
    "build",
    "check_run_size",
    "load_robot",
    "make_actuators",
    "make_controller",
    "make_plant",
    "make_sensors",
    "mujoco_settings",
    "run_sensors",
]

#: the keys of one arm's sinusoid (``[reference.arms.NAME]``)
_ARM_REF = keys_under("reference.arms.*")


@dataclasses.dataclass(frozen=True)
class Built:
    """A scenario turned into the objects every controller's run shares."""

    robot: Robot
    reference: Reference
    coords0: np.ndarray
    eta0: np.ndarray
    events: tuple[UncertaintyEvent, ...]
    #: the end-effector tasks (``[reference.ee.NAME]``); their joints' references in
    #: ``reference`` are the IK layer's (:mod:`mmctrl.signals.ik`)
    ee_tasks: tuple[PathTask, ...] = ()


@dataclasses.dataclass(frozen=True)
class Parts:
    """One controller's run of a scenario, assembled: what :func:`~mmctrl.sim.simulate.simulate`
    takes (the controller sees only ``nominal``, never the plant)."""

    built: Built
    nominal: ReducedDynamics
    controller: Any
    plant: Plant
    actuators: Actuators
    sensors: Sensors | None


# ------------------------------------------------------------------ 1. the robot
def load_robot(scenario: Scenario, *, visuals: bool = False) -> Robot:
    """The robot of ``scenario``'s ``[robot]`` table; its visual meshes are loaded only if
    ``visuals`` (something draws)."""
    try:
        return load_robot_spec(scenario.robot_spec(), visuals=visuals)
    except MmctrlError as exc:
        raise ScenarioError(f"{scenario.checker().where('robot')}: robot: {exc}") from None


def check_run_size(scenario: Scenario, robot: Robot, controllers: int = 1) -> int:
    """Refuse a run of ``scenario`` on ``robot`` whose logs (``controllers`` of them) would
    exceed ``[limits] memory``, whose substeps exceed ``[limits] substeps`` or whose MuJoCo
    steps per control period exceed ``[limits] mujoco_steps``, before anything is
    allocated; return the number of control steps.

    The estimate counts what the plant's models add: the commanded torque ``tau_cmd``
    logged beside ``tau`` when the actuators are in the loop (not the identity), and
    the actuators' and sensors' latency FIFOs and the sensors' block of normals."""
    from ..limits import check_mujoco_steps
    from ..limits import check_run_size as check

    actuated, buffers = _model_buffers(scenario, robot)
    c = scenario.checker()
    # the --set/--duration that made the run this large, else the file
    given = [c.where(k) for k in ("duration", "dt", "substeps", "limits", "plant")]
    where = ", ".join(dict.fromkeys(w for w in given if w != scenario.source)) or scenario.source
    if scenario.plant_engine == "mujoco":  # MuJoCo's steps per period, before the settle
        mj = mujoco_settings(scenario)
        given = [c.where(k) for k in ("dt", "limits", "plant")]
        check_mujoco_steps(
            dt=scenario.dt,
            timestep=mj.timestep,
            settle_time=mj.settle_time,
            max_steps=scenario.max_mujoco_steps,
            where=", ".join(dict.fromkeys(w for w in given if w != scenario.source))
            or scenario.source,
            how="scenario",
        )
    return check(
        duration=scenario.duration,
        dt=scenario.dt,
        substeps=int(scenario.table.get("substeps", 1)),
        nv=robot.nv,
        n=robot.n,
        n_arm=len(robot.arm_joints),
        controllers=controllers,
        memory_budget=scenario.memory_budget,
        max_substeps=scenario.max_substeps,
        where=where,
        how="scenario",
        actuated=actuated,
        buffers=buffers,
    )


def _model_buffers(scenario: Scenario, robot: Robot) -> tuple[bool, int]:
    """Whether the actuators are in the loop, and the floats the actuators' and sensors'
    buffers hold (:func:`check_run_size`)."""
    act = make_actuators(scenario, robot)
    actuated = not act.is_identity
    buffers = int(act.fifo.size) if actuated else 0
    sen = run_sensors(scenario, robot)
    if sen is not None and not sen.is_identity:
        buffers += int(sen.fifo.size) + BLOCK * sen.width + sen.prev.size
    return actuated, buffers


# ------------------------------------------- 2. reference, initial state, events
def build(scenario: Scenario, robot: Robot | None = None, *, visuals: bool = False) -> Built:
    """Robot, reference, initial state and events of ``scenario``, checked against the robot
    (``robot`` if given, else loaded, its visual meshes only if ``visuals``); the plant's
    tables (``[plant.actuators]``, ``[plant.sensors]``, ``[plant.mujoco]``) are checked
    against it too, so a bad joint name fails here, before any run."""
    c = scenario.checker()
    robot = load_robot(scenario, visuals=visuals) if robot is None else robot
    check_run_size(scenario, robot)  # before the reference or a log is allocated
    t = scenario.table
    subsystems = robot.subsystems()
    n_arm = len(robot.arm_joints)

    base = t["reference"]["base"]
    kind = base["type"]
    if kind == "circle":
        base_ref: Any = Circle(
            tuple(c.vector(base["center"], "reference.base.center", 2)),  # type: ignore[arg-type]
            c.number(base["radius"], "reference.base.radius"),
            c.number(base["speed"], "reference.base.speed"),
            c.number(base.get("phase", 0.0), "reference.base.phase"),
        )
    elif kind == "line":
        base_ref = Line(
            tuple(c.vector(base["start"], "reference.base.start", 2)),  # type: ignore[arg-type]
            math.radians(c.number(base["heading_deg"], "reference.base.heading_deg")),
            c.number(base["speed"], "reference.base.speed"),
        )
    elif kind == "waypoints":
        speed = base.get("speed")
        columns = _waypoints(scenario, c, base["file"], "t" if speed is None else "")
        try:
            if speed is None:
                t_col, x_col, y_col = (col.tolist() for col in columns)
                base_ref = Waypoints.from_points(t_col, x_col, y_col)
            else:
                x_col, y_col = (col.tolist() for col in columns)
                speed = c.number(speed, "reference.base.speed")
                base_ref = Waypoints.from_path(x_col, y_col, speed=speed)
        except MmctrlError as exc:
            raise c.fail("reference.base.file", f"{base['file']}: {exc}") from None
        if base_ref.end < scenario.duration:
            raise c.fail(
                "reference.base.file",
                f"{base['file']}: the path ends at t = {base_ref.end:g} s, before the "
                f"scenario's duration {scenario.duration:g} s (add waypoints or shorten it)",
            )
    else:
        base_ref = Lemniscate(
            tuple(c.vector(base["center"], "reference.base.center", 2)),  # type: ignore[arg-type]
            c.number(base["size"], "reference.base.size"),
            c.number(base["period"], "reference.base.period"),
        )

    params = {k: np.zeros(n_arm) for k in _ARM_REF}
    arm_refs = t["reference"].get("arms", {})
    for arm, spec in arm_refs.items():
        idx = _arm_indices(c, subsystems, arm, f"reference.arms.{arm}")
        for key in _ARM_REF:
            if key in spec:
                params[key][idx - 2] = c.vector(
                    spec[key], f"reference.arms.{arm}.{key}", len(idx), broadcast=True
                )

    initial = t["initial"]
    pose = c.vector(initial["pose"], "initial.pose", 3)
    coords = robot.coordinates((pose[0], pose[1], math.radians(pose[2])))
    arm_cols = robot.arm_coordinate_indices()
    for arm, values in initial.get("arms", {}).items():
        idx = _arm_indices(c, subsystems, arm, f"initial.arms.{arm}")
        coords[arm_cols[idx - 2]] = c.vector(
            values, f"initial.arms.{arm}", len(idx), broadcast=True
        )
    # an arm without a reference table holds its initial pose (not 0)
    for arm, idx in subsystems.items():
        if arm != "base" and arm not in arm_refs:
            params["offset"][idx - 2] = coords[arm_cols[idx - 2]]
    arms: Any = ArmSinusoids(**params)
    if "arms_file" in t["reference"]:
        names, samples = _samples_csv(
            scenario, c, t["reference"]["arms_file"], "reference.arms_file"
        )
        joints = list(robot.arm_joints)
        unknown = [j for j in names[1:] if j not in joints]
        if names[0] != "t" or unknown or len(set(names)) != len(names) or len(names) < 2:
            raise c.fail(
                "reference.arms_file",
                f"{t['reference']['arms_file']}: the first line must be t and arm joint "
                f"names (arm joints: {', '.join(joints)})"
                + (f"; unknown: {unknown[0]}" if unknown else ""),
            )
        try:
            arms = ArmSplines(
                arms,
                tuple(joints.index(j) for j in names[1:]),
                tuple(samples[:, 0].tolist()),
                tuple(tuple(row) for row in samples[:, 1:].tolist()),
            )
        except MmctrlError as exc:
            raise c.fail("reference.arms_file", str(exc)) from None
        if arms.end < scenario.duration:
            raise c.fail(
                "reference.arms_file",
                f"the samples end at t = {arms.end:g} s, before the scenario's duration "
                f"{scenario.duration:g} s",
            )
    ramp = float(t["reference"].get("ramp", 0.0))
    ee_tasks = _ee_tasks(scenario, c, robot, base_ref, coords, ramp)
    if ee_tasks:
        from ..signals.ik import UnreachableTarget, ee_arm_references

        try:
            arms = ee_arm_references(robot, base_ref, arms, ee_tasks, coords, scenario.duration)
        except UnreachableTarget as exc:
            raise c.fail(f"reference.ee.{exc.task}", str(exc)) from None
        except MmctrlError as exc:
            raise c.fail("reference.ee", str(exc)) from None
    reference = Reference(base_ref, arms)
    if ramp > 0.0:  # brought up from rest (reference.Ramped)
        reference = Ramped(base_ref, reference.arms, ramp)
    eta0 = np.zeros(robot.n)
    if "velocity" in initial:
        eta0 = c.vector(initial["velocity"], "initial.velocity", robot.n)

    events = []
    for i, e in enumerate(t.get("uncertainty", [])):
        kwargs: dict[str, Any] = {
            "time": float(e["time"]),
            "link_mass": e.get("link_mass", {}),
            "link_inertia": e.get("link_inertia", {}),
        }
        for key in ("friction", "disturbance"):
            if key in e:
                kwargs[key] = c.vector(e[key], f"uncertainty.{i}.{key}", robot.n, broadcast=True)
        events.append(UncertaintyEvent(**kwargs))
    try:
        TruePlant(robot, events)  # checks link names and sizes against the robot
    except MmctrlError as exc:
        raise ScenarioError(f"{c.where('uncertainty')}: uncertainty: {exc}") from None
    actuators = make_actuators(scenario, robot)  # joint names and sizes (always: urdf default)
    limits = (actuators.effort.tolist(), actuators.velocity.tolist())
    for line in event_limit_notes(robot, events, *limits):
        warnings.warn(f"{scenario.source}: {line}", ScenarioWarning, stacklevel=2)
    run_sensors(scenario, robot)
    if scenario.plant_engine == "mujoco":  # [plant.mujoco] against the robot
        from ..plants.mujoco import check_wheel_mass, contact_names, contact_stiffness

        try:
            check_wheel_mass(robot, mujoco_settings(scenario).wheel_mass)
        except MmctrlError as exc:
            raise c.fail("plant.mujoco.wheel_mass", str(exc).split("wheel_mass: ", 1)[-1]) from None
        declared, stiffness = scenario.supports(), scenario.contact_stiffness()
        try:  # the contacts' names and stiffness (no MuJoCo model built)
            contact_stiffness(contact_names(robot, declared), declared, stiffness, robot.name)
        except MmctrlError as exc:
            key = "robot.contact_stiffness" if stiffness else "robot.supports"
            raise ScenarioError(f"{c.where(key)}: {exc}") from None
    return Built(robot, reference, coords, eta0, tuple(events), ee_tasks)


def _ee_tasks(
    scenario: Scenario,
    c: Checker,
    robot: Robot,
    base: Any,
    coords0: np.ndarray,
    ramp: float,
) -> tuple[PathTask, ...]:
    """The ``[reference.ee.NAME]`` tasks of ``scenario`` on ``robot``: the frame checked,
    its joints (its chain's arm joints without a reference of their own), the path, the
    held orientation (the frame's at ``coords0``, in the world or in the base frame)."""
    import pinocchio as pin

    from ..errors import did_you_mean

    tables = scenario.table["reference"].get("ee", {})
    if not tables:
        return ()
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.configuration(coords0))
    own = {j for arm in scenario.table["reference"].get("arms", {}) for j in robot.arms[arm]}
    own |= _arms_file_joints(scenario, c, robot)
    frames = [f.name for f in model.frames]
    root = model.jointPlacements[1]
    tasks = []
    for name, spec in tables.items():
        key = f"reference.ee.{name}"
        frame = spec["frame"]
        if not model.existFrame(frame):
            raise c.fail(
                f"{key}.frame",
                f"no frame {frame!r} on {robot.name}{did_you_mean(frame, frames)}",
            )
        fid = model.getFrameId(frame)
        chain, joint = [], model.frames[fid].parentJoint
        while joint > 1:
            chain.append(model.names[joint])
            joint = model.parents[joint]
        arm_chain = [j for j in robot.arm_joints if j in chain]
        joints = tuple(j for j in arm_chain if j not in own)
        if not joints:
            why = (
                f"its chain's arm joints ({', '.join(arm_chain)}) all have a reference of "
                "their own ([reference.arms] or reference.arms_file)"
                if arm_chain
                else "its chain holds no arm joint"
            )
            raise c.fail(f"{key}.frame", f"frame {frame!r} has no joint to move: {why}")
        relative_to = spec.get("relative_to", "world")
        rotation = None
        if spec.get("orientation", "hold") == "hold":
            rotation = np.array(data.oMf[fid].rotation)
            if relative_to == "base":
                rotation = np.array(data.oMi[1].rotation).T @ rotation
        path = _ee_path(scenario, c, key, spec)
        try:
            tasks.append(
                PathTask(
                    name,
                    frame,
                    joints,
                    float(spec.get("settle", EE_SETTLE)),
                    path,
                    relative_to,
                    base,
                    (np.array(root.rotation), np.array(root.translation)),
                    rotation,
                    ramp,
                )
            )
        except MmctrlError as exc:
            raise c.fail(key, str(exc)) from None
    return tuple(tasks)


def _ee_path(scenario: Scenario, c: Checker, key: str, spec: Mapping[str, Any]) -> EEPath:
    """The path of one ``[reference.ee.NAME]`` table (validated by the scenario)."""
    kind = spec["type"]
    if kind == "circle":
        return CirclePath(
            tuple(c.vector(spec["center"], f"{key}.center", 3)),  # type: ignore[arg-type]
            float(spec["radius"]),
            float(spec["speed"]),
            tuple(c.vector(spec["normal"], f"{key}.normal", 3)),  # type: ignore[arg-type]
        )
    if kind == "line":
        return LinePath(
            tuple(c.vector(spec["start"], f"{key}.start", 3)),  # type: ignore[arg-type]
            tuple(c.vector(spec["end"], f"{key}.end", 3)),  # type: ignore[arg-type]
            float(spec["speed"]),
        )
    if "file" in spec:
        rows = _point_rows(scenario, c, spec["file"], f"{key}.file", ["t", "x", "y", "z"], "")
        points = np.array(rows).T
        if not np.all(np.diff(points[:, 0]) > 0):
            raise c.fail(f"{key}.file", f"{spec['file']}: the times must strictly increase")
    else:
        points = np.array(spec["points"], dtype=float)
    return WaypointPath(tuple(tuple(row) for row in points.tolist()))  # type: ignore[misc]


def _arms_file_joints(scenario: Scenario, c: Checker, robot: Robot) -> set[str]:
    """The joints ``reference.arms_file`` names (they have a reference of their own)."""
    name = scenario.table["reference"].get("arms_file")
    if name is None:
        return set()
    names, _ = _samples_csv(scenario, c, name, "reference.arms_file")
    return set(names[1:])


def _samples_csv(
    scenario: Scenario, c: Checker, name: Any, key: str
) -> tuple[list[str], np.ndarray]:
    """A CSV of samples with a first line of column names (``t,J1,J2``): the names and
    the rows as an array; relative to the scenario file, confined and size-limited as
    :func:`_waypoints`."""
    text, real = _confined_input(scenario, c, name, key)
    header: list[str] = []
    rows: list[list[float]] = []
    for number, cells, row in _csv_lines(real):
        if not header:
            header = cells
            continue
        _check_row_count(c, key, text, rows)
        if len(cells) != len(header):
            raise c.fail(key, f"{text} line {number}: {len(cells)} columns, {len(header)} named")
        rows.append(_csv_numbers(c, key, text, number, cells, row))
    if len(rows) < 2:
        raise c.fail(key, f"{text}: fewer than 2 samples")
    return header, np.array(rows)


def _csv_lines(real: Path) -> Iterator[tuple[int, list[str], list[str]]]:
    """``(line number, stripped cells, raw row)`` of every line of the CSV file ``real``
    that is neither blank nor a ``#`` comment."""
    import csv

    with real.open(newline="", encoding="utf-8", errors="replace") as fh:
        for number, row in enumerate(csv.reader(fh), start=1):
            cells = [cell.strip() for cell in row]
            if cells and cells[0] and not cells[0].startswith("#"):
                yield number, cells, row


def _check_row_count(c: Checker, key: str, text: str, rows: list[list[float]]) -> None:
    """Refuse one more row when ``rows`` holds :data:`mmctrl.limits.MAX_TRAJECTORY_ROWS`."""
    from ..limits import MAX_TRAJECTORY_ROWS

    if len(rows) >= MAX_TRAJECTORY_ROWS:
        raise c.fail(key, f"{text}: more than {MAX_TRAJECTORY_ROWS} rows")


def _csv_numbers(
    c: Checker, key: str, text: str, number: int, cells: list[str], row: list[str]
) -> list[float]:
    """The ``cells`` of line ``number`` of the file ``text`` (scenario key ``key``) as
    numbers, or one line naming the line (``row``: as read)."""
    try:
        return [float(x) for x in cells]
    except ValueError:
        raise c.fail(key, f"{text} line {number}: not numbers: {row!r:.60}") from None


def _confined_input(scenario: Scenario, c: Checker, name: Any, key: str) -> tuple[str, Path]:
    """``name`` (the scenario key ``key``'s text) as a real path inside the scenario's
    folder tree, a regular file within :data:`mmctrl.limits.MAX_TRAJECTORY_BYTES`."""
    from ..limits import MAX_TRAJECTORY_BYTES

    text = c.text(name, key)
    root = Path(os.path.realpath(scenario.base_dir))
    real = Path(os.path.realpath(root / text))
    if real != root and root not in real.parents:
        raise c.fail(key, f"{text}: lies outside the scenario's folder {root}")
    if not real.is_file():
        raise c.fail(key, f"{text}: no such file ({real})")
    if real.stat().st_size > MAX_TRAJECTORY_BYTES:
        raise c.fail(key, f"{text}: larger than {MAX_TRAJECTORY_BYTES >> 20} MB")
    return text, real


def _waypoints(scenario: Scenario, c: Checker, name: Any, time: str) -> list[np.ndarray]:
    """The columns of a waypoint CSV (``[reference.base] file``, relative to the
    scenario file and inside its folder tree): ``t, x, y`` (``time == "t"``) or
    ``x, y``; a first line of names (``t,x,y``) and ``#`` comment lines are skipped.
    Its size is checked before it is read (:data:`mmctrl.limits.MAX_TRAJECTORY_BYTES`,
    :data:`~mmctrl.limits.MAX_TRAJECTORY_ROWS`)."""
    wanted = ["t", "x", "y"] if time else ["x", "y"]
    return _point_rows(
        scenario, c, name, "reference.base.file", wanted, "; or give speed" * bool(time)
    )


def _point_rows(
    scenario: Scenario, c: Checker, name: Any, key: str, wanted: list[str], hint: str
) -> list[np.ndarray]:
    """The columns ``wanted`` of the CSV file ``name`` (scenario key ``key``), confined
    and size-limited as :func:`_waypoints`; ``hint`` ends the wrong-column-count error."""
    text, real = _confined_input(scenario, c, name, key)
    rows: list[list[float]] = []
    for number, cells, row in _csv_lines(real):
        if not rows and [x.lower() for x in cells] == wanted:
            continue  # the header line
        _check_row_count(c, key, text, rows)
        if len(cells) != len(wanted):
            raise c.fail(
                key,
                f"{text} line {number}: expected {len(wanted)} columns "
                f"({', '.join(wanted)}{hint}), got "
                f"{len(cells)}",
            )
        values = _csv_numbers(c, key, text, number, cells, row)
        if not all(math.isfinite(v) for v in values):
            raise c.fail(key, f"{text} line {number}: not finite")
        rows.append(values)
    if len(rows) < 2:
        raise c.fail(key, f"{text}: fewer than 2 waypoints")
    return list(np.array(rows).T)


def _arm_indices(
    c: Checker, subsystems: Mapping[str, np.ndarray], arm: str, key: str
) -> np.ndarray:
    if arm not in subsystems or arm == "base":
        known = [a for a in subsystems if a != "base"]
        raise c.fail(key, f"no arm {arm!r} on this robot; arms: {', '.join(known) or 'none'}")
    return np.asarray(subsystems[arm])


# ------------------------------------------------------------- 3. the controller
def make_controller(
    scenario: Scenario,
    name: str,
    nominal: ReducedDynamics,
    ee_tasks: tuple[PathTask, ...] = (),
) -> Any:
    """The controller ``name`` of ``scenario``'s ``[controllers]``, on the ``nominal`` model
    (the scenario's ``seed`` is its seed unless its table gives one); a controller class
    with ``takes_ee_tasks = True`` (``qp``) gets the scenario's end-effector tasks
    ``ee_tasks`` (:attr:`Built.ee_tasks`) as its ``ee_tasks`` keyword, every controller
    the IK layer's joint references (in the reference it tracks)."""
    from ..controllers import CONTROLLERS
    from ..controllers import make_controller as make

    params = scenario.controller_params(name)
    entry = CONTROLLERS.get(name)
    fields = {f.name for f in dataclasses.fields(entry[1])} if entry is not None else set()
    if "seed" in fields and "seed" in scenario.table and "seed" not in params:
        params["seed"] = scenario.table["seed"]
    for key, attr in (("effort_limit", "effort"), ("velocity_limit", "velocity")):
        if key in fields and key not in params:
            # the controller knows its actuators' nominal limits (controllers.saturation)
            values = getattr(make_actuators(scenario, nominal.robot), attr).tolist()
            params[key] = [None if math.isinf(e) else e for e in values]
    if "command_filter" in fields and "command_filter" not in params:
        params["command_filter"] = scenario.command_filter  # the scenario's, default true
    if "supports" in fields and "supports" not in params and scenario.supports():
        params["supports"] = scenario.supports()  # the declared [robot] supports (qp)
    if "period" in fields and "period" not in params:
        params["period"] = scenario.dt
    try:
        takes = entry is not None and getattr(entry[0], "takes_ee_tasks", False)
        return make(name, nominal, ee_tasks=tuple(ee_tasks) if takes else (), **params)
    except MmctrlError as exc:
        raise scenario.controller_error(name, exc) from None


# -------------------------------------------------- 4. the plant and its models
def make_actuators(scenario: Scenario, robot: Robot) -> Actuators:
    """The :class:`~mmctrl.plants.actuators.Actuators` of ``scenario``'s ``[plant.actuators]`` for
    ``robot`` (``limits`` default ``"urdf"``, also without the table; applied by every run).
    """
    spec = scenario.table.get("plant", {}).get("actuators", {})
    try:
        return Actuators.for_robot(
            robot,
            scenario.dt,
            limits=spec.get("limits", "urdf"),
            effort=spec.get("effort"),
            velocity=spec.get("velocity"),
            rate=spec.get("rate"),
            lag=spec.get("lag"),
            latency=spec.get("latency", 0),
        )
    except MmctrlError as exc:
        where = scenario.checker().where("plant.actuators")
        raise ScenarioError(f"{where}: plant.actuators: {exc}") from None


def make_sensors(scenario: Scenario, robot: Robot) -> Sensors:
    """The :class:`~mmctrl.plants.sensors.Sensors` of ``scenario``'s ``[plant.sensors]`` for
    ``robot`` (``seed`` default: the scenario's ``seed``, else 0)."""
    spec = scenario.table.get("plant", {}).get("sensors", {})
    noise = spec.get("noise", {})
    counts = spec.get("encoder_counts", {})
    try:
        return Sensors.for_robot(
            robot,
            scenario.dt,
            noise_pose=noise.get("pose"),
            noise_arms=noise.get("arms"),
            noise_eta=noise.get("eta"),
            counts_wheels=counts.get("wheels"),
            counts_arms=counts.get("arms"),
            latency=spec.get("latency", 0),
            seed=spec.get("seed", scenario.table.get("seed", 0)),
        )
    except MmctrlError as exc:
        where = scenario.checker().where("plant.sensors")
        raise ScenarioError(f"{where}: plant.sensors: {exc}") from None


def run_sensors(scenario: Scenario, robot: Robot) -> Sensors | None:
    """The sensors a run of ``scenario`` on ``robot`` applies: :func:`make_sensors` with a
    ``[plant.sensors]`` table, else ``None`` (exact measurements)."""
    if "sensors" in scenario.table.get("plant", {}):
        return make_sensors(scenario, robot)
    return None


def mujoco_settings(scenario: Scenario) -> Any:
    """The :class:`~mmctrl.plants.mujoco.MujocoSettings` of ``scenario``'s ``[plant.mujoco]``
    (the defaults without the table); imports no MuJoCo."""
    from ..plants.mujoco import MujocoSettings

    table = dict(scenario.table.get("plant", {}).get("mujoco", {}))
    table.setdefault("joint_limits", scenario.joint_ranges == "urdf")  # [plant] joint_ranges
    return MujocoSettings.from_table(table)


def make_plant(scenario: Scenario, built: Built) -> Plant:
    """The true plant of ``scenario`` (``[plant] engine``, docs/plants.md) for its ``built``
    objects (robot and events): :class:`~mmctrl.plants.reduced.TruePlant` (``"reduced"``, the
    default; MuJoCo is never imported) or :class:`~mmctrl.plants.mujoco.MujocoPlant`
    (``"mujoco"``, with the ``[plant.mujoco]`` settings)."""
    if scenario.plant_engine == "mujoco":
        from ..plants.mujoco import MujocoPlant

        return MujocoPlant(
            built.robot,
            built.events,
            settings=mujoco_settings(scenario),
            supports=scenario.supports(),
            stiffness=scenario.contact_stiffness(),
            max_steps=scenario.max_mujoco_steps,
        )
    return TruePlant(built.robot, built.events, joint_ranges=scenario.joint_ranges)


# ------------------------------------------------------------------- all of it
def assemble(scenario: Scenario, name: str, *, built: Built | None = None) -> Parts:
    """Every part of a run of controller ``name`` of ``scenario``, stage after stage: the
    robot and reference (``built`` if given, else :func:`build`), the nominal model and the
    controller, the true plant, its actuators (every scenario has them: default limits =
    ``"urdf"``) and its sensors (only with a ``[plant.sensors]`` table). An identity model
    is skipped by ``simulate()``, so an unlimited run is the one without the model, bit for
    bit."""
    built = build(scenario) if built is None else built
    nominal = ReducedDynamics(built.robot)  # the controller's model: never the plant's
    controller = make_controller(scenario, name, nominal, built.ee_tasks)
    plant = make_plant(scenario, built)
    return Parts(
        built,
        nominal,
        controller,
        plant,
        make_actuators(scenario, built.robot),
        run_sensors(scenario, built.robot),
    )
