"""The inverse-kinematics layer: end-effector tasks turned into arm joint references.

Before a run, every end-effector task of a scenario (:mod:`mmctrl.signals.ee`) is solved
for the joints it moves, on a fixed time grid, with pink (pin-pink, differential IK on
Pinocchio; its QP solved by proxsuite's ProxQP through qpsolvers). The samples become cubic splines
(:class:`~mmctrl.signals.reference.ArmSplines`), so every joint-space controller (CTC,
BSC, NN, SMNN, HSMNN) tracks the tasks through joint space, and a controller that reads
the tasks itself (``qp``) gets the same joint references.

How each sample is solved (docs/controllers.md, "The IK layer"):

* the base sits at the platform's reference pose of that instant (so it stays a unicycle
  on its own reference: the IK never moves it), and the joints no task moves (wheels,
  arms with their own ``[reference.arms]`` entry, the torso with its own reference) sit
  at their references; a hard equality (pink ``constraints``) keeps every one of those
  coordinates still in each IK step;
* the joints the tasks move start from the robot's initial configuration at ``t = 0``
  and from the previous sample afterwards; :data:`ITERATIONS` IK steps per sample of
  ``step / ITERATIONS`` seconds each, under pink's ``ConfigurationLimit`` (the URDF
  joint ranges) and ``VelocityLimit`` (the URDF velocity limits times
  :data:`SPEED_FRACTION`), so between two samples no joint moves faster than that;
* one ``FrameTask`` per end effector (position cost 1, orientation cost
  :data:`ORIENTATION_COST` when the orientation is held, 0 when free) and a Tikhonov
  damping of :data:`DAMPING`.

Fixed grid, fixed iteration count, one solver and each step rounded to :data:`QUANTUM`
decimals: the same inputs give the same references bit for bit, in a time bounded by
the number of samples (at most :data:`mmctrl.limits.MAX_TRAJECTORY_ROWS`) times
:data:`ITERATIONS` QPs. After a task's settle time, a sample where the IK's frame is more
than :data:`TOLERANCE` from the target is refused (:class:`UnreachableTarget`): the
target is out of the arm's reach (or speed).

Units: m, rad, s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..model.robot import Robot
from .ee import PathTask
from .reference import ArmSinusoids, ArmSplines, BaseReference, ramp_warp

__all__ = [
    "DAMPING",
    "ITERATIONS",
    "LM_DAMPING",
    "ORIENTATION_COST",
    "QUANTUM",
    "SOLVER",
    "SPEED_FRACTION",
    "STEP",
    "TOLERANCE",
    "UnreachableTarget",
    "ee_arm_references",
]

#: [s] the IK's sample period (references between samples: cubic splines)
STEP = 0.02
#: IK steps per sample
ITERATIONS = 2
#: the fraction of each joint's URDF velocity limit the references may use
SPEED_FRACTION = 0.8
#: [m] the largest distance from the target after the settle time
TOLERANCE = 0.01
#: the weight of a held orientation's error [1/rad] against the position's [1/m]
ORIENTATION_COST = 0.5
#: the frame tasks' Levenberg-Marquardt damping (pink's ``lm_damping``: a damping that
#: grows with the square of the task's error, keeping the QP well posed on a target out
#: of reach)
LM_DAMPING = 1.0
#: Tikhonov damping of the IK's QP
DAMPING = 1e-6
#: the decimals each IK step's joint values are rounded to (1e-9 rad or m): the solver's
#: linear algebra carries last-bit noise that depends on memory alignment; rounding keeps
#: it out of the references, so the same inputs give the same references bit for bit
QUANTUM = 9
#: the QP solver (qpsolvers' name)
SOLVER = "proxqp"


def _real_time(s: float, ramp: float) -> float:
    """The time ``t`` [s] whose warped time ``phi(t)`` (:func:`ramp_warp`) is ``s``."""
    if ramp <= 0.0:
        return s
    if s >= 0.5 * ramp:
        return s + 0.5 * ramp
    low, high = 0.0, ramp
    for _ in range(60):  # phi increases: bisection
        mid = 0.5 * (low + high)
        low, high = (mid, high) if ramp_warp(mid, ramp)[0] < s else (low, mid)
    return 0.5 * (low + high)


class UnreachableTarget(ParameterError):
    """An end-effector task whose target the IK cannot reach within :data:`TOLERANCE`;
    ``task`` names it."""

    def __init__(self, task: str, message: str) -> None:
        super().__init__(message)
        self.task = task


def _pinned_task(indices: np.ndarray, nv: int) -> Any:
    """A pink task holding the tangent coordinates ``indices`` still (error 0, Jacobian
    their selection): passed as a hard constraint."""
    from pink.tasks import Task

    selection = np.eye(nv)[indices]

    class Pinned(Task):  # type: ignore[misc]
        def compute_error(self, configuration: Any) -> np.ndarray:
            return np.zeros(len(indices))

        def compute_jacobian(self, configuration: Any) -> np.ndarray:
            return selection

        def __repr__(self) -> str:
            return f"Pinned({len(indices)} coordinates)"

    return Pinned(cost=1.0)


def ee_arm_references(
    robot: Robot,
    base: BaseReference,
    arms: ArmSinusoids | ArmSplines,
    tasks: Sequence[PathTask],
    coords0: np.ndarray,
    duration: float,
    *,
    step: float = STEP,
) -> ArmSplines:
    """The arm references of ``arms`` with the joints of ``tasks`` replaced by the IK's
    solutions (module docstring), on a grid of ``step`` [s] from 0 to ``duration`` [s]
    (unwarped time: a ``[reference] ramp`` warps these as it warps every reference).

    ``robot``: the robot; ``base``: the platform's reference (unwarped); ``arms``: the
    other joints' references (eta order); ``tasks``: the end-effector tasks; ``coords0``:
    the initial coordinates (the moved joints start there); ``step``: the sample period.
    Raises :class:`UnreachableTarget` when a target stays out of reach after its settle
    time, ParameterError when the grid exceeds :data:`mmctrl.limits.MAX_TRAJECTORY_ROWS`.
    """
    import pinocchio as pin
    from pink import Configuration
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.solve_ik import build_ik
    from pink.tasks import FrameTask
    from qpsolvers import solve_problem

    from ..limits import MAX_TRAJECTORY_ROWS

    samples = int(math.ceil(duration / step - 1e-9)) + 1
    if samples > MAX_TRAJECTORY_ROWS:
        raise ParameterError(
            f"the IK's grid of {samples} samples ({duration:g} s at {step:g} s) exceeds "
            f"{MAX_TRAJECTORY_ROWS} (mmctrl.limits.MAX_TRAJECTORY_ROWS)"
        )
    model = pin.Model(robot.model)  # a copy: pink decorates it, the nominal model stays
    data = model.createData()
    joints = [j for j in robot.arm_joints if any(j in task.joints for task in tasks)]
    arm_index = {j: i for i, j in enumerate(robot.arm_joints)}
    moved = np.array([robot.joint_coordinate_index(j) for j in joints], dtype=int)
    pinned = np.setdiff1d(np.arange(model.nv), moved)
    # the limits of the moved joints only (a pinned joint off its range stays feasible)
    q_moved = np.zeros(model.nq, dtype=bool)
    velocity = np.zeros(model.nv)
    for j in joints:
        joint = model.joints[model.getJointId(j)]
        q_moved[joint.idx_q : joint.idx_q + joint.nq] = True
        velocity[joint.idx_v] = SPEED_FRACTION * float(model.velocityLimit[joint.idx_v])
    model.upperPositionLimit[~q_moved] = np.inf
    model.lowerPositionLimit[~q_moved] = -np.inf
    lower = np.array(
        [model.lowerPositionLimit[model.joints[model.getJointId(j)].idx_q] for j in joints]
    )
    upper = np.array(
        [model.upperPositionLimit[model.joints[model.getJointId(j)].idx_q] for j in joints]
    )
    velocity[~np.isfinite(velocity)] = 0.0  # no limit: pink leaves the joint unbounded
    speed = np.where(velocity[moved] > 0.0, velocity[moved], np.inf)
    limits = [ConfigurationLimit(model), VelocityLimit(model, velocity)]
    constraint = [_pinned_task(pinned, model.nv)] if pinned.size else []
    frame_tasks = [
        FrameTask(
            task.frame,
            position_cost=1.0,
            orientation_cost=ORIENTATION_COST if task.rotation is not None else 0.0,
            lm_damping=LM_DAMPING,
        )
        for task in tasks
    ]
    t = np.minimum(np.arange(samples) * step, duration)
    base_rows, arm_rows = base.table(t), arms.table(t)
    targets = [task.unwarped(t) for task in tasks]
    arm_cols = robot.arm_coordinate_indices()
    n_arm = len(robot.arm_joints)
    coords = np.array(coords0, dtype=float)
    coords[moved] = np.clip(coords[moved], lower, upper)
    out = np.empty((samples, moved.size))
    out[0] = coords[moved]
    frame_ids = [model.getFrameId(task.frame) for task in tasks]
    # the settle times on the unwarped grid: the errors count from phi(settle) on
    settle = [
        ramp_warp(task.settle, task.ramp)[0] if task.ramp > 0 else task.settle for task in tasks
    ]
    dt = step / ITERATIONS
    for k in range(1, samples):
        coords[:3] = base_rows[k, :3]
        coords[arm_cols] = arm_rows[k, :n_arm]
        coords[moved] = out[k - 1]
        for frame_task, target in zip(frame_tasks, targets):
            position, rotation = target[0][k], target[3][k]
            frame_task.set_target(pin.SE3(rotation, position))
        for _ in range(ITERATIONS):
            q = robot.configuration(coords)
            configuration = Configuration(model, data, q, copy_data=False)
            if any(task.rotation is None for task in tasks):
                for task, frame_task, target in zip(tasks, frame_tasks, targets):
                    if task.rotation is None:  # free: the current rotation, cost 0
                        current = configuration.get_transform_frame_to_world(task.frame)
                        frame_task.set_target(pin.SE3(current.rotation, target[0][k]))
            problem = build_ik(
                configuration, frame_tasks, dt, DAMPING, limits, constraints=constraint
            )
            result = solve_problem(problem, solver=SOLVER)
            if not result.found or result.x is None:
                raise UnreachableTarget(
                    tasks[0].name,
                    f"the IK's QP found no solution at t = "
                    f"{_real_time(float(t[k]), tasks[0].ramp):.4g} s ({SOLVER})",
                )
            # the solver's tolerance aside: the step within the speed limits exactly
            delta = np.clip(result.x[moved], -dt * speed, dt * speed)
            coords[moved] = np.clip(np.round(coords[moved] + delta, QUANTUM), lower, upper)
        out[k] = coords[moved]
        pin.framesForwardKinematics(model, data, robot.configuration(coords))
        for task, target, fid, since in zip(tasks, targets, frame_ids, settle):
            miss = float(np.linalg.norm(data.oMf[fid].translation - target[0][k]))
            if t[k] >= since and miss > TOLERANCE:
                raise UnreachableTarget(
                    task.name,
                    f"frame {task.frame} cannot reach its target at t = "
                    f"{_real_time(float(t[k]), task.ramp):.4g} s: the "
                    f"closest the IK gets is {miss:.3g} m (tolerance {TOLERANCE:g} m after "
                    f"the settle time {task.settle:g} s; joints {', '.join(task.joints)} "
                    "within their URDF ranges and speeds)",
                )
    return ArmSplines(
        arms,
        tuple(arm_index[j] for j in joints),
        tuple(t.tolist()),
        tuple(tuple(row) for row in out.tolist()),
    )
