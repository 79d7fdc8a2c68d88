"""The closed-loop simulator: zero-order-hold control, RK4 plant integration.

At each control tick ``t_k = k dt`` the controller is given the measured state and the
reference and returns ``tau_k``; ``tau_k`` is held over ``[t_k, t_k + dt)`` while the
true plant is integrated with ``substeps`` classical RK4 steps. Plant events due at
``t <= t_k`` are applied before the tick's control is computed (events snap to the
control grid; put event times on it).

The state is ``(coords, eta)``: ``coords`` the pose of P0 and the joint coordinates (a
plain vector, turned into a Pinocchio configuration with exact unit cos/sin pairs when
the dynamics are evaluated), ``eta`` the reduced velocity. A non-finite state, or one
beyond ``bounds``, raises :class:`~mmctrl.errors.SimulationDiverged` carrying the log so
far.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .controllers.base import Controller, ControlOutput, Measurement, PackedTick
from .dynamics import _is_vec
from .errors import DimensionError, ParameterError, SimulationDiverged
from .limits import MAX_SUBSTEPS, MEMORY_BUDGET, check_run_size
from .log import SimulationLog
from .plant import TruePlant
from .reference import Reference, ReferenceSample

__all__ = ["Bounds", "OpenLoop", "rk4_step", "simulate"]


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Sane limits of the state; beyond them a run counts as diverged."""

    position: float = 1e4  # [m] |x|, |y| of P0
    velocity: float = 1e4  # [m/s, rad/s] any entry of eta
    torque: float = 1e9  # [N m] any entry of tau


class OpenLoop(Controller):
    """A constant (default zero) torque: for passive and open-loop simulations."""

    name = "open-loop"

    def __init__(self, nominal: Any, tau: np.ndarray | None = None) -> None:
        super().__init__(nominal)
        self.tau = np.zeros(self.robot.n) if tau is None else np.asarray(tau, dtype=float)

    def reset(self) -> None:
        pass

    def compute(self, t: float, state: Measurement, ref: Any) -> ControlOutput:
        return ControlOutput(self.tau)

    def packed(self) -> PackedTick | None:
        tau, n = self.tau, self.robot.n
        if tau.shape != (n,) or type(self).compute is not OpenLoop.compute:
            return None  # compute() runs: it says what is wrong, or it is a subclass's own

        def tick(
            t: float, coords: np.ndarray, eta: np.ndarray, q: np.ndarray, ref: Any, out: Any
        ) -> None:
            out[:n] = tau

        return PackedTick(tick, n, ())


def rk4_step(
    plant: TruePlant, coords: np.ndarray, eta: np.ndarray, tau: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of length ``h`` [s] with ``tau`` held constant.

    On a :class:`TruePlant` on its fast or reference path (:attr:`TruePlant.path`), the
    four stages run in place in the kernels of :mod:`mmctrl._stepper` (compiled, or run by
    CPython); any other plant (or input that is not a float64 vector) goes through
    ``plant.derivatives`` (the numpy formulas).
    """
    stepper = plant._stepper(shared=True) if isinstance(plant, TruePlant) else None
    if stepper is not None:
        robot = plant.robot
        if _is_vec(coords, robot.nv) and _is_vec(eta, robot.n) and _is_vec(tau, robot.n):
            stepper.load(coords, eta)
            stepper.step(tau, float(h))
            return stepper.coords.copy(), stepper.eta.copy()
    f = plant.derivatives
    c1, e1 = f(coords, eta, tau)
    c2, e2 = f(coords + 0.5 * h * c1, eta + 0.5 * h * e1, tau)
    c3, e3 = f(coords + 0.5 * h * c2, eta + 0.5 * h * e2, tau)
    c4, e4 = f(coords + h * c3, eta + h * e3, tau)
    return (
        coords + (h / 6.0) * (c1 + 2.0 * c2 + 2.0 * c3 + c4),
        eta + (h / 6.0) * (e1 + 2.0 * e2 + 2.0 * e3 + e4),
    )


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a finite number > 0, got {value}")
    return value


def _joint_units(robot: Any) -> dict[str, str]:
    """Arm joint -> the unit of its coordinate: ``"m"`` (prismatic) or ``"rad"``."""
    out = {}
    for name in robot.arm_joints:
        kind = robot.model.joints[robot.model.getJointId(name)].shortname()
        prismatic = kind.startswith("JointModelP") and not kind.startswith("JointModelPlanar")
        out[name] = "m" if prismatic else "rad"
    return out


def simulate(
    plant: TruePlant,
    controller: Controller,
    reference: Reference,
    coords0: np.ndarray,
    eta0: np.ndarray | None = None,
    *,
    duration: float,
    dt: float = 1e-3,
    substeps: int = 1,
    bounds: Bounds = Bounds(),
    memory_budget: float = MEMORY_BUDGET,
    max_substeps: int = MAX_SUBSTEPS,
    progress: Callable[[int, int], None] | None = None,
    meta: dict[str, Any] | None = None,
    observer: Callable[[int, SimulationLog], None] | None = None,
) -> SimulationLog:
    """Run ``controller`` against ``plant`` for ``duration`` seconds.

    ``coords0`` (nv,) is the initial pose of P0 and joint coordinates, ``eta0`` (n,) the
    initial reduced velocity (zero by default). ``progress(k, N)`` is called every
    control tick. ``observer(k, log)`` is called once row ``k`` of the log is written (a
    live viewer reads the log as it grows; it must not change it). Returns the log; raises
    ``SimulationDiverged`` (with ``.log``) if the state blows up.

    Before anything is allocated the run is checked against the limits of
    :mod:`mmctrl.limits`: ``substeps <= max_substeps`` (default 1,000) and the log's
    estimated memory (:func:`~mmctrl.limits.estimate_log_bytes`) within ``memory_budget``
    bytes (default 2 GB); beyond them ParameterError names the limit.

    The reference is read once, as :meth:`Reference.table` on the control grid (its rows
    are logged, and handed to the controller). On a :class:`TruePlant` on its fast or
    reference path the state is integrated in place by the stepper's kernels and logged by
    one kernel call per tick; with a controller that has a packed tick
    (:meth:`Controller.packed`: the built-in ones on their fast and reference paths) the
    loop is fused: the tick writes torque and signals straight into row ``k`` of one
    preallocated array (the log's signals are views of its columns), with no per-tick
    objects. Otherwise ``controller.compute`` is called with a :class:`Measurement` and a
    :class:`ReferenceSample` per tick, and the plant steps through :func:`rk4_step`. All
    loops log the same numbers (bit for bit when the same kernels run) and raise the same
    errors.
    """
    robot = plant.robot
    duration = _check_positive("duration", duration)
    dt = _check_positive("dt", dt)
    if not isinstance(substeps, int) or substeps < 1:
        raise ParameterError(f"substeps must be an integer >= 1, got {substeps!r}")
    coords = np.array(coords0, dtype=float).ravel()
    eta = np.zeros(robot.n) if eta0 is None else np.array(eta0, dtype=float).ravel()
    if coords.size != robot.nv:
        raise DimensionError(
            f"initial coordinates have {coords.size} entries, {robot.name} has {robot.nv} "
            f"({', '.join(robot.coordinate_names)})"
        )
    if eta.size != robot.n:
        raise DimensionError(
            f"initial eta has {eta.size} entries, {robot.name} has {robot.n} "
            f"({', '.join(robot.eta_names)})"
        )
    reference.check_robot(len(robot.arm_joints), robot.name)
    size: dict[str, Any] = {"nv": robot.nv, "n": robot.n, "n_arm": len(robot.arm_joints)}
    steps = check_run_size(
        duration=duration,
        dt=dt,
        substeps=substeps,
        memory_budget=memory_budget,
        max_substeps=max_substeps,
        **size,
    )
    if steps < 1:
        raise ParameterError(f"duration {duration} s is shorter than one control period {dt} s")
    h = dt / substeps

    n, n_arm = robot.n, len(robot.arm_joints)
    rows = steps + 1
    t_grid = np.arange(rows) * dt
    table = _reference_table(reference, t_grid, robot.name)
    plant.reset()
    controller.reset()
    # RK4 in place on the stepper's buffers (coords, eta are views into them), compiled or
    # run by CPython; None on the plant's numpy path
    stepper = plant._stepper() if isinstance(plant, TruePlant) else None
    packed = controller.packed() if stepper is not None else None
    signals: dict[str, np.ndarray] = {}
    if packed is not None:
        _check_packed(packed, controller.name, n)
        check_run_size(  # again with the controller's own signal count
            duration=duration,
            dt=dt,
            substeps=substeps,
            memory_budget=memory_budget,
            max_substeps=max_substeps,
            signals=packed.size,
            **size,
        )
        out_rows = np.full((rows, packed.size), np.nan)
        for name, start, stop, scalar in packed.signals:
            signals[name] = out_rows[:, start] if scalar else out_rows[:, start:stop]
    log = SimulationLog(
        t=t_grid,
        coords=np.full((rows, robot.nv), np.nan),
        eta=np.full((rows, robot.n), np.nan),
        tau=np.full((rows, robot.n), np.nan),
        ref_pose=table[:, 0:3].copy(),
        ref_velocity=table[:, 3:5].copy(),
        q_d=table[:, 7 : 7 + n_arm].copy(),
        dq_d=table[:, 7 + n_arm : 7 + 2 * n_arm].copy(),
        signals=signals,
        meta={
            "robot": robot.name,
            "controller": controller.name,
            "dt": dt,
            "substeps": substeps,
            "duration": steps * dt,
            "coordinate_names": list(robot.coordinate_names),
            "eta_names": list(robot.eta_names),
            "tau_names": list(robot.tau_names),
            "arms": {arm: list(joints) for arm, joints in robot.arms.items()},
            "joint_units": _joint_units(robot),
            "status": "ok",
            "message": "",
            **(meta or {}),
        },
    )

    def diverged(k: int, why: str) -> SimulationDiverged:
        log.meta["status"] = "diverged"
        log.meta["message"] = f"diverged at t = {k * dt:.6g} s: {why}"
        return SimulationDiverged(
            f"{controller.name} on {robot.name}: {log.meta['message']}", log.truncated(k + 1)
        )

    def beyond_bounds(k: int) -> SimulationDiverged:
        return diverged(
            k,
            f"state beyond bounds (|x|,|y| <= {bounds.position:g} m, "
            f"|eta| <= {bounds.velocity:g}); eta = {np.round(eta, 3).tolist()}",
        )

    def bad_torque(k: int, tau: np.ndarray) -> SimulationDiverged:
        return diverged(k, f"torque {np.round(tau, 3).tolist()} is not finite or beyond bounds")

    log_coords, log_eta, log_tau = log.coords, log.eta, log.tau
    if stepper is not None:
        stepper.load(coords, eta)
        coords, eta, q_now = stepper.coords, stepper.eta, stepper.q
        stepper.set_bounds(bounds.position, bounds.velocity)
        kern, pack = stepper.kern, stepper.pack
        record, ip, w = kern.record, pack.ip, pack.w
        torque_bound = float(bounds.torque)
        nonfinite, beyond = kern.STATE_NONFINITE, kern.STATE_BEYOND_BOUNDS

    if packed is not None:
        # the fused loop: the controller writes torque and signals into row k of out_rows;
        # one kernel call logs the state and checks the torque, one step of the plant
        tick, step = packed.tick, stepper.step  # type: ignore[union-attr]
        next_event = plant.next_event_time()
        for k in range(rows):
            t = k * dt
            if next_event <= t + 1e-12:
                plant.advance_to(t)
                next_event = plant.next_event_time()
            row = out_rows[k]
            tick(t, coords, eta, q_now, table[k], row)
            tau = row[:n]
            if not record(k, tau, torque_bound, log_coords, log_eta, log_tau, ip, w):
                raise bad_torque(k, tau)
            if progress is not None:
                progress(k, steps)
            if observer is not None:
                observer(k, log)
            if k == steps:
                break
            status = step(tau, h, substeps)
            if status == nonfinite:
                raise diverged(k, "the state is not finite")
            if status == beyond:
                raise beyond_bounds(k)
        return log

    for k in range(rows):
        t = k * dt
        plant.advance_to(t)
        ref = ReferenceSample.from_row(t, table[k])
        q = q_now.copy() if stepper is not None else robot.configuration(coords)
        state = Measurement(t, coords.copy(), q, eta.copy())
        out = controller.compute(t, state, ref)
        tau = np.asarray(out.tau, dtype=float)
        if tau.shape != (n,):
            raise DimensionError(
                f"{controller.name} returned tau of shape {tau.shape}, expected ({robot.n},)"
            )
        if stepper is not None:  # logs coords, eta, tau and checks tau in one kernel call
            bad_tau = not record(k, tau, torque_bound, log_coords, log_eta, log_tau, ip, w)
        else:
            log_coords[k] = coords
            log_eta[k] = eta
            log_tau[k] = tau
            bad_tau = (
                not np.all(np.isfinite(tau)) or np.max(np.abs(tau), initial=0.0) > bounds.torque
            )
        if out.signals:
            for key, value in out.signals.items():
                buf = signals.get(key)
                value = np.asarray(value, dtype=float)
                if buf is None:
                    buf = signals[key] = np.full((rows, *value.shape), np.nan)
                buf[k] = value
        if bad_tau:
            raise bad_torque(k, tau)
        if progress is not None:
            progress(k, steps)
        if observer is not None:
            observer(k, log)
        if k == steps:
            break
        if stepper is not None:
            status = stepper.step(tau, h, substeps)
            if status == nonfinite:
                raise diverged(k, "the state is not finite")
            if status == beyond:
                raise beyond_bounds(k)
            continue
        for _ in range(substeps):
            coords, eta = rk4_step(plant, coords, eta, tau, h)
        if not (np.all(np.isfinite(coords)) and np.all(np.isfinite(eta))):
            raise diverged(k, "the state is not finite")
        if np.max(np.abs(coords[:2])) > bounds.position or np.max(np.abs(eta)) > bounds.velocity:
            raise beyond_bounds(k)
    return log


def _reference_table(reference: Reference, t: np.ndarray, robot_name: str) -> np.ndarray:
    """``reference.table(t)``, checked (shape, finite) and read-only."""
    table = np.array(reference.table(t), dtype=float)
    width = reference.width
    if table.shape != (t.size, width):
        raise DimensionError(
            f"{type(reference).__name__}.table returned shape {table.shape}, expected "
            f"({t.size}, {width}) for {robot_name}"
        )
    bad = ~np.all(np.isfinite(table), axis=1)
    if bad.any():
        first = int(np.argmax(bad))
        raise ParameterError(
            f"the reference is not finite at t = {t[first]:.6g} s: {table[first].tolist()}"
        )
    table.setflags(write=False)
    return table


def _check_packed(packed: PackedTick, name: str, n: int) -> None:
    """A controller's :class:`PackedTick` fits its output vector (else a clear error)."""
    if packed.size < n:
        raise DimensionError(f"{name}: packed tick has {packed.size} outputs, fewer than n = {n}")
    for signal, start, stop, scalar in packed.signals:
        if not (0 <= start <= stop <= packed.size) or (scalar and stop != start + 1):
            raise DimensionError(
                f"{name}: packed signal {signal!r} at [{start}, {stop}) does not fit "
                f"its {packed.size} outputs"
            )
