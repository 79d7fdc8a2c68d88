"""Assembly: a validated scenario turned into the parts of a run, in one pass.

:mod:`mmctrl.scenario` holds the scenario as data (the validated table, its overrides and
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
:func:`mmctrl.simulate.simulate` runs. Errors name the scenario key and the file (or the
``--set`` that changed it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .actuators import Actuators
from .dynamics import ReducedDynamics
from .errors import MmctrlError, ScenarioError
from .plant import Plant, TruePlant, UncertaintyEvent
from .reference import ArmSinusoids, Circle, Lemniscate, Line, Ramped, Reference
from .robot import Robot, load_robot_spec
from .scenario import Checker, Scenario, keys_under
from .sensors import BLOCK, Sensors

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


@dataclasses.dataclass(frozen=True)
class Parts:
    """One controller's run of a scenario, assembled: what :func:`~mmctrl.simulate.simulate`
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
    from .limits import check_mujoco_steps
    from .limits import check_run_size as check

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
    reference = Reference(base_ref, ArmSinusoids(**params))
    ramp = float(t["reference"].get("ramp", 0.0))
    if ramp > 0.0:  # brought up from rest (reference.Ramped)
        reference = Ramped(base_ref, reference.arms, ramp)

    initial = t["initial"]
    pose = c.vector(initial["pose"], "initial.pose", 3)
    coords = robot.coordinates((pose[0], pose[1], math.radians(pose[2])))
    arm_cols = robot.arm_coordinate_indices()
    for arm, values in initial.get("arms", {}).items():
        idx = _arm_indices(c, subsystems, arm, f"initial.arms.{arm}")
        coords[arm_cols[idx - 2]] = c.vector(
            values, f"initial.arms.{arm}", len(idx), broadcast=True
        )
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
    make_actuators(scenario, robot)  # joint names and sizes (always: urdf default)
    run_sensors(scenario, robot)
    if scenario.plant_engine == "mujoco":  # [plant.mujoco] against the robot
        from .mujoco_plant import check_wheel_mass

        try:
            check_wheel_mass(robot, mujoco_settings(scenario).wheel_mass)
        except MmctrlError as exc:
            raise c.fail("plant.mujoco.wheel_mass", str(exc).split("wheel_mass: ", 1)[-1]) from None
    return Built(robot, reference, coords, eta0, tuple(events))


def _arm_indices(
    c: Checker, subsystems: Mapping[str, np.ndarray], arm: str, key: str
) -> np.ndarray:
    if arm not in subsystems or arm == "base":
        known = [a for a in subsystems if a != "base"]
        raise c.fail(key, f"no arm {arm!r} on this robot; arms: {', '.join(known) or 'none'}")
    return np.asarray(subsystems[arm])


# ------------------------------------------------------------- 3. the controller
def make_controller(scenario: Scenario, name: str, nominal: ReducedDynamics) -> Any:
    """The controller ``name`` of ``scenario``'s ``[controllers]``, on the ``nominal`` model
    (the scenario's ``seed`` is its seed unless its table gives one)."""
    from .controllers import CONTROLLERS
    from .controllers import make_controller as make

    params = scenario.controller_params(name)
    entry = CONTROLLERS.get(name)
    fields = {f.name for f in dataclasses.fields(entry[1])} if entry is not None else set()
    if "seed" in fields and "seed" in scenario.table and "seed" not in params:
        params["seed"] = scenario.table["seed"]
    if "effort_limit" in fields and "effort_limit" not in params:
        # the controller knows its actuators' nominal effort limits (controllers.saturation)
        effort = make_actuators(scenario, nominal.robot).effort.tolist()
        params["effort_limit"] = [None if math.isinf(e) else e for e in effort]
    try:
        return make(name, nominal, **params)
    except MmctrlError as exc:
        raise scenario.controller_error(name, exc) from None


# -------------------------------------------------- 4. the plant and its models
def make_actuators(scenario: Scenario, robot: Robot) -> Actuators:
    """The :class:`~mmctrl.actuators.Actuators` of ``scenario``'s ``[plant.actuators]`` for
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
    """The :class:`~mmctrl.sensors.Sensors` of ``scenario``'s ``[plant.sensors]`` for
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
    """The :class:`~mmctrl.mujoco_plant.MujocoSettings` of ``scenario``'s ``[plant.mujoco]``
    (the defaults without the table); imports no MuJoCo."""
    from .mujoco_plant import MujocoSettings

    return MujocoSettings.from_table(scenario.table.get("plant", {}).get("mujoco", {}))


def make_plant(scenario: Scenario, built: Built) -> Plant:
    """The true plant of ``scenario`` (``[plant] engine``, docs/plants.md) for its ``built``
    objects (robot and events): :class:`~mmctrl.plant.TruePlant` (``"reduced"``, the
    default; MuJoCo is never imported) or :class:`~mmctrl.mujoco_plant.MujocoPlant`
    (``"mujoco"``, with the ``[plant.mujoco]`` settings)."""
    if scenario.plant_engine == "mujoco":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant(
            built.robot,
            built.events,
            settings=mujoco_settings(scenario),
            supports=scenario.supports(),
            max_steps=scenario.max_mujoco_steps,
        )
    return TruePlant(built.robot, built.events)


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
    controller = make_controller(scenario, name, nominal)
    plant = make_plant(scenario, built)
    return Parts(
        built,
        nominal,
        controller,
        plant,
        make_actuators(scenario, built.robot),
        run_sensors(scenario, built.robot),
    )
