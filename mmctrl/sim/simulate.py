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
from typing import Any, NamedTuple

import numpy as np

from ..controllers.base import Controller, ControlOutput, Measurement, PackedTick
from ..errors import DimensionError, ParameterError, SimulationDiverged, SimulationTipped
from ..kernels.family import Family, direct
from ..kernels.layout import arm_columns
from ..limits import MAX_SUBSTEPS, MEMORY_BUDGET, check_run_size
from ..plants.actuators import Actuators
from ..plants.reduced import STATE_BEYOND_BOUNDS, STATE_NONFINITE, STATE_TIPPED, Plant, rk4_step
from ..plants.sensors import Sensors
from ..signals.log import SimulationLog
from ..signals.reference import Reference, ReferenceSample

__all__ = ["Bounds", "OpenLoop", "Tick", "rk4_step", "simulate"]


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
        """The constant torque as a packed tick (a subclass with its own :meth:`compute`
        overrides this too, to return ``None``)."""
        tau, n = self.tau, self.robot.n
        if tau.shape != (n,):
            return None  # compute() runs: it says what is wrong

        def tick(
            t: float, coords: np.ndarray, eta: np.ndarray, q: np.ndarray, ref: Any, out: Any
        ) -> None:
            out[:n] = tau

        return PackedTick(tick, n, ())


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


#: ``tick(k, t) -> tau``: one control tick of the loop (torque and signals logged in row k)
Tick = Callable[[int, float], np.ndarray]


def simulate(
    plant: Plant,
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
    actuators: Actuators | None = None,
    sensors: Sensors | None = None,
) -> SimulationLog:
    """Run ``controller`` against ``plant`` for ``duration`` seconds.

    ``coords0`` (nv,) is the initial pose of P0 and joint coordinates, ``eta0`` (n,) the
    initial reduced velocity (zero by default). ``progress(k, N)`` is called every
    control tick. ``observer(k, log)`` is called once row ``k`` of the log is written (a
    live viewer reads the log as it grows; it must not change it). Returns the log; raises
    ``SimulationDiverged`` (with ``.log``) if the state blows up. ``dt`` [s] is the control
    period (``substeps`` plant steps per tick); ``bounds`` (:class:`Bounds`) the limits
    beyond which the run diverged; ``meta`` extra entries of the log's ``meta``.

    Before anything is allocated the run is checked against the limits of
    :mod:`mmctrl.limits`: ``substeps <= max_substeps`` (default 1,000) and the log's
    estimated memory (:func:`~mmctrl.limits.estimate_log_bytes`) within ``memory_budget``
    bytes (default 2 GB); beyond them ParameterError names the limit.

    The reference is read once, as :meth:`Reference.table` on the control grid (its rows
    are logged, and handed to the controller). The plant is any
    :class:`~mmctrl.plants.reduced.Plant` (docs/plants.md): the loop resets it to the initial state,
    then per tick applies the events due, runs the controller, has the plant log its state and the
    torque (:meth:`~mmctrl.plants.reduced.Plant.recorder`: on a
    :class:`~mmctrl.plants.reduced.TruePlant` on a kernel path, one kernel call) and advances it by
    one period. A controller with a packed tick (:meth:`Controller.packed`: the built-in ones on
    their kernel paths) writes torque and signals straight into row ``k`` of one preallocated array
    (the log's signals are views of its columns), with no per-tick objects; otherwise
    ``controller.compute`` is called with a :class:`Measurement` and a :class:`ReferenceSample` per
    tick. Both give the same numbers (bit for bit when the same kernels run) and raise the same
    errors.

    ``actuators`` (:class:`~mmctrl.plants.actuators.Actuators`) and ``sensors``
    (:class:`~mmctrl.plants.sensors.Sensors`, docs/model.md section 8) stand between the controller
    and the plant when given and not the identity (an identity model is skipped: the run is
    the one without it, bit for bit). Per tick, after the events: ``sensors.measure`` on
    the true state gives the coordinates, configuration and eta the controller sees; the
    controller's command ``tau_cmd`` goes through ``actuators.step`` at the true joint rates
    (the plant's ``joint_speeds()``, or the rolling constraint's rates of the true eta),
    and the applied torque is logged as ``tau`` (the command as ``tau_cmd``) and held while
    the plant advances. Both are reset first; their ``dt`` must be the run's.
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
    size.update(duration=duration, dt=dt, substeps=substeps)
    size.update(memory_budget=memory_budget, max_substeps=max_substeps)
    steps = check_run_size(**size)
    if steps < 1:
        raise ParameterError(f"duration {duration} s is shorter than one control period {dt} s")
    rows = steps + 1
    t_grid = np.arange(rows) * dt
    table = _reference_table(reference, t_grid, robot.name)
    acting = actuators is not None and not actuators.is_identity
    sensing = sensors is not None and not sensors.is_identity
    for model, on in ((actuators, acting), (sensors, sensing)):
        if on and model is not None and model.dt != dt:
            raise ParameterError(
                f"{type(model).__name__} made for dt = {model.dt:g} s, the run's dt is {dt:g} s"
            )
    if acting:
        assert actuators is not None
        if actuators.n != robot.n or actuators.wheel is None:
            raise DimensionError(
                f"actuators for {actuators.n} joints (made with Actuators.for_robot?), "
                f"{robot.name} has {robot.n} ({', '.join(robot.tau_names)})"
            )
        size["actuated"] = True
        check_run_size(**size)
    if sensing:
        assert sensors is not None
        if (sensors.nv, sensors.n) != (robot.nv, robot.n):
            raise DimensionError(
                f"sensors for nv = {sensors.nv}, n = {sensors.n}; {robot.name} has "
                f"nv = {robot.nv}, n = {robot.n}"
            )
    plant.configure(substeps=substeps, bounds=(bounds.position, bounds.velocity))
    plant.reset(coords, eta)
    controller.reset()
    packed = controller.packed()
    if packed is not None:
        _check_packed(packed, controller.name, robot.n)
        check_run_size(signals=packed.size, **size)  # again with the controller's signals
    log = _new_log(plant, controller, table, t_grid, dt, substeps, steps, meta)
    seen = plant.state(), plant.configuration()  # what the controller reads
    if sensing:
        assert sensors is not None
        sensors.reset()
        reading = np.empty(robot.nv + robot.n + robot.nq)  # sensor_tick's one output
        nv, n = robot.nv, robot.n
        seen = (reading[:nv], reading[nv : nv + n]), reading[nv + n :]
    sense = act = None
    if sensing:
        assert sensors is not None
        sense = _sensor_kernel(plant, sensors, seen)
    if acting:
        assert actuators is not None
        actuators.reset()
        log.tau_cmd = np.full_like(log.tau, np.nan)
        log.meta["effort_limits"] = [
            None if math.isinf(e) else e for e in actuators.effort.tolist()
        ]
        act = _actuator_kernel(plant, actuators, log.tau_cmd)
    if packed is not None and (sense is None or sense.configure is None):
        tick = _packed_ticks(plant, packed, table, log, seen, sense, act)
    else:
        if packed is not None:
            tick = _packed_ticks(plant, packed, table, log, seen, None, None)
        else:
            tick = _computed_ticks(plant, controller, table, log, seen)
        if sense is not None:
            tick = _sensed(sense, tick)
        if act is not None:
            tick = _actuated(act, tick)
    return _run(plant, controller, tick, log, steps, dt, bounds, progress, observer)


def _model_kernels(plant: Plant, module: Any) -> Any:
    """The kernels of ``module`` (:mod:`mmctrl.plants.actuators`, :mod:`mmctrl.plants.sensors`) on
    the
    plant's path: compiled by numba on the compiled path, else the plain functions run by
    CPython on the arrays (their bit-identical reference)."""
    if getattr(plant, "path", "numpy") != "compiled":
        return module
    family = _FAMILIES.get(module.__name__)
    if family is None:
        family = _FAMILIES[module.__name__] = Family([module], module.KERNELS, ())
    return family.compiled()


_FAMILIES: dict[str, Family] = {}


class _SensorKernel(NamedTuple):
    """A reading of the true state per tick: ``step(coords, eta, ip, w, reading)`` (the
    compiled :func:`~mmctrl.plants.sensors.sensor_tick`; true: call ``refill``), then
    ``configure(coords_m, out=q_m)`` unless the kernel makes the configuration (None)."""

    step: Any
    args: tuple[np.ndarray, ...]
    refill: Callable[[], None]
    configure: Any
    coords_m: np.ndarray
    q_m: np.ndarray


class _ActuatorKernel(NamedTuple):
    """The actuators per tick: ``step(cmd, tau_cmd, k, eta, w, ip)`` (the compiled
    :func:`~mmctrl.plants.actuators.actuator_tick`; ``actuator_tick_at`` with the plant's joint
    speeds in place of ``eta``) writes the torque into ``applied``."""

    step: Any
    tau_cmd: np.ndarray
    eta: np.ndarray
    w: np.ndarray
    ip: np.ndarray
    applied: np.ndarray


def _sensor_kernel(
    plant: Plant, sensors: Sensors, seen: tuple[tuple[np.ndarray, np.ndarray], np.ndarray]
) -> _SensorKernel:
    """The sensors' tick reading the true state into ``seen`` (the views of one reading the
    controller reads), checked against the robot."""
    from ..plants import sensors as module

    (coords, eta), robot = plant.state(), plant.robot
    (coords_m, _), q_m = seen
    if sensors.wheel_index.min() < 0:
        raise ParameterError("the sensors need the wheel angles' entries (Sensors.for_robot)")
    layout = sensors.q_layout
    known = len(layout[2]) > 0  # Sensors.for_robot: the reading's q in the kernel
    if known and len(layout[0]) + 2 * len(layout[2]) != robot.nq:
        raise DimensionError(f"the sensors' configuration layout does not fit {robot.name}")
    reading = q_m.base  # seen: views of the one reading (coords, eta, q)
    assert reading is not None and reading.size == robot.nv + robot.n + robot.nq
    args = (coords, eta, sensors.ip, sensors.w, reading)
    step = direct(_model_kernels(plant, module).sensor_tick, *args)
    configure = None if known else robot.configuration
    return _SensorKernel(step, args, sensors.refill, configure, coords_m, q_m)


def _actuator_kernel(plant: Plant, actuators: Actuators, tau_cmd: np.ndarray) -> _ActuatorKernel:
    """The actuators' tick at the true joint rates (the plant's :meth:`joint_speeds`, or
    the rolling constraint's rates of its ``eta``), the command logged in ``tau_cmd``."""
    from ..plants import actuators as module

    speeds = plant.joint_speeds()
    kernels = _model_kernels(plant, module)
    if speeds is None:  # the rolling constraint's rates of eta
        kernel, speeds = kernels.actuator_tick, plant.state()[1]
    else:  # the joints' own velocities (a slipping wheel's real spin)
        kernel = kernels.actuator_tick_at
    w, ip = actuators.w, actuators.ip
    step = direct(kernel, tau_cmd[0], tau_cmd, 0, speeds, w, ip)
    return _ActuatorKernel(step, tau_cmd, speeds, w, ip, actuators.applied)


def _sensed(sense: _SensorKernel, tick: Tick) -> Tick:
    """``tick`` after a reading of the true state into the arrays the controller reads."""
    step, (coords, eta, ip, w, reading), refill, configure, coords_m, q_m = sense

    def sensed(k: int, t: float) -> np.ndarray:
        if step(coords, eta, ip, w, reading):
            refill()
        if configure is not None:
            configure(coords_m, out=q_m)
        return tick(k, t)

    return sensed


def _actuated(act: _ActuatorKernel, tick: Tick) -> Tick:
    """``tick`` whose command goes through the actuators (at the true joint rates): the
    command logged in ``tau_cmd``, the applied torque returned."""
    step, tau_cmd, eta, w, ip, applied = act

    def actuated(k: int, t: float) -> np.ndarray:
        step(tick(k, t), tau_cmd, k, eta, w, ip)
        return applied

    return actuated


def _new_log(
    plant: Plant,
    controller: Controller,
    table: np.ndarray,
    t_grid: np.ndarray,
    dt: float,
    substeps: int,
    steps: int,
    meta: dict[str, Any] | None,
) -> SimulationLog:
    """The run's log, every row NaN until the loop writes it; the reference already in."""
    robot = plant.robot
    rows = t_grid.size
    q_d, dq_d, _ = arm_columns(len(robot.arm_joints))
    return SimulationLog(
        t=t_grid,
        coords=np.full((rows, robot.nv), np.nan),
        eta=np.full((rows, robot.n), np.nan),
        tau=np.full((rows, robot.n), np.nan),
        ref_pose=table[:, 0:3].copy(),
        ref_velocity=table[:, 3:5].copy(),
        q_d=table[:, q_d].copy(),
        dq_d=table[:, dq_d].copy(),
        signals={},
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


def _packed_ticks(
    plant: Plant,
    packed: PackedTick,
    table: np.ndarray,
    log: SimulationLog,
    seen: tuple[tuple[np.ndarray, np.ndarray], np.ndarray],
    sense: _SensorKernel | None,
    act: _ActuatorKernel | None,
) -> Tick:
    """The fused tick: the controller writes torque and signals into row ``k`` of one array
    whose columns are the log's signals; the state is read from ``seen``, ``((coords, eta),
    q)`` (the plant's views, or the sensors' reading). With ``sense`` (whose kernel makes
    the configuration) and ``act``, the sensors' and the actuators' kernels are called in
    the same closure (one Python call per tick for the three)."""
    out_rows = np.full((table.shape[0], packed.size), np.nan)
    for name, start, stop, scalar in packed.signals:
        log.signals[name] = out_rows[:, start] if scalar else out_rows[:, start:stop]
    (coords, eta), q = seen
    inner, n = packed.tick, plant.robot.n
    if sense is None and act is None:

        def tick(k: int, t: float) -> np.ndarray:
            row = out_rows[k]
            inner(t, coords, eta, q, table[k], row)
            return row[:n]

        return tick
    if act is None:
        assert sense is not None
        return _sensed(sense, _packed_ticks(plant, packed, table, log, seen, None, None))
    step, tau_cmd, true_eta, aw, aip, applied = act
    if sense is None:

        def acted(k: int, t: float) -> np.ndarray:
            row = out_rows[k]
            inner(t, coords, eta, q, table[k], row)
            step(row, tau_cmd, k, true_eta, aw, aip)
            return applied

        return acted
    read, (c, e, sip, sw, reading), refill = sense[:3]

    def fused(k: int, t: float) -> np.ndarray:
        if read(c, e, sip, sw, reading):
            refill()
        row = out_rows[k]
        inner(t, coords, eta, q, table[k], row)
        step(row, tau_cmd, k, true_eta, aw, aip)
        return applied

    return fused


def _computed_ticks(
    plant: Plant,
    controller: Controller,
    table: np.ndarray,
    log: SimulationLog,
    seen: tuple[tuple[np.ndarray, np.ndarray], np.ndarray],
) -> Tick:
    """``controller.compute`` with a :class:`Measurement` (of ``seen``, ``((coords, eta),
    q)``) and a :class:`ReferenceSample`; its torque checked, its signals logged as they
    come."""
    (coords, eta), q = seen
    robot, signals, rows = plant.robot, log.signals, table.shape[0]

    def tick(k: int, t: float) -> np.ndarray:
        ref = ReferenceSample.from_row(t, table[k])
        state = Measurement(t, coords.copy(), q.copy(), eta.copy())
        out = controller.compute(t, state, ref)
        tau = np.ascontiguousarray(out.tau, dtype=float)  # C order: the actuators read it
        if tau.shape != (robot.n,):
            raise DimensionError(
                f"{controller.name} returned tau of shape {tau.shape}, expected ({robot.n},)"
            )
        for key, value in (out.signals or {}).items():
            buf = signals.get(key)
            value = np.asarray(value, dtype=float)
            if buf is None:
                buf = signals[key] = np.full((rows, *value.shape), np.nan)
            buf[k] = value
        return tau

    return tick


def _run(
    plant: Plant,
    controller: Controller,
    tick: Tick,
    log: SimulationLog,
    steps: int,
    dt: float,
    bounds: Bounds,
    progress: Callable[[int, int], None] | None,
    observer: Callable[[int, SimulationLog], None] | None,
) -> SimulationLog:
    """The loop: events due, the controller's tick, the plant logs and advances."""
    robot = plant.robot
    _, eta = plant.state()

    def diverged(k: int, why: str, status: str = "diverged") -> SimulationDiverged:
        log.meta["status"] = status
        log.meta["message"] = f"{status} at t = {k * dt:.6g} s: {why}"
        error = SimulationTipped if status == "tipped" else SimulationDiverged
        return error(
            f"{controller.name} on {robot.name}: {log.meta['message']}", log.truncated(k + 1)
        )

    torque_bound = float(bounds.torque)
    record, advance = plant.recorder(log, torque_bound), plant.advance
    validity = _validity_recorder(plant, log)
    next_event = plant.next_event_time()
    for k in range(steps + 1):
        t = k * dt
        if next_event <= t + 1e-12:
            plant.advance_to(t)
            next_event = plant.next_event_time()
        tau = tick(k, t)
        if not record(k, tau):
            why = f"torque {np.round(tau, 3).tolist()} is not finite or beyond bounds"
            raise diverged(k, why)
        if validity is not None:
            validity(k)
        if progress is not None:
            progress(k, steps)
        if observer is not None:
            observer(k, log)
        if k == steps:
            break
        status = advance(tau, dt)
        if not status:  # OK (0): one test per tick, the causes only on the way out
            continue
        if status == STATE_TIPPED:  # the tipped state is the next row's, kept in the log
            record(k + 1, tau)
            if validity is not None:
                validity(k + 1)
            raise diverged(k + 1, getattr(plant, "problem", "") or "the base tipped over", "tipped")
        if status == STATE_NONFINITE:
            raise diverged(k, getattr(plant, "problem", "") or "the state is not finite")
        if status == STATE_BEYOND_BOUNDS:
            raise diverged(
                k,
                f"state beyond bounds (|x|,|y| <= {bounds.position:g} m, "
                f"|eta| <= {bounds.velocity:g}); eta = {np.round(eta, 3).tolist()}",
            )
    return log


def _validity_recorder(plant: Plant, log: SimulationLog) -> Callable[[int], None] | None:
    """``record(k)``: the plant's validity signals (:meth:`~mmctrl.plants.reduced.Plant.validity`)
    into row ``k`` of the log's signals of the same names; ``None`` for a plant without
    signals (the reduced model)."""
    validity = plant.validity
    names = list(validity())
    if not names:
        return None
    rows = log.t.size
    buffers = [log.signals.setdefault(name, np.full(rows, np.nan)) for name in names]

    def record(k: int) -> None:
        for buf, value in zip(buffers, validity().values()):
            buf[k] = value

    return record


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
