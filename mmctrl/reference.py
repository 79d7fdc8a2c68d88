"""Reference trajectories: a unicycle cart for the platform, sinusoids for the arms.

The reference cart obeys the unicycle kinematics exactly
(``xdot_r = v_r cos th_r``, ``ydot_r = v_r sin th_r``, ``thdot_r = omega_r``), so a
perfect tracker has zero error. Units: m, rad, s.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from collections.abc import Sequence

import numpy as np

from .errors import DimensionError, ParameterError

__all__ = [
    "ArmSinusoids",
    "BaseReference",
    "BaseSample",
    "Circle",
    "Lemniscate",
    "Line",
    "Reference",
    "ReferenceSample",
]


# The samples are frozen dataclasses built once per control tick. Their ``__init__`` is
# written out (``init=False``) and stores into the instance ``__dict__`` directly: the
# generated one calls ``object.__setattr__`` once per field, about twice as slow. Fields,
# repr, equality, hashing, ``dataclasses.replace`` and the frozen ``__setattr__`` are the
# dataclass's own.
@dataclasses.dataclass(frozen=True, init=False)
class BaseSample:
    """The reference cart at one instant."""

    pose: np.ndarray  # (3,) x_r, y_r, th_r [m, m, rad]
    v: float  # [m/s]
    omega: float  # [rad/s]
    v_dot: float  # [m/s^2]
    omega_dot: float  # [rad/s^2]

    def __init__(
        self, pose: np.ndarray, v: float, omega: float, v_dot: float, omega_dot: float
    ) -> None:
        d = self.__dict__
        d["pose"] = pose
        d["v"] = v
        d["omega"] = omega
        d["v_dot"] = v_dot
        d["omega_dot"] = omega_dot


@dataclasses.dataclass(frozen=True, init=False)
class ReferenceSample:
    """Everything a tracking controller needs from the reference at time t."""

    t: float
    base: BaseSample
    q_d: np.ndarray  # (n_arm,) desired arm joint positions, eta order
    dq_d: np.ndarray  # (n_arm,)
    ddq_d: np.ndarray  # (n_arm,)

    def __init__(
        self, t: float, base: BaseSample, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray
    ) -> None:
        d = self.__dict__
        d["t"] = t
        d["base"] = base
        d["q_d"] = q_d
        d["dq_d"] = dq_d
        d["ddq_d"] = ddq_d


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a finite number > 0, got {value}")
    return value


class BaseReference(abc.ABC):
    """A unicycle reference for the platform."""

    @abc.abstractmethod
    def sample(self, t: float) -> BaseSample: ...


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

    def sample(self, t: float) -> BaseSample:
        a, w = self.size, 2.0 * math.pi / self.period
        u = w * t
        su, cu = math.sin(u), math.cos(u)
        c2, s2 = math.cos(2 * u), math.sin(2 * u)
        x, y = self.center[0] + a * su, self.center[1] + 0.5 * a * s2
        dx, dy = a * w * cu, a * w * c2
        ddx, ddy = -a * w * w * su, -2.0 * a * w * w * s2
        dddx, dddy = -a * w**3 * cu, -4.0 * a * w**3 * c2
        v2 = dx * dx + dy * dy
        v = math.sqrt(v2)
        cross = dx * ddy - dy * ddx
        omega = cross / v2
        v_dot = (dx * ddx + dy * ddy) / v
        d_cross = dx * dddy - dy * dddx
        omega_dot = (d_cross * v2 - cross * 2.0 * (dx * ddx + dy * ddy)) / (v2 * v2)
        th = math.atan2(dy, dx)  # in (-pi, pi]; the tracking error e3 is wrapped anyway
        return BaseSample(np.array([x, y, th]), v, omega, v_dot, omega_dot)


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


@dataclasses.dataclass(frozen=True)
class Reference:
    """Platform cart plus arm joint references (eta order)."""

    base: BaseReference
    arms: ArmSinusoids

    def sample(self, t: float) -> ReferenceSample:
        q_d, dq_d, ddq_d = self.arms.sample(t)
        return ReferenceSample(t, self.base.sample(t), q_d, dq_d, ddq_d)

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
