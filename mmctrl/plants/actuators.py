"""The actuator model: what the plant receives when a controller commands a torque.

docs/model.md section 8.1 states the model; this docstring is the same, in code terms.

One actuator per entry of ``tau`` (``robot.tau_names``: right wheel, left wheel, then the
arm joints in eta order), each acting on its URDF joint about the joint's own axis. SI
units: torques [N m] (forces [N] on a prismatic joint), velocities [rad/s] ([m/s]), time
[s]. At control tick ``j`` (``t_j = j dt``) actuator ``i`` turns the command ``c`` into the
applied torque ``y_j``, held over ``[t_j, t_j + dt)``, in this order:

1. **Latency** of ``k`` control periods (a FIFO): ``u = c_{j-k}``; ``u = 0`` for ``j < k``
   (nothing was commanded before the start).
2. **Effort limit** ``E_i``: ``u`` is clipped to ``[-E_i, E_i]``.
3. **Motor lag**, first order with time constant ``T_i``, ``T dy/dt = u - y``, discretised
   exactly for ``u`` held over one period: ``y_lag = y_{j-1} + a_i (u - y_{j-1})`` with
   ``a_i = 1 - exp(-dt/T_i)``; the applied value is the lag's state at the end of the
   period, so a step commanded at tick 0 gives ``1 - exp(-(j+1) dt/T)`` at tick ``j``
   (63.2 % over the tick whose period ends at ``t = T``), and ``T = 0`` (no lag) gives
   ``y_lag = u`` exactly, without a period of delay.
4. **Slew-rate limit** ``R_i`` [N m/s]: ``y_lag - y_{j-1}`` is clipped to
   ``[-R_i dt, R_i dt]``; then ``y`` is clipped to ``[-E_i, E_i]`` once more (against the
   rounding of steps 3 and 4; mathematically it already holds).
5. **Velocity limit** ``V_i``: with ``w_i`` the joint's velocity at ``t_j``, the actuator
   delivers no torque that would push the joint further beyond its limit: ``y = 0`` if
   ``w_i >= V_i`` and ``y > 0``, or ``w_i <= -V_i`` and ``y < 0``; any other torque
   (braking, or below the limit) passes. This is a hard cut, like a drive's speed limit,
   and the only step that may change the torque faster than ``R_i``. ``y_j`` is also the
   state of steps 3 and 4 at the next tick; ``y_{-1} = 0``.

A limit that is absent is ``inf`` in the arrays (``None`` in the API): unlimited effort,
velocity or rate, and ``T = 0`` means no lag. NaN commands pass through as NaN (the plant
then stops the run as diverged). On the reduced plant a wheel's joint velocity is its spin
rate under the rolling constraint, ``w = s (v - y_w omega) / r`` (docs/model.md section
2.2; :func:`joint_rates`); a plant whose wheels can slip (MuJoCo) hands the actuators the
joints' own velocities instead (:meth:`mmctrl.plants.reduced.Plant.joint_speeds`,
:func:`actuator_tick_at`), so a slipping wheel is limited at its real spin.

The arithmetic is in plain loops on flat float64 arrays (:func:`actuator_step`,
:func:`joint_rates`, listed in :data:`KERNELS`) that numba compiles unchanged and CPython
runs as their own bit-identical reference (CONTRIBUTING.md, "Fast paths"); everything
that calls ``exp`` is computed once, when the configuration is made. :class:`Actuators`
holds the configuration and the state.

Limits from the URDF: :func:`actuator_limits` reads each actuated joint's ``<limit
effort=... velocity=...>`` (wheels too; a joint without ``<limit>`` is unlimited) and
applies glob-pattern overrides.

In the simulation loop: :func:`mmctrl.sim.simulate.simulate` (``actuators=``) passes every
command through :func:`actuator_tick`, the same step with the command logged and the joint
rates computed in one kernel call on the two buffers of :class:`Actuators`, ``w``
(float64, laid out by :data:`FLOATS`) and ``ip`` (int64, :data:`INTS`), of which the
per-joint arrays are views; an identity model is skipped.
"""

from __future__ import annotations

import fnmatch
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .._ranges import NON_NEGATIVE, POSITIVE, Range
from ..errors import ParameterError, did_you_mean, shown
from ..kernels.layout import Segments

__all__ = [
    "KERNELS",
    "LIMIT_SOURCES",
    "ActuatorLimits",
    "Actuators",
    "EFFORT",
    "RATE",
    "VELOCITY",
    "actuator_limits",
    "actuator_step",
    "actuator_tick",
    "actuator_tick_at",
    "check_latency",
    "joint_rates",
    "per_joint",
    "unlimited_joints",
    "wheel_rows",
]

#: the plain-Python kernels of this module (compiled as a family by numba)
KERNELS = ("actuator_step", "actuator_tick", "actuator_tick_at", "joint_rates")

#: flags of :func:`actuator_step` (``active[i]``, a sum of these): which limits acted
EFFORT = 1  # the (delayed) command was beyond the effort limit
RATE = 2  # the slew-rate limit cut the change
VELOCITY = 4  # the velocity limit cut the torque to 0

#: ``[plant.actuators] limits``: where the effort and velocity limits come from
LIMIT_SOURCES = ("urdf", "none")

#: a limit [N m, rad/s, N m/s]: > 0 (0 would lock the joint or forbid any change)
LIMIT_RANGE = POSITIVE
#: a lag time constant [s] (0: no lag)
LAG_RANGE = NON_NEGATIVE
#: control periods of latency: an integer >= 0 (its maximum, :data:`mmctrl.limits.MAX_LATENCY`,
#: is read when a value is checked, :func:`check_latency`: it sizes a FIFO)
LATENCY_RANGE = Range(0, None, integer=True)


def check_latency(value: Any) -> int:
    """``value`` as a latency [control periods]: 0 to :data:`mmctrl.limits.MAX_LATENCY`
    (read now, so raising it there raises the bound); ParameterError otherwise."""
    from .. import limits

    problem = Range(0, int(limits.MAX_LATENCY), integer=True).problem(value)
    if problem is not None:
        raise ParameterError(f"latency {problem} (the limit mmctrl.limits.MAX_LATENCY)")
    return int(value)


#: the float buffer ``w`` of :class:`Actuators` (and :func:`actuator_tick`): configuration
#: (``effort``, ``velocity``, ``max_step``, ``lag_a``, the ``wheel`` rows), state (``fifo``,
#: ``y``), the joint-rate scratch and the applied torque
FLOATS = Segments(
    ("effort", "n"),
    ("velocity", "n"),
    ("max_step", "n"),
    ("lag_a", "n"),
    ("wheel", 4),
    ("fifo", "latency * n"),
    ("y", "n"),
    ("rates", "n"),
    ("applied", "n"),
)
#: the int buffer ``ip``: the header (:data:`HEADER`), then ``head`` and the flags ``active``
INTS = Segments(("header", "header"), ("head", 1), ("active", "n"))
#: ``ip``'s header: the latency, then the offsets of every segment (``w``'s, then ``ip``'s)
HEADER = ("latency", *FLOATS.names, "head", "active")
(H_LATENCY, H_EFFORT, H_VELOCITY, H_MAX_STEP, H_LAG_A, H_WHEEL, H_FIFO, H_Y) = range(8)
(H_RATES, H_APPLIED, H_HEAD, H_ACTIVE) = range(8, len(HEADER))

# ------------------------------------------------------------------------------ kernels


def actuator_step(
    tau_cmd: np.ndarray,
    rate_in: np.ndarray,
    effort: np.ndarray,
    velocity: np.ndarray,
    max_step: np.ndarray,
    lag_a: np.ndarray,
    fifo: np.ndarray,
    head: np.ndarray,
    y: np.ndarray,
    out: np.ndarray,
    active: np.ndarray,
) -> None:
    """One control tick of every actuator (steps 1-5 of the module docstring), in place.

    ``tau_cmd`` (n): the command at this tick; ``rate_in`` (n): the joints' velocities.
    Configuration (n each): ``effort`` E, ``velocity`` V, ``max_step`` = R dt, ``lag_a`` =
    1 - exp(-dt/T) (1: no lag). State: ``fifo`` (k n, the last k commands, oldest at
    ``head[0] * n``; k = 0: size 0), ``head`` (1, int64), ``y`` (n, the last applied
    torque). Output: ``out`` (n) the applied torque, ``active`` (n, int64) the flags
    :data:`EFFORT` + :data:`RATE` + :data:`VELOCITY` that acted.
    """
    n = tau_cmd.shape[0]
    k = fifo.shape[0] // n if n > 0 else 0
    base = head[0] * n
    for i in range(n):
        c = tau_cmd[i]
        if k > 0:
            u = fifo[base + i]
            fifo[base + i] = c
        else:
            u = c
        flags = 0
        e = effort[i]
        if u > e:
            u = e
            flags += EFFORT
        elif u < -e:
            u = -e
            flags += EFFORT
        prev = y[i]
        a = lag_a[i]
        target = u if a == 1.0 else prev + a * (u - prev)  # a == 1: exactly u
        s = max_step[i]
        d = target - prev
        if d > s:
            target = prev + s
            flags += RATE
        elif d < -s:
            target = prev - s
            flags += RATE
        if target > e:
            target = e
        elif target < -e:
            target = -e
        w = rate_in[i]
        v = velocity[i]
        if (w >= v and target > 0.0) or (w <= -v and target < 0.0):
            target = 0.0
            flags += VELOCITY
        y[i] = target
        out[i] = target
        active[i] = flags
    if k > 0:
        nxt = head[0] + 1
        if nxt == k:
            nxt = 0
        head[0] = nxt


def joint_rates(eta: np.ndarray, wheel: np.ndarray, out: np.ndarray) -> None:
    """The actuated joints' velocities in tau order from ``eta`` (docs/model.md 2.2).

    ``wheel`` = ``(s_R/r, -s_R y_R/r, s_L/r, -s_L y_L/r)``, the wheels' rows of S:
    ``out[0] = s_R (v - y_R omega)/r``, ``out[1]`` the left wheel's, then the arm rates.
    """
    v = eta[0]
    omega = eta[1]
    out[0] = wheel[0] * v + wheel[1] * omega
    out[1] = wheel[2] * v + wheel[3] * omega
    for i in range(2, eta.shape[0]):
        out[i] = eta[i]


def actuator_tick(
    cmd: np.ndarray, log: np.ndarray, k: int, eta: np.ndarray, w: np.ndarray, ip: np.ndarray
) -> None:
    """A tick of the simulation loop on the packed buffers of :class:`Actuators`.

    The command, the first n entries of ``cmd`` (n = eta's size; the rest, a controller's
    signals, is not read), is logged in row ``k`` of ``log`` (the run's ``tau_cmd``), the
    joint rates of the true ``eta`` (:func:`joint_rates` with the ``wheel`` rows) go into
    the ``rates`` scratch, then :func:`actuator_step` writes the applied torque into
    ``applied``. ``w`` (float64) and ``ip`` (int64) are laid out by :data:`FLOATS` and
    :data:`INTS` (``ip``'s header, :data:`HEADER`, holds the latency and every segment's
    offset). For a plant whose wheels roll without slipping (the reduced plant)."""
    n = eta.shape[0]
    r0 = ip[H_RATES]
    w0 = ip[H_WHEEL]
    joint_rates(eta, w[w0 : w0 + 4], w[r0 : r0 + n])
    _tick(cmd, log, k, n, w, ip)


def actuator_tick_at(
    cmd: np.ndarray, log: np.ndarray, k: int, speeds: np.ndarray, w: np.ndarray, ip: np.ndarray
) -> None:
    """:func:`actuator_tick` at the joints' own velocities ``speeds`` (n, tau order), as a
    contact plant measures them (a slipping wheel spins faster than ``eta`` says), rather
    than the rolling constraint's rates of ``eta``.

    ``cmd``, ``log``, ``k``, ``w``, ``ip``: as :func:`actuator_tick` (the command, the row
    the applied torque is logged to and its index, the float and int buffers)."""
    n = speeds.shape[0]
    r0 = ip[H_RATES]
    for i in range(n):
        w[r0 + i] = speeds[i]
    _tick(cmd, log, k, n, w, ip)


def _tick(cmd: np.ndarray, log: np.ndarray, k: int, n: int, w: np.ndarray, ip: np.ndarray) -> None:
    """The rest of a tick once the ``rates`` scratch holds the joint velocities: the command
    logged in row ``k`` of ``log``, then :func:`actuator_step`."""
    for i in range(n):
        log[k, i] = cmd[i]
    r0 = ip[H_RATES]
    e0 = ip[H_EFFORT]
    v0 = ip[H_VELOCITY]
    s0 = ip[H_MAX_STEP]
    a0 = ip[H_LAG_A]
    f0 = ip[H_FIFO]
    y0 = ip[H_Y]
    o0 = ip[H_APPLIED]
    h0 = ip[H_HEAD]
    c0 = ip[H_ACTIVE]
    actuator_step(
        cmd[:n],
        w[r0 : r0 + n],
        w[e0 : e0 + n],
        w[v0 : v0 + n],
        w[s0 : s0 + n],
        w[a0 : a0 + n],
        w[f0 : f0 + ip[H_LATENCY] * n],
        ip[h0 : h0 + 1],
        w[y0 : y0 + n],
        w[o0 : o0 + n],
        ip[c0 : c0 + n],
    )


def wheel_rows(robot: Any) -> np.ndarray:
    """The ``wheel`` argument of :func:`joint_rates` for ``robot`` (read-only)."""
    r = float(robot.radius)
    rows = []
    for w in (robot.right_wheel, robot.left_wheel):
        rows += [w.axis_sign / r, -w.axis_sign * w.y_offset / r]
    out = np.array(rows, dtype=float)
    out.setflags(write=False)
    return out


# ------------------------------------------------------------------------ configuration

_GLOB = re.compile(r"[*?\[]")


def per_joint(
    names: Sequence[str], table: Mapping[str, Any], what: str, rng: Range = LIMIT_RANGE
) -> dict[str, float]:
    """Joint name -> value from exact names and :mod:`fnmatch` glob patterns.

    An exact name wins over a pattern; of several patterns matching a joint, the last one
    given wins. A name must be one of ``names`` and a pattern must match at least one;
    every value is checked against ``rng``. ``what`` names the table in errors.
    """
    out: dict[str, float] = {}
    exact: dict[str, float] = {}
    for key, value in table.items():
        problem = rng.problem(value)
        if problem is not None:
            raise ParameterError(f"{what}[{key!r}] {problem}")
        if not _GLOB.search(key):
            if key not in names:
                raise ParameterError(
                    f"{what}: no actuated joint {key!r}; actuated joints: "
                    f"{', '.join(names)}{did_you_mean(key, names)}"
                )
            exact[key] = float(value)
            continue
        matched = [j for j in names if fnmatch.fnmatchcase(j, key)]
        if not matched:
            raise ParameterError(
                f"{what}: pattern {key!r} matches no actuated joint; actuated joints: "
                f"{', '.join(names)}"
            )
        for joint in matched:
            out[joint] = float(value)
    out.update(exact)
    return out


class ActuatorLimits:
    """Effort [N m or N] and velocity [rad/s or m/s] limits per tau joint; None: unlimited."""

    def __init__(
        self,
        names: Sequence[str],
        effort: Sequence[float | None],
        velocity: Sequence[float | None],
    ) -> None:
        self.names = tuple(names)
        self.effort = tuple(effort)
        self.velocity = tuple(velocity)
        if not len(self.effort) == len(self.velocity) == len(self.names):
            raise ParameterError(
                f"limits: {len(self.names)} joints, {len(self.effort)} effort and "
                f"{len(self.velocity)} velocity values"
            )

    def __repr__(self) -> str:
        return f"ActuatorLimits({self.as_dict()!r})"

    def as_dict(self) -> dict[str, dict[str, float | None]]:
        """``{joint: {"effort": E, "velocity": V}}`` (None: unlimited), JSON-ready."""
        return {
            n: {"effort": e, "velocity": v}
            for n, e, v in zip(self.names, self.effort, self.velocity)
        }

    def unlimited(self) -> dict[str, tuple[str, ...]]:
        """``{"effort": joints without an effort limit, "velocity": ... without one}``."""
        return {
            "effort": tuple(n for n, e in zip(self.names, self.effort) if e is None),
            "velocity": tuple(n for n, v in zip(self.names, self.velocity) if v is None),
        }


def _urdf_value(value: float | None) -> float | None:
    """A URDF ``<limit>`` value as a limit: None (absent) and 0 both mean unlimited.

    URDF requires ``effort`` and ``velocity`` in every ``<limit>``, so files that mean "not
    specified" write 0 (on continuous wheels in particular); a zero limit would lock the
    joint, so it is read as no limit.
    """
    return None if value is None or value == 0.0 else float(value)


def actuator_limits(
    robot: Any,
    limits: str = "urdf",
    effort: Mapping[str, float] | None = None,
    velocity: Mapping[str, float] | None = None,
) -> ActuatorLimits:
    """The effort and velocity limit of every tau joint (``robot.tau_names``).

    ``limits = "urdf"``: each joint's ``<limit effort velocity>`` from the URDF
    (``robot.urdf_limits``); a joint without ``<limit>``, or with a 0 there, is unlimited.
    ``"none"``: every joint unlimited. ``effort`` and ``velocity`` then override joints by
    exact name or glob pattern (:func:`per_joint`: ``{"right_arm_*": 150.0}``).
    """
    if limits not in LIMIT_SOURCES:
        raise ParameterError(
            f"limits must be one of {', '.join(LIMIT_SOURCES)}, got {shown(limits)}"
        )
    names = tuple(robot.tau_names)
    found = getattr(robot, "urdf_limits", {}) if limits == "urdf" else {}
    eff: dict[str, float | None] = {n: _urdf_value(found.get(n, (None, None))[0]) for n in names}
    vel: dict[str, float | None] = {n: _urdf_value(found.get(n, (None, None))[1]) for n in names}
    eff.update(per_joint(names, effort or {}, "effort"))
    vel.update(per_joint(names, velocity or {}, "velocity"))
    return ActuatorLimits(names, [eff[n] for n in names], [vel[n] for n in names])


def unlimited_joints(robot: Any) -> dict[str, tuple[str, ...]]:
    """The actuated joints of ``robot`` whose URDF gives no effort / velocity limit
    (``mmctrl inspect`` lists them)."""
    return actuator_limits(robot, "urdf").unlimited()


def _vector(
    value: float | Sequence[float | None] | Mapping[str, float] | None,
    names: Sequence[str],
    what: str,
    rng: Range,
    absent: float,
) -> np.ndarray:
    """A per-joint float64 vector from None, a number, a sequence or a name/glob table."""
    n = len(names)
    if value is None:
        return np.full(n, absent)
    if isinstance(value, Mapping):
        out = np.full(n, absent)
        for name, x in per_joint(names, value, what, rng).items():
            out[names.index(name)] = x
        return out
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        values: list[Any] = [value] * n
    else:
        values = list(value)  # type: ignore[arg-type]
        if len(values) != n:
            raise ParameterError(f"{what} must have {n} entries (one per actuator), got {values}")
    out = np.empty(n)
    for i, x in enumerate(values):
        if x is None:
            out[i] = absent
            continue
        problem = rng.problem(x)
        if problem is not None:
            raise ParameterError(f"{what}[{names[i]!r}] {problem}")
        out[i] = float(x)
    return out


def float_vectors(
    a: Any, size_a: int, b: Any, size_b: int, needs: str
) -> tuple[np.ndarray, np.ndarray]:
    """``a`` and ``b`` as contiguous float64 vectors of sizes ``size_a`` and ``size_b``;
    otherwise a :class:`ParameterError` that reads ``needs`` and the two shapes given."""
    va = np.ascontiguousarray(a, dtype=np.float64)
    vb = np.ascontiguousarray(b, dtype=np.float64)
    if va.shape != (size_a,) or vb.shape != (size_b,):
        raise ParameterError(f"{needs}, got {va.shape} and {vb.shape}")
    return va, vb


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


#: the arrays of :meth:`Actuators.kernel_args`, as a fixed-size tuple (so that
#: ``*kernel_args()`` type-checks as 7 arguments of :func:`actuator_step`)
KernelArgs = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]


class Actuators:
    """The actuators of a robot (module docstring): configuration, state and one tick.

    ``names``: the tau joints (``robot.tau_names``); ``dt`` the control period [s];
    ``effort``, ``velocity`` [N m, rad/s] and ``rate`` [N m/s]: a number (every joint),
    one value per joint (None: unlimited) or a table of names / glob patterns (joints not
    named: unlimited); ``lag`` [s] the same (0 or absent: no lag); ``latency`` the control
    periods between a command and its application. ``wheel`` is :func:`wheel_rows` of the
    robot (for :meth:`joint_velocity`). Configuration arrays are read-only; :meth:`step`
    updates the state in place.
    """

    def __init__(
        self,
        names: Sequence[str],
        dt: float,
        *,
        effort: Any = None,
        velocity: Any = None,
        rate: Any = None,
        lag: Any = None,
        latency: int = 0,
        wheel: np.ndarray | None = None,
    ) -> None:
        self.names = tuple(names)
        n = self.n = len(self.names)
        problem = Range(0.0, None, open_low=True).problem(dt)
        if problem is not None:
            raise ParameterError(f"dt {problem}")
        self.dt = float(dt)
        self.latency = check_latency(latency)
        self.effort = _readonly(_vector(effort, self.names, "effort", LIMIT_RANGE, math.inf))
        self.velocity = _readonly(_vector(velocity, self.names, "velocity", LIMIT_RANGE, math.inf))
        self.rate = _readonly(_vector(rate, self.names, "rate", LIMIT_RANGE, math.inf))
        self.lag = _readonly(_vector(lag, self.names, "lag", LAG_RANGE, 0.0))
        # R dt and a = 1 - exp(-dt/T), once (the kernel calls no exp)
        self.max_step = _readonly(np.array([r * self.dt for r in self.rate.tolist()]))
        self.lag_a = _readonly(
            np.array([1.0 if T == 0.0 else -math.expm1(-self.dt / T) for T in self.lag.tolist()])
        )
        self.wheel = None if wheel is None else _readonly(wheel)
        # the arrays of actuator_step as views of two packed buffers laid out by FLOATS
        # and INTS (actuator_tick takes those: fewer arguments to pass per tick); the
        # configuration's views read-only
        dims = {"n": n, "latency": self.latency, "header": len(HEADER)}
        fl, it = FLOATS.slices(dims), INTS.slices(dims)
        self.w = np.zeros(FLOATS.size(dims))
        self.ip = np.zeros(INTS.size(dims), dtype=np.int64)
        values = dict(effort=self.effort, velocity=self.velocity)
        values.update(max_step=self.max_step, lag_a=self.lag_a)
        if self.wheel is not None:
            values["wheel"] = self.wheel
        for name, value in values.items():
            self.w[fl[name]] = value
        starts = {name: sl.start for name, sl in {**fl, **it}.items()}
        self.ip[: len(HEADER)] = [self.latency] + [starts[h] for h in HEADER[1:]]
        self.config = self.w[: fl["fifo"].start]
        self.config.setflags(write=False)
        self.effort, self.velocity, self.max_step, self.lag_a = np.split(self.config[: 4 * n], 4)
        if self.wheel is not None:
            self.wheel = self.config[fl["wheel"]]
        self.state = self.w[fl["fifo"].start :]
        self.fifo, self.y, self.applied = (self.w[fl[x]] for x in ("fifo", "y", "applied"))
        self.counters = self.ip[it["head"].start :]
        self.head, self.active = self.ip[it["head"]], self.ip[it["active"]]

    @classmethod
    def for_robot(
        cls,
        robot: Any,
        dt: float,
        *,
        limits: str = "urdf",
        effort: Mapping[str, float] | None = None,
        velocity: Mapping[str, float] | None = None,
        rate: Any = None,
        lag: Any = None,
        latency: int = 0,
    ) -> Actuators:
        """The actuators of ``robot``: limits from :func:`actuator_limits`, the rest as in
        the constructor."""
        lim = actuator_limits(robot, limits, effort, velocity)
        return cls(
            lim.names,
            dt,
            effort=list(lim.effort),
            velocity=list(lim.velocity),
            rate=rate,
            lag=lag,
            latency=latency,
            wheel=wheel_rows(robot),
        )

    @property
    def is_identity(self) -> bool:
        """Whether :meth:`step` returns every command unchanged (nothing configured)."""
        return (
            self.latency == 0
            and all(math.isinf(x) for x in self.effort.tolist())
            and all(math.isinf(x) for x in self.velocity.tolist())
            and all(math.isinf(x) for x in self.rate.tolist())
            and all(a == 1.0 for a in self.lag_a.tolist())
        )

    def reset(self) -> None:
        """Back to the start: nothing commanded, no torque applied."""
        self.fifo[:] = 0.0
        self.head[0] = 0
        self.y[:] = 0.0
        self.active[:] = 0

    def kernel_args(self) -> KernelArgs:
        """The configuration and state arguments of :func:`actuator_step`, in order
        (``effort, velocity, max_step, lag_a, fifo, head, y``)."""
        return (
            self.effort,
            self.velocity,
            self.max_step,
            self.lag_a,
            self.fifo,
            self.head,
            self.y,
        )

    def joint_velocity(self, eta: np.ndarray) -> np.ndarray:
        """The tau joints' velocities from ``eta`` (:func:`joint_rates`; needs ``wheel``)."""
        if self.wheel is None:
            raise ParameterError("joint_velocity needs the wheel rows (Actuators.for_robot)")
        out = np.empty(self.n)
        joint_rates(np.ascontiguousarray(eta, dtype=np.float64), self.wheel, out)
        return out

    def step(
        self, tau_cmd: np.ndarray, joint_velocity: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """The applied torque of this tick for the command ``tau_cmd`` (n) at the joint
        velocities ``joint_velocity`` (n, tau order); advances the state. ``out``: the
        array to write into (a new one otherwise); :attr:`active` holds the flags."""
        cmd, rates = float_vectors(
            tau_cmd,
            self.n,
            joint_velocity,
            self.n,
            f"step needs {self.n} commands and {self.n} joint velocities",
        )
        result = np.empty(self.n) if out is None else out
        actuator_step(
            cmd,
            rates,
            *self.kernel_args(),
            result,
            self.active,
        )
        return result
