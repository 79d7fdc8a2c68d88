"""Reference trajectories: a unicycle cart for the platform, sinusoids for the arms.

The reference cart obeys the unicycle kinematics exactly
(``xdot_r = v_r cos th_r``, ``ydot_r = v_r sin th_r``, ``thdot_r = omega_r``), so a
perfect tracker has zero error. Units: m, rad, s.

Two ways to read a reference: :meth:`Reference.sample` (one instant, as objects) and
:meth:`Reference.table` (a whole time grid at once, one packed row per instant, see
:data:`BASE_COLUMNS`), which the simulator uses. The built-in references compute the
table with numpy in the same operations and order as ``sample``; where numpy's float64
``sin`` and ``cos`` are the C library's (as on the x86-64 Linux wheels; the tests check
it), the two agree bit for bit, elsewhere within an ulp. A reference that only defines
``sample`` gets a table sampled instant by instant. A simulation reads only the table.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np

from ..errors import DimensionError, ParameterError
from ..kernels.layout import BASE_COLUMNS, BASE_WIDTH, arm_columns, reference_width

__all__ = [
    "BASE_COLUMNS",
    "ArmSinusoids",
    "ArmSplines",
    "BaseReference",
    "BaseSample",
    "Circle",
    "Lemniscate",
    "Line",
    "Reference",
    "ReferenceSample",
    "Waypoints",
    "sample_row",
    "Ramped",
    "ramp_warp",
]


_T = TypeVar("_T")


def _direct_init(cls: type[_T]) -> type[_T]:
    """``cls`` (a frozen dataclass) with an ``__init__`` that stores the fields straight
    into the instance ``__dict__``.

    The samples are built once per control tick; the dataclass's own ``__init__`` calls
    ``object.__setattr__`` once per field, about twice as slow. The replacement takes the
    same arguments (positional or by keyword, as ``dataclasses.replace`` passes them);
    fields, repr, equality, hashing and the frozen ``__setattr__`` stay the dataclass's.
    """
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    source = [f"def __init__(self, {', '.join(names)}):", "    d = self.__dict__"]
    source += [f"    d[{name!r}] = {name}" for name in names]
    space: dict[str, Any] = {}
    exec("\n".join(source), space)
    init = space["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__module__ = cls.__module__
    cls.__init__ = init  # type: ignore[method-assign]
    return cls


@_direct_init
@dataclasses.dataclass(frozen=True)
class BaseSample:
    """The reference cart at one instant."""

    pose: np.ndarray  # (3,) x_r, y_r, th_r [m, m, rad]
    v: float  # [m/s]
    omega: float  # [rad/s]
    v_dot: float  # [m/s^2]
    omega_dot: float  # [rad/s^2]


@_direct_init
@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    """Everything a tracking controller needs from the reference at time t."""

    t: float
    base: BaseSample
    q_d: np.ndarray  # (n_arm,) desired arm joint positions, eta order
    dq_d: np.ndarray  # (n_arm,)
    ddq_d: np.ndarray  # (n_arm,)

    @classmethod
    def from_row(cls, t: float, row: np.ndarray) -> ReferenceSample:
        """The sample of a :meth:`Reference.table` row (its arrays are views of ``row``)."""
        q_d, dq_d, ddq_d = arm_columns((row.shape[0] - BASE_WIDTH) // 3)
        base = BaseSample(row[:3], float(row[3]), float(row[4]), float(row[5]), float(row[6]))
        return cls(t, base, row[q_d], row[dq_d], row[ddq_d])


#: the columns of a base reference's table rows; a :meth:`Reference.table` row continues
#: with ``q_d``, ``dq_d`` and ``ddq_d`` (n_arm entries each)


def _grid(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise DimensionError(f"a reference table needs a 1-D array of times, got shape {t.shape}")
    return t


def _columns(*cols: np.ndarray | float, size: int) -> np.ndarray:
    out = np.empty((size, len(cols)))
    for j, col in enumerate(cols):
        out[:, j] = col
    return out


def sample_row(sample: ReferenceSample) -> np.ndarray:
    """The :class:`ReferenceSample` ``sample`` as one :meth:`Reference.table` row."""
    base = sample.base
    return np.concatenate(
        [
            np.asarray(base.pose, dtype=float).ravel(),
            [base.v, base.omega, base.v_dot, base.omega_dot],
            np.asarray(sample.q_d, dtype=float).ravel(),
            np.asarray(sample.dq_d, dtype=float).ravel(),
            np.asarray(sample.ddq_d, dtype=float).ravel(),
        ]
    )


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a finite number > 0, got {value}")
    return value


class _Sampled:
    """A reference read two ways, ``sample(t)`` and ``table(t)``, that must agree.

    The rule, applied once when a subclass is created: a class that defines its own
    ``sample`` but not its own ``table`` gets :meth:`sampled_table` as its ``table`` (a
    table sampled instant by instant), so an inherited vectorised table never outlives the
    formula it vectorises. Subclasses give :meth:`sample_row` (one table row of a sample)
    and :attr:`width` (its length).
    """

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "sample" in vars(cls) and "table" not in vars(cls):
            cls.table = cls.sampled_table  # type: ignore[attr-defined]

    def sample(self, t: float) -> Any:
        """The reference at time ``t`` [s]."""
        raise NotImplementedError  # pragma: no cover (every reference defines it)

    @property
    def width(self) -> int:
        """Entries of a table row."""
        raise NotImplementedError  # pragma: no cover (every reference defines it)

    def sample_row(self, sample: Any) -> np.ndarray | tuple[float, ...]:
        """The table row of ``sample`` (a :meth:`sample`)."""
        raise NotImplementedError  # pragma: no cover (every reference defines it)

    def sampled_table(self, t: np.ndarray) -> np.ndarray:
        """``(len(t), width)``: :meth:`sample` at each time of the grid ``t``, one row each."""
        t = _grid(t)
        out = np.empty((t.size, self.width))
        for i, ti in enumerate(t.tolist()):
            out[i] = self.sample_row(self.sample(ti))
        return out


class BaseReference(_Sampled, abc.ABC):
    """A unicycle reference for the platform."""

    @abc.abstractmethod
    def sample(self, t: float) -> BaseSample: ...

    @property
    def width(self) -> int:
        """Entries of a :meth:`table` row: :data:`BASE_COLUMNS`."""
        return BASE_WIDTH

    def sample_row(self, sample: BaseSample) -> tuple[float, ...]:
        """The :data:`BASE_COLUMNS` of ``sample``: pose, v, omega, v_dot, omega_dot."""
        return (*sample.pose, sample.v, sample.omega, sample.v_dot, sample.omega_dot)

    def table(self, t: np.ndarray) -> np.ndarray:
        """``(len(t), BASE_WIDTH)``: one row per time, columns :data:`BASE_COLUMNS`.

        This default samples instant by instant (:meth:`sampled_table`); the built-in
        references vectorise it.
        """
        return self.sampled_table(t)


@dataclasses.dataclass(frozen=True)
class Circle(BaseReference):
    """Counter-clockwise circle: ``x = cx + R sin(w t + phase)``, ``y = cy - R cos(w t + phase)``.

    ``speed`` is v_r [m/s]; omega_r = speed / radius. The paper's Case A is
    ``Circle(center=(2, 2), radius=2, speed=2)``.
    """

    center: tuple[float, float]
    radius: float
    speed: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        _positive("circle radius", self.radius)
        _positive("circle speed", self.speed)

    def sample(self, t: float) -> BaseSample:
        w = self.speed / self.radius
        th = w * t + self.phase
        radius, (cx, cy) = self.radius, self.center
        x = cx + radius * math.sin(th)
        y = cy - radius * math.cos(th)
        return BaseSample(np.array([x, y, th]), self.speed, w, 0.0, 0.0)

    def table(self, t: np.ndarray) -> np.ndarray:
        t = _grid(t)
        w = self.speed / self.radius
        th = w * t + self.phase
        radius, (cx, cy) = self.radius, self.center
        x = cx + radius * np.sin(th)
        y = cy - radius * np.cos(th)
        return _columns(x, y, th, self.speed, w, 0.0, 0.0, size=t.size)


@dataclasses.dataclass(frozen=True)
class Line(BaseReference):
    """Straight line from ``start`` at heading ``heading`` [rad] with constant ``speed``."""

    start: tuple[float, float]
    heading: float
    speed: float

    def __post_init__(self) -> None:
        _positive("line speed", self.speed)

    def sample(self, t: float) -> BaseSample:
        s = self.speed * t
        x = self.start[0] + s * math.cos(self.heading)
        y = self.start[1] + s * math.sin(self.heading)
        return BaseSample(np.array([x, y, self.heading]), self.speed, 0.0, 0.0, 0.0)

    def table(self, t: np.ndarray) -> np.ndarray:
        t = _grid(t)
        s = self.speed * t
        x = self.start[0] + s * math.cos(self.heading)
        y = self.start[1] + s * math.sin(self.heading)
        return _columns(x, y, self.heading, self.speed, 0.0, 0.0, 0.0, size=t.size)


@dataclasses.dataclass(frozen=True)
class Lemniscate(BaseReference):
    """Figure eight of Gerono: ``x = cx + a sin u``, ``y = cy + a sin u cos u``, ``u = 2 pi t/T``.

    ``size`` is a [m], ``period`` T [s]. The heading is the continuous tangent angle, so
    v_r > 0 throughout and the cart is an exact unicycle.
    """

    center: tuple[float, float]
    size: float
    period: float

    def __post_init__(self) -> None:
        _positive("lemniscate size", self.size)
        _positive("lemniscate period", self.period)

    def _terms(
        self, trig: tuple[Any, Any, Any, Any], sqrt: Callable[[Any], Any]
    ) -> tuple[Any, ...]:
        """Position, its rate, v, omega and their rates from ``(sin u, cos u, cos 2u, sin 2u)``;
        the same operations on floats (:meth:`sample`) and arrays (:meth:`table`)."""
        a, w = self.size, 2.0 * math.pi / self.period
        su, cu, c2, s2 = trig
        x, y = self.center[0] + a * su, self.center[1] + 0.5 * a * s2
        dx, dy = a * w * cu, a * w * c2
        ddx, ddy = -a * w * w * su, -2.0 * a * w * w * s2
        dddx, dddy = -a * w**3 * cu, -4.0 * a * w**3 * c2
        v2 = dx * dx + dy * dy
        v = sqrt(v2)
        cross = dx * ddy - dy * ddx
        omega = cross / v2
        v_dot = (dx * ddx + dy * ddy) / v
        d_cross = dx * dddy - dy * dddx
        omega_dot = (d_cross * v2 - cross * 2.0 * (dx * ddx + dy * ddy)) / (v2 * v2)
        return x, y, dx, dy, v, omega, v_dot, omega_dot

    def sample(self, t: float) -> BaseSample:
        u = 2.0 * math.pi / self.period * t
        trig = math.sin(u), math.cos(u), math.cos(2 * u), math.sin(2 * u)
        x, y, dx, dy, v, omega, v_dot, omega_dot = self._terms(trig, math.sqrt)
        th = math.atan2(dy, dx)  # in (-pi, pi]; the tracking error e3 is wrapped anyway
        return BaseSample(np.array([x, y, th]), v, omega, v_dot, omega_dot)

    def table(self, t: np.ndarray) -> np.ndarray:
        t = _grid(t)
        u = 2.0 * math.pi / self.period * t
        trig = np.sin(u), np.cos(u), np.cos(2 * u), np.sin(2 * u)
        x, y, dx, dy, v, omega, v_dot, omega_dot = self._terms(trig, np.sqrt)
        # numpy's arctan2 is not the C library's atan2 (it differs in the last bit)
        th = np.array([math.atan2(b, a) for a, b in zip(dx.tolist(), dy.tolist())])
        return _columns(x, y, th, v, omega, v_dot, omega_dot, size=t.size)


@dataclasses.dataclass(frozen=True, eq=False)
class Waypoints(BaseReference):
    """A unicycle cart through planar waypoints ``(t_i, x_i, y_i)``, interpolated C2.

    ``x(t)`` and ``y(t)`` are cubic splines (:class:`scipy.interpolate.CubicSpline`,
    not-a-knot ends: continuous up to the second derivative); the cart follows them
    exactly: ``v_r = |(x', y')|``, ``th_r = atan2(y', x')`` (unwrapped),
    ``omega_r = (x' y'' - y' x'') / v_r^2``, ``v_dot = (x' x'' + y' y'') / v_r`` and
    ``omega_dot`` from the third derivative (piecewise constant). The speed must stay
    above zero (a path that stops or turns on the spot has no unicycle heading): checked
    on a fine grid when built. Between ``t_0`` and the last waypoint only.

    Build it with :meth:`from_points` (times given) or :meth:`from_path` (points and a
    speed: times from the chord lengths).
    """

    t: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise ParameterError("waypoints: at least 2 times, finite and strictly increasing")
        for name in ("x", "y"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != t.shape or not np.all(np.isfinite(values)):
                raise ParameterError(f"waypoints: {name} must be {t.size} finite numbers")
        from scipy.interpolate import CubicSpline

        kind = "not-a-knot" if t.size > 3 else "natural"
        object.__setattr__(
            self,
            "_splines",
            (
                CubicSpline(t, np.asarray(self.x, dtype=float), bc_type=kind),
                CubicSpline(t, np.asarray(self.y, dtype=float), bc_type=kind),
            ),
        )
        sx, sy = self._splines  # type: ignore[attr-defined]
        grid = np.linspace(t[0], t[-1], max(1000, 20 * t.size))
        speed = np.hypot(sx(grid, 1), sy(grid, 1))
        # the heading unwrapped on the grid, read back by interpolation of its branch
        theta = np.unwrap(np.arctan2(sy(grid, 1), sx(grid, 1)))
        # a stop: the speed (nearly) 0, or the heading flipping between two grid points
        # (the path reverses: its speed passed through 0 between them)
        jumps = np.abs(np.diff(theta))
        slowest = int(np.argmin(speed))
        if jumps.size and float(jumps.max()) > 0.5 * np.pi:
            slowest = int(np.argmax(jumps))
        if not speed[slowest] > 1e-3 * float(np.median(speed)) or jumps.max() > 0.5 * np.pi:
            raise ParameterError(
                f"waypoints: the path's speed falls to {speed[slowest]:.3g} m/s at t = "
                f"{grid[slowest]:.4g} s: a unicycle reference needs a speed > 0 all along "
                "(no stops, no reversing or turning on the spot)"
            )
        object.__setattr__(self, "_heading", (grid, theta))

    @classmethod
    def from_points(cls, t: Sequence[float], x: Sequence[float], y: Sequence[float]) -> Waypoints:
        """Waypoints at the times ``t`` [s], positions ``x``, ``y`` [m]."""
        return cls(tuple(map(float, t)), tuple(map(float, x)), tuple(map(float, y)))

    @classmethod
    def from_path(
        cls, x: Sequence[float], y: Sequence[float], speed: float, start: float = 0.0
    ) -> Waypoints:
        """Waypoints ``x``, ``y`` [m] reached at ``speed`` [m/s] along their chords, from
        ``start`` [s]."""
        _positive("waypoints speed", speed)
        chords = np.hypot(np.diff(np.asarray(x, dtype=float)), np.diff(np.asarray(y, dtype=float)))
        if np.any(chords <= 0):
            raise ParameterError("waypoints: two consecutive points coincide")
        t = start + np.concatenate([[0.0], np.cumsum(chords)]) / float(speed)
        return cls.from_points(t, x, y)

    @property
    def end(self) -> float:
        """The last waypoint's time [s]."""
        return float(self.t[-1])

    def _terms(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        sx, sy = self._splines  # type: ignore[attr-defined]
        t = np.clip(t, self.t[0], self.t[-1])
        x, y = sx(t), sy(t)
        dx, dy, ddx, ddy = sx(t, 1), sy(t, 1), sx(t, 2), sy(t, 2)
        dddx, dddy = sx(t, 3), sy(t, 3)
        v2 = dx * dx + dy * dy
        v = np.sqrt(v2)
        cross = dx * ddy - dy * ddx
        omega = cross / v2
        v_dot = (dx * ddx + dy * ddy) / v
        omega_dot = (dx * dddy - dy * dddx) / v2 - 2.0 * cross * (dx * ddx + dy * ddy) / (v2 * v2)
        grid, theta = self._heading  # type: ignore[attr-defined]
        raw = np.arctan2(dy, dx)
        near = np.interp(t, grid, theta)
        th = raw + 2.0 * np.pi * np.round((near - raw) / (2.0 * np.pi))
        return x, y, th, v, omega, v_dot, omega_dot

    def sample(self, t: float) -> BaseSample:
        x, y, th, v, w, v_dot, w_dot = (float(a[0]) for a in self._terms(np.array([float(t)])))
        return BaseSample(np.array([x, y, th]), v, w, v_dot, w_dot)

    def table(self, t: np.ndarray) -> np.ndarray:
        t = _grid(t)
        return _columns(*self._terms(t), size=t.size)


@dataclasses.dataclass(frozen=True)
class ArmSinusoids:
    """``q_d = offset + amplitude sin(frequency t + phase)`` per arm joint (eta order).

    The paper's ``(sin t, cos t)`` per arm is amplitude 1, frequency 1 [rad/s],
    phase ``(0, pi/2)``.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.array(getattr(self, k), dtype=float).ravel() for k in self._fields()]
        size = arrays[0].size
        for name, arr in zip(self._fields(), arrays):
            if arr.size != size:
                raise DimensionError(
                    f"arm reference {name} has {arr.size} entries, offset has {size}"
                )
            if not np.all(np.isfinite(arr)):
                raise ParameterError(f"arm reference {name} must be finite")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @functools.cached_property
    def _rows(self) -> tuple[tuple[float, float, float, float, float, float], ...]:
        """Per joint: offset, A, A w, -A w w, w, phase (formed as numpy forms them)."""
        amp, w = self.amplitude, self.frequency
        return tuple(
            zip(
                self.offset.tolist(),
                amp.tolist(),
                (amp * w).tolist(),
                (-amp * w * w).tolist(),
                w.tolist(),
                self.phase.tolist(),
            )
        )

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("offset", "amplitude", "frequency", "phase")

    @classmethod
    def zeros(cls, n: int) -> ArmSinusoids:
        z = np.zeros(n)
        return cls(z, z, z, z)

    @property
    def size(self) -> int:
        return int(self.offset.size)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_d, dq_d, ddq_d)`` at ``t``: ``offset + A sin(w t + phase)`` and its derivatives.

        Per joint in plain floats (faster than numpy on a few entries), with the same
        operations in the same order as ``offset + A * sin(w * t + phase)``,
        ``(A * w) * cos(...)`` and ``(-A * w * w) * sin(...)`` on arrays; ``sin`` and
        ``cos`` are the C library's, which numpy's float64 ``sin``/``cos`` call on this
        platform (the same samples bit for bit; elsewhere within an ulp). The three
        arrays are views of one.
        """
        rows = self._rows
        n = len(rows)
        if not n:
            return np.empty(0), np.empty(0), np.empty(0)
        values = [0.0] * (3 * n)  # q_d, dq_d, ddq_d: one array, three views of it
        sin, cos = math.sin, math.cos
        for i, (offset, amp, amp_w, amp_ww, w, phase) in enumerate(rows):
            arg = w * t + phase
            s = sin(arg)
            values[i] = offset + amp * s
            values[n + i] = amp_w * cos(arg)
            values[2 * n + i] = amp_ww * s
        out = np.array(values)
        return out[:n], out[n : 2 * n], out[2 * n :]

    def table(self, t: np.ndarray) -> np.ndarray:
        """``(len(t), 3 n)``: per row ``q_d``, ``dq_d``, ``ddq_d`` (as :meth:`sample`)."""
        t = _grid(t)
        n = self.size
        out = np.empty((t.size, 3 * n))
        for i, (offset, amp, amp_w, amp_ww, w, phase) in enumerate(self._rows):
            arg = w * t + phase
            s = np.sin(arg)
            out[:, i] = offset + amp * s
            out[:, n + i] = amp_w * np.cos(arg)
            out[:, 2 * n + i] = amp_ww * s
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class ArmSplines:
    """Arm references from samples: the joints ``columns`` (indices into the arm joints,
    eta order) follow cubic splines through ``(t_i, values_i)`` (C2, scipy's
    :class:`~scipy.interpolate.CubicSpline`, not-a-knot ends), the others ``rest`` (a
    sinusoid or, for the IK layer's joints over ``reference.arms_file``, other splines).

    ``values``: one row per time, one column per entry of ``columns``; between ``t_0`` and
    the last time only (clamped outside).
    """

    rest: ArmSinusoids | ArmSplines
    columns: tuple[int, ...]
    t: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        values = np.asarray(self.values, dtype=float)
        if t.size < 2 or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise ParameterError("arm samples: at least 2 times, finite and strictly increasing")
        if values.shape != (t.size, len(self.columns)) or not np.all(np.isfinite(values)):
            raise ParameterError(
                f"arm samples: expected {t.size} rows of {len(self.columns)} finite numbers"
            )
        if any(not 0 <= k < self.rest.size for k in self.columns):
            raise DimensionError(f"arm samples: a column outside the {self.rest.size} joints")
        from scipy.interpolate import CubicSpline

        kind = "not-a-knot" if t.size > 3 else "natural"
        object.__setattr__(self, "_spline", CubicSpline(t, values, axis=0, bc_type=kind))

    @property
    def size(self) -> int:
        return self.rest.size

    @property
    def end(self) -> float:
        """The last sample's time [s]."""
        return float(self.t[-1])

    def _override(self, t: np.ndarray, out: np.ndarray) -> np.ndarray:
        spline = self._spline  # type: ignore[attr-defined]
        t = np.clip(t, self.t[0], self.t[-1])
        n, cols = self.size, list(self.columns)
        for order in range(3):
            out[:, [order * n + k for k in cols]] = spline(t, order)
        return out

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q_d, dq_d, ddq_d)`` at ``t`` (views of one array, as :class:`ArmSinusoids`)."""
        q, dq, ddq = self.rest.sample(t)
        row = self._override(np.array([float(t)]), np.concatenate([q, dq, ddq])[None, :])[0]
        n = self.size
        return row[:n], row[n : 2 * n], row[2 * n :]

    def table(self, t: np.ndarray) -> np.ndarray:
        """``(len(t), 3 n)``: per row ``q_d``, ``dq_d``, ``ddq_d``."""
        t = _grid(t)
        return self._override(t, self.rest.table(t))


@dataclasses.dataclass(frozen=True)
class Reference(_Sampled):
    """Platform cart plus arm joint references (eta order)."""

    base: BaseReference
    arms: ArmSinusoids | ArmSplines

    def sample(self, t: float) -> ReferenceSample:
        q_d, dq_d, ddq_d = self.arms.sample(t)
        return ReferenceSample(t, self.base.sample(t), q_d, dq_d, ddq_d)

    @property
    def width(self) -> int:
        """Entries of a :meth:`table` row: :data:`BASE_COLUMNS` and 3 per arm joint."""
        return reference_width(self.arms.size)

    def table(self, t: np.ndarray) -> np.ndarray:
        """The reference on the grid ``t``: ``(len(t), width)``, one row per time.

        Row layout: :data:`BASE_COLUMNS` (pose, v, omega, v_dot, omega_dot), then
        ``q_d``, ``dq_d``, ``ddq_d`` (eta order). The same numbers as :meth:`sample`
        (see the module docstring); a subclass that defines ``sample`` only is sampled
        instant by instant (:meth:`sampled_table`).
        """
        t = _grid(t)
        return np.hstack([self.base.table(t), self.arms.table(t)])

    def sample_row(self, sample: ReferenceSample) -> np.ndarray:
        """``sample`` as one :meth:`table` row (:func:`sample_row`)."""
        return sample_row(sample)

    def check_robot(self, n_arm_joints: int, robot_name: str = "robot") -> None:
        if self.arms.size != n_arm_joints:
            raise DimensionError(
                f"arm reference has {self.arms.size} joints, {robot_name} has {n_arm_joints}"
            )

    @staticmethod
    def from_parts(
        base: BaseReference, arm_params: Sequence[Sequence[float]] | None, n: int
    ) -> Reference:
        """``arm_params``: rows (offset, amplitude, frequency, phase) per arm joint."""
        if not arm_params:
            return Reference(base, ArmSinusoids.zeros(n))
        table = np.array(arm_params, dtype=float).reshape(-1, 4)
        return Reference(base, ArmSinusoids(*table.T))


def ramp_warp(t: float, ramp: float) -> tuple[float, float, float]:
    """The time warp of :class:`Ramped`: ``(phi(t), phi'(t), phi''(t))`` with ``phi'`` the
    smoothstep ``3 u^2 - 2 u^3`` of ``u = t / ramp`` (0 at rest, 1 from ``ramp`` on, its
    slope continuous), ``phi = ramp (u^3 - u^4 / 2)`` and, after the ramp, ``t - ramp / 2``.

    ``t`` [s] the time; ``ramp`` [s] > 0 the ramp's length.
    """
    if t >= ramp:
        return t - 0.5 * ramp, 1.0, 0.0
    u = max(t, 0.0) / ramp
    return ramp * (u**3 - 0.5 * u**4), u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u) / ramp


@dataclasses.dataclass(frozen=True)
class Ramped(Reference):
    """A reference brought up from rest (``[reference] ramp``): the path of ``base`` and
    ``arms`` followed at the warped time ``phi(t)`` of :func:`ramp_warp`, so its velocities
    start at 0 and its accelerations stay finite: ``v(t) = phi' v(phi)``, ``v_dot(t) =
    phi'' v(phi) + phi'^2 v_dot(phi)`` (likewise omega and the arms' rates). After
    ``ramp`` seconds it is the reference ``ramp / 2`` seconds late.
    """

    ramp: float = 1.0

    def __post_init__(self) -> None:
        _positive("reference ramp", self.ramp)

    def sample(self, t: float) -> ReferenceSample:
        s, r, rd = ramp_warp(float(t), self.ramp)
        q_d, dq_d, ddq_d = self.arms.sample(s)
        b = self.base.sample(s)
        base = BaseSample(
            b.pose,
            r * b.v,
            r * b.omega,
            rd * b.v + r * r * b.v_dot,
            rd * b.omega + r * r * b.omega_dot,
        )
        return ReferenceSample(t, base, q_d, r * dq_d, rd * dq_d + r * r * ddq_d)

    def table(self, t: np.ndarray) -> np.ndarray:
        """:meth:`sample` at each time of ``t`` (one row each)."""
        return self.sampled_table(t)
