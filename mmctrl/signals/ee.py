"""End-effector references: what a frame of the robot should do in Cartesian space.

This module holds the contract between the end-effector references (built from a
scenario's ``[reference.ee.NAME]`` tables) and their consumers (the ``qp`` controller, the
IK layer that turns them into joint references for the joint-space controllers, the
metrics, figures and replays). A reference is a function of time alone: a path given
``relative_to = "base"`` moves with the platform's *reference* cart (known before the run),
never with the measured base, so it can be evaluated (and tabulated) before a run starts.

Units: m, rad, s; every vector in the world frame.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from ..errors import ParameterError
from .reference import BaseReference, ramp_warp

__all__ = [
    "ORIENTATIONS",
    "RELATIVE_TO",
    "CirclePath",
    "EEPath",
    "EETarget",
    "EETask",
    "LinePath",
    "PathTask",
    "WaypointPath",
    "circle_basis",
]


@dataclasses.dataclass(frozen=True)
class EETarget:
    """One end-effector reference at one instant, in the world frame.

    ``rotation`` is ``None`` when the task's orientation is free (position only);
    ``angular_velocity`` and ``angular_acceleration`` are then zeros and unused.
    """

    position: np.ndarray  # (3,) [m]
    velocity: np.ndarray  # (3,) [m/s]
    acceleration: np.ndarray  # (3,) [m/s^2]
    rotation: np.ndarray | None  # (3, 3) world-from-frame rotation, or None (free)
    angular_velocity: np.ndarray  # (3,) [rad/s]
    angular_acceleration: np.ndarray  # (3,) [rad/s^2]


class EETask(Protocol):
    """An end-effector task: a frame of the robot and its reference.

    ``name``: the scenario's task name (``[reference.ee.NAME]``). ``frame``: a frame of the
    robot's Pinocchio model. ``joints``: the names of the joints the task may move (the
    frame's chain minus joints that have a joint reference of their own). ``settle`` [s]:
    the time before the task's errors count in the metrics.
    """

    # read-only members, so that frozen dataclasses implement the protocol
    @property
    def name(self) -> str: ...
    @property
    def frame(self) -> str: ...
    @property
    def joints(self) -> tuple[str, ...]: ...
    @property
    def settle(self) -> float: ...

    def target(self, t: float) -> EETarget:
        """The reference at time ``t`` [s]."""
        ...

    def positions(self, t: np.ndarray) -> np.ndarray:
        """The reference positions at the times ``t`` (shape (k,)): shape (k, 3)."""
        ...

    def targets(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """The references at the times ``t`` (shape (k,)), as arrays over ``t``: position,
        velocity, acceleration (k, 3), rotation (k, 3, 3; identities when free), angular
        velocity and acceleration (k, 3); row i is :meth:`target` at ``t[i]``."""
        ...


# --------------------------------------------------------------------- the paths
#: ``(p, dp, ddp)``: positions [m] and their first and second time derivatives, (k, 3) each
Derivatives = tuple[np.ndarray, np.ndarray, np.ndarray]


def _unit(vector: np.ndarray, what: str) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    if not math.isfinite(norm) or norm < 1e-9:
        raise ParameterError(f"{what} must be a non-zero finite vector, got {vector.tolist()}")
    return vector / norm


def _vec3(values: Sequence[float], what: str) -> np.ndarray:
    out = np.asarray(values, dtype=float).ravel()
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise ParameterError(f"{what} must be 3 finite numbers, got {list(values)}")
    out.setflags(write=False)
    return out


def circle_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The in-plane unit vectors ``(u, w)`` of a circle of unit normal ``normal``: ``u``
    is the direction of ``+z`` projected onto the plane (of ``+x`` when the normal is
    within 1e-6 of vertical), ``w = normal x u``; the circle starts at ``center + R u``
    and runs counter-clockwise about ``normal``."""
    up = np.array([0.0, 0.0, 1.0])
    if abs(float(normal @ up)) > 1.0 - 1e-6:
        up = np.array([1.0, 0.0, 0.0])
    u = up - float(up @ normal) * normal
    u /= float(np.linalg.norm(u))
    return u, np.cross(normal, u)


@dataclasses.dataclass(frozen=True, eq=False)
class CirclePath:
    """``p(s) = c + R (cos(w s) u + sin(w s) v)``, ``w = speed / R`` [rad/s]
    (:func:`circle_basis` gives ``u``, ``v``): a circle at constant ``speed`` [m/s]."""

    center: tuple[float, float, float]
    radius: float
    speed: float
    normal: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("radius", "speed"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"circle {name} must be a finite number > 0, got {value}")
        basis = circle_basis(_unit(_vec3(self.normal, "circle normal"), "circle normal"))
        object.__setattr__(self, "_basis", basis)

    def derivatives(self, s: np.ndarray) -> Derivatives:
        """``(p, dp, ddp)`` at the times ``s`` [s]."""
        u, v = self._basis  # type: ignore[attr-defined]
        w = self.speed / self.radius
        c, sn = np.cos(w * s)[:, None], np.sin(w * s)[:, None]
        radius = self.radius
        p = np.asarray(self.center, dtype=float) + radius * (c * u + sn * v)
        dp = radius * w * (-sn * u + c * v)
        ddp = -radius * w * w * (c * u + sn * v)
        return p, dp, ddp


@dataclasses.dataclass(frozen=True, eq=False)
class LinePath:
    """From ``start`` to ``end`` at ``speed`` [m/s], then holding ``end`` (the velocity
    drops to zero on arrival: the one instant where the path is not differentiable)."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    speed: float

    def __post_init__(self) -> None:
        a, b = _vec3(self.start, "line start"), _vec3(self.end, "line end")
        if not math.isfinite(float(self.speed)) or self.speed <= 0:
            raise ParameterError(f"line speed must be a finite number > 0, got {self.speed}")
        length = float(np.linalg.norm(b - a))
        if length < 1e-9:
            raise ParameterError("line start and end coincide")
        object.__setattr__(self, "_geometry", (a, (b - a) / length, length))

    def derivatives(self, s: np.ndarray) -> Derivatives:
        """``(p, dp, ddp)`` at the times ``s`` [s]."""
        a, direction, length = self._geometry  # type: ignore[attr-defined]
        run = np.clip(self.speed * s, 0.0, length)
        moving = ((s >= 0.0) & (self.speed * s < length))[:, None]
        p = a + run[:, None] * direction
        dp = np.where(moving, self.speed * direction, 0.0)
        return p, dp, np.zeros_like(p)


@dataclasses.dataclass(frozen=True, eq=False)
class WaypointPath:
    """Cubic splines through ``(t_i, x_i, y_i, z_i)`` (scipy's
    :class:`~scipy.interpolate.CubicSpline`, not-a-knot ends, natural for 2 or 3 points),
    holding the first point before ``t_0`` and the last after ``t_N`` (velocity and
    acceleration zero there)."""

    points: tuple[tuple[float, float, float, float], ...]

    def __post_init__(self) -> None:
        table = np.asarray(self.points, dtype=float)
        if table.ndim != 2 or table.shape[1] != 4 or table.shape[0] < 2:
            raise ParameterError("end-effector waypoints: at least 2 rows of [t, x, y, z]")
        if not np.all(np.isfinite(table)):
            raise ParameterError("end-effector waypoints: every number must be finite")
        if not np.all(np.diff(table[:, 0]) > 0):
            raise ParameterError("end-effector waypoints: the times must strictly increase")
        from scipy.interpolate import CubicSpline

        kind = "not-a-knot" if table.shape[0] > 3 else "natural"
        spline = CubicSpline(table[:, 0], table[:, 1:], axis=0, bc_type=kind)
        object.__setattr__(self, "_spline", (spline, float(table[0, 0]), float(table[-1, 0])))

    @property
    def end(self) -> float:
        """The last point's time [s]."""
        return float(self.points[-1][0])

    def derivatives(self, s: np.ndarray) -> Derivatives:
        """``(p, dp, ddp)`` at the times ``s`` [s]."""
        spline, first, last = self._spline  # type: ignore[attr-defined]
        inside = ((s >= first) & (s <= last))[:, None]
        clipped = np.clip(s, first, last)
        p = spline(clipped)
        return (
            p,
            np.where(inside, spline(clipped, 1), 0.0),
            np.where(inside, spline(clipped, 2), 0.0),
        )


EEPath = CirclePath | LinePath | WaypointPath

#: ``relative_to``: the frame a path's coordinates are given in
RELATIVE_TO = ("world", "base")
#: ``orientation``: held (the frame's orientation at the start) or free (position only)
ORIENTATIONS = ("hold", "free")


def _rz(th: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations about z by the angles ``th``."""
    c, s = np.cos(th), np.sin(th)
    out = np.zeros((th.size, 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = 1.0
    return out


def _warp(t: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`~mmctrl.signals.reference.ramp_warp` on a grid: ``(phi, phi', phi'')``."""
    if ramp <= 0.0:
        return t, np.ones_like(t), np.zeros_like(t)
    rows = np.array([ramp_warp(float(x), ramp) for x in t.tolist()]).reshape(-1, 3)
    return rows[:, 0], rows[:, 1], rows[:, 2]


@dataclasses.dataclass(frozen=True, eq=False)
class PathTask:
    """An :class:`EETask` whose frame follows ``path``, in the world or in the frame of
    the platform's reference cart (``relative_to = "base"``: the cart's pose
    ``(x_r, y_r, th_r)`` of ``base``, the frame of the robot's planar root joint placed by
    ``root`` (its placement in the world, ``(R, p)``) at that pose).

    With the cart frame's origin ``c(s)``, rotation ``R_z(th_r)`` and the path ``p(s)`` in
    it, the world position is ``M_p + M_R (c + R_z p)``; its rates, exactly:
    ``v = M_R (c' + R_z (p' + W p))``, ``a = M_R (c'' + R_z (p'' + 2 W p' + W' p + W W p))``
    with ``W = [omega_r e_z]_x``, ``c' = v_r (cos th_r, sin th_r, 0)``,
    ``c'' = v_dot_r (cos, sin, 0) + v_r omega_r (-sin, cos, 0)``. ``rotation`` (held
    orientation, or None: free) is world-from-frame for ``"world"`` and
    cart-from-frame for ``"base"`` (then the world rotation turns with the cart:
    angular velocity ``M_R omega_r e_z``). ``ramp`` [s] > 0 (``[reference] ramp``): the
    whole reference runs on the warped time ``phi(t)`` of
    :func:`~mmctrl.signals.reference.ramp_warp`, as the joint references do.
    """

    name: str
    frame: str
    joints: tuple[str, ...]
    settle: float
    path: EEPath
    relative_to: str = "world"
    base: BaseReference | None = None
    root: tuple[np.ndarray, np.ndarray] = dataclasses.field(
        default_factory=lambda: (np.eye(3), np.zeros(3))
    )
    rotation: np.ndarray | None = None
    ramp: float = 0.0

    def __post_init__(self) -> None:
        if self.relative_to not in RELATIVE_TO:
            raise ParameterError(
                f"relative_to must be one of {', '.join(RELATIVE_TO)}, got {self.relative_to!r}"
            )
        if self.relative_to == "base" and self.base is None:
            raise ParameterError("a path relative to the base needs the base reference")
        if not math.isfinite(float(self.settle)) or self.settle < 0:
            raise ParameterError(f"settle must be a finite number >= 0, got {self.settle}")

    def unwarped(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """At the (unwarped) times ``s`` (k,): world position, velocity, acceleration
        (k, 3), rotation (k, 3, 3) (identity rows when free), angular velocity and
        acceleration (k, 3)."""
        s = np.asarray(s, dtype=float).ravel()
        p, dp, ddp = self.path.derivatives(s)
        k = s.size
        zeros = np.zeros((k, 3))
        held = np.eye(3) if self.rotation is None else np.asarray(self.rotation, dtype=float)
        if self.relative_to == "world":
            return p, dp, ddp, np.broadcast_to(held, (k, 3, 3)).copy(), zeros, zeros.copy()
        assert self.base is not None
        cart = self.base.table(s)
        th, v, w, v_dot, w_dot = (cart[:, i] for i in (2, 3, 4, 5, 6))
        cos, sin = np.cos(th), np.sin(th)
        c = np.column_stack([cart[:, 0], cart[:, 1], np.zeros(k)])
        dc = np.column_stack([v * cos, v * sin, np.zeros(k)])
        ddc = np.column_stack([v_dot * cos - v * w * sin, v_dot * sin + v * w * cos, np.zeros(k)])

        def spin(rate: np.ndarray, x: np.ndarray) -> np.ndarray:  # [rate e_z] x  x
            return np.column_stack([-rate * x[:, 1], rate * x[:, 0], np.zeros(k)])

        d = dp + spin(w, p)
        dd = ddp + 2.0 * spin(w, dp) + spin(w_dot, p) + spin(w, spin(w, p))
        rz = _rz(th)
        m_r, m_p = (np.asarray(a, dtype=float) for a in self.root)
        turn = lambda x: np.einsum("kij,kj->ki", rz, x)  # noqa: E731
        position = m_p + (c + turn(p)) @ m_r.T
        velocity = (dc + turn(d)) @ m_r.T
        acceleration = (ddc + turn(dd)) @ m_r.T
        rotation = np.einsum("ij,kjl,lm->kim", m_r, rz, held)
        axis = m_r[:, 2]
        return (
            position,
            velocity,
            acceleration,
            rotation,
            w[:, None] * axis,
            w_dot[:, None] * axis,
        )

    def _world(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        s, r, rd = _warp(np.asarray(t, dtype=float).ravel(), float(self.ramp))
        p, v, a, rot, w, wd = self.unwarped(s)
        r, rd = r[:, None], rd[:, None]
        return p, r * v, rd * v + r * r * a, rot, r * w, rd * w + r * r * wd

    def target(self, t: float) -> EETarget:
        """The reference at time ``t`` [s]."""
        p, v, a, rot, w, wd = (x[0] for x in self._world(np.array([float(t)])))
        return EETarget(p, v, a, None if self.rotation is None else rot, w, wd)

    def positions(self, t: np.ndarray) -> np.ndarray:
        """The reference positions at the times ``t`` (shape (k,)): shape (k, 3)."""
        return self._world(t)[0]

    def targets(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """The references at the times ``t`` (shape (k,)), as arrays over ``t``: position,
        velocity, acceleration (k, 3), rotation (k, 3, 3; identities when free), angular
        velocity and acceleration (k, 3); row i is :meth:`target` at ``t[i]``."""
        return self._world(t)

    def rotations(self, t: np.ndarray) -> np.ndarray:
        """The held orientations at the times ``t``: (k, 3, 3) (identities when free)."""
        return self._world(t)[3]
