"""Reference trajectories: a unicycle cart for the platform, sinusoids for the arms.

The reference cart obeys the unicycle kinematics exactly
(``xdot_r = v_r cos th_r``, ``ydot_r = v_r sin th_r``, ``thdot_r = omega_r``), so a
perfect tracker has zero error. Units: m, rad, s.
"""

from __future__ import annotations

import abc
import dataclasses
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


@dataclasses.dataclass(frozen=True)
class BaseSample:
    """The reference cart at one instant."""

    pose: np.ndarray  # (3,) x_r, y_r, th_r [m, m, rad]
    v: float  # [m/s]
    omega: float  # [rad/s]
    v_dot: float  # [m/s^2]
    omega_dot: float  # [rad/s^2]


@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    """Everything a tracking controller needs from the reference at time t."""

    t: float
    base: BaseSample
    q_d: np.ndarray  # (n_arm,) desired arm joint positions, eta order
    dq_d: np.ndarray  # (n_arm,)
    ddq_d: np.ndarray  # (n_arm,)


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
        x = self.center[0] + self.radius * math.sin(th)
        y = self.center[1] - self.radius * math.cos(th)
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
        arg = self.frequency * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        w = self.frequency
        return (
            self.offset + self.amplitude * s,
            self.amplitude * w * c,
            -self.amplitude * w * w * s,
        )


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
