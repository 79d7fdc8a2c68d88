r"""Whole-body QP control on the nominal reduced model, every limit inside the law.

Every tick solves one quadratic program (docs/controllers.md, "QP"): decision variables
``x = (etadot, tau)`` (``2 n``), the reduced accelerations and the torques.

* **Equality**: the nominal reduced dynamics ``Mbar etadot + Cbar eta + Gbar = Bbar tau``
  (:func:`dynamics_equality`; docs/model.md section 2).
* **Tasks** (weighted least squares, :func:`least_squares`):

  - the platform's ``etadot_{v, omega} = Vdot_cd + K4 e_s`` (the kinematic law's
    command, as CTC), weight ``w_base``;
  - each arm joint's ``etadot_j = Vdot_cd + K4 e_s`` (eq. 10's command: a PD towards the
    joint reference), weight ``w_arm``, or ``w_posture`` for a joint an end-effector task
    moves (the joint reference, e.g. the IK layer's, is then its posture);
  - each end-effector task (:class:`~mmctrl.signals.ee.EETask`, :func:`frame_task`):
    ``J a + Jdot v = a_d + Kd_ee (v_d - v) + Kp_ee (p_d - p)``, with a rotation also
    ``alpha = alpha_d + Kd_ee (w_d - w) + Kp_ee log(R_d R^T)`` (world frame), weights
    ``w_ee`` and ``w_ee_rot``; the coordinates the task may not move enter with their own
    task accelerations on the right-hand side (so a hand task never steers the base);
  - regularisers ``w_acc |etadot|^2 + w_tau |tau|^2``.

* **Inequalities** (each can be turned off, ``constraints``), in rows ``l <= C x <= u``:

  - ``effort``: ``|tau_j| <= E_j`` (the actuators' nominal limits, ``effort_limit``,
    as :mod:`~mmctrl.controllers.saturation` reads them); never relaxed, so the command
    is what the actuator applies;
  - ``traction``: each driving wheel ``|tau_w| <= mu N_w r`` with ``N_w`` the wheel's
    static share of the weight at the current configuration (:func:`traction_bounds`,
    equal contact springs as the MuJoCo plant, :mod:`mmctrl.model.supports`);
  - ``speed``: every actuated joint's speed one period ahead within
    ``speed_fraction * V_j`` (:func:`speed_bounds`; ``velocity_limit``);
  - ``range``: each arm joint's position bound as an acceleration bound that keeps the
    joint able to stop inside its range at the braking acceleration ``brake_fraction``
    of what its actuator gives (:func:`range_bounds`);
  - ``zmp``: the zero-moment point of the ground reaction, from the centroidal
    momentum rate ``hdot = A_g S etadot + Adot_g v`` (exactly linear in ``etadot`` at the
    state, flat ground), inside the support polygon by ``zmp_margin``
    (:func:`zmp_rows`).

* **Relaxation**: a tick whose QP has no solution (proxsuite not ``SOLVED``) is solved
  again with slack variables on the constraint groups of :data:`RELAXATION_ORDER`, the
  lowest priority first (traction, then speed, then range, then zmp), one more group each
  time, each slack penalised by ``slack_weight |s|^2``; the effort limits are never
  relaxed. The signal ``qp_relaxed`` is the number of relaxed groups (0 on a normal tick);
  the metrics count the ticks (``qp_relaxed_ticks``, :mod:`mmctrl.sim.metrics`). The
  signal ``qp_active`` holds, as bits in :data:`CONSTRAINTS`' order, the groups with a row
  at its bound at the tick's solution (:func:`active_groups`): the metrics' fraction of
  the time each group held the law back (``qp_bound_time``), which a run's status names. A QP
  that fails with every group relaxed raises :class:`QPSolveError`.

Solver: proxsuite's dense ProxQP (``proxsuite.proxqp.dense.QP``), one per relaxation level,
built (``init``, preconditioner included) on the first tick that needs it, then updated
(``update``, the preconditioner kept) and warm-started from its previous primal and dual
solution (``InitialGuess.WARM_START``) every tick after. Settings: ``eps_abs`` (1e-7),
``eps_rel = 0``, ``max_iter`` (1000); a status other than ``PROXQP_SOLVED`` (maximum
iterations, primal or dual infeasibility) is an infeasible QP.

Units: SI (m, rad, s, N, N m).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin

from .._ranges import Range
from ..errors import MmctrlError, ParameterError, shown
from ..kernels.layout import Layout
from ..kernels.ticks import common as tick
from ..kernels.ticks import qp as qp_tick
from ..model.dynamics import ReducedDynamics
from ..model.supports import ground_points, load_map, support_polygon
from ..signals.ee import EETarget, EETask
from ..signals.reference import ReferenceSample
from ._params import flag, gain, integer, nested, number
from .base import Measurement
from .kinematic import KinematicOutput
from .saturation import coerce_limits, effort_vector, reachable
from .tracking import TrackingController, TrackingParams, Vec, is_case_a

__all__ = [
    "CONSTRAINTS",
    "EE_CHUNK",
    "SCREEN_EPS",
    "QP",
    "QPParams",
    "QPProblem",
    "QPSolveError",
    "RELAXATION_ORDER",
    "active_groups",
    "dynamics_equality",
    "frame_task",
    "least_squares",
    "range_bounds",
    "speed_bounds",
    "traction_bounds",
    "zmp_rows",
]

#: the inequality groups, in the order of their rows
CONSTRAINTS = ("effort", "traction", "speed", "range", "zmp")
#: the groups an infeasible tick relaxes, lowest priority first (effort: never)
RELAXATION_ORDER = ("traction", "speed", "range", "zmp")
#: the control instants an end-effector task's references are evaluated for at once
EE_CHUNK = 256
#: proxsuite's absolute tolerance on the tick paths' first try: enough to find the active
#: set, whose KKT point (exact to rounding) is then checked (QP._solve_tick)
SCREEN_EPS = 1e-4

_LARGE = math.inf

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_frame_jacobian = pin.getFrameJacobian
_frame_acceleration = pin.getFrameClassicalAcceleration
_frame_velocity = pin.getFrameVelocity
_crba = pin.crba
_nle = pin.nonLinearEffects
_centroidal = pin.computeCentroidalMapTimeVariation
_com = pin.centerOfMass


class QPSolveError(MmctrlError, RuntimeError):
    """The QP had no solution even with every relaxable constraint relaxed."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class QPParams(TrackingParams):
    """The QP's task weights, gains, limits and solver settings (module docstring).

    ``K4`` [1/s]: velocity-error gain of the joint-space task accelerations ``Vdot_cd +
    K4 e_s`` (None: 20 with arms, 10 without, as CTC). Weights (dimensionless, on squared
    accelerations): ``w_base``, ``w_arm``, ``w_posture``, ``w_ee``, ``w_ee_rot``, ``w_acc``;
    ``w_tau`` on squared torques. ``Kp_ee`` [1/s^2], ``Kd_ee`` [1/s]: the end-effector
    PD. ``mu``: the wheel-ground friction coefficient of the traction bound. ``zmp_margin``
    [m]: how far inside the support polygon the ZMP stays. ``brake_fraction``: the share of
    a joint's actuator acceleration the range bound counts on for braking;
    ``speed_fraction``: the share of the velocity limit used. ``slack_weight``: the
    penalty of a relaxed constraint's slack. ``effort_limit`` [N m or N],
    ``velocity_limit`` [rad/s or m/s]: per actuator (``robot.tau_names``), None or inf
    unlimited (a scenario fills both from its actuators); ``supports``: the declared
    ``[robot] supports`` points ``[[x, y], ...]`` [m] (None: the robot's own, as the
    MuJoCo plant); ``period`` [s]: the control period assumed on the first tick (later
    ticks use the measured one). ``constraints``: the inequality groups in force (a
    subset of :data:`CONSTRAINTS`; all by default). ``eps_abs``: proxsuite's absolute
    tolerance; ``max_iter``: its iteration limit (reaching it counts as infeasible).
    """

    K4: float | tuple[float, ...] | None = gain(None, optional=True, tunable=(1.0, 200.0, "log"))
    w_base: float = number(10.0, tunable=(0.1, 1000.0, "log"))
    w_arm: float = number(1.0, tunable=(0.01, 100.0, "log"))
    w_posture: float = number(0.01)
    w_ee: float = number(100.0, tunable=(1.0, 10000.0, "log"))
    w_ee_rot: float = number(10.0)
    w_acc: float = number(1e-4)
    w_tau: float = number(1e-6)
    Kp_ee: float = number(100.0, tunable=(1.0, 2000.0, "log"))
    Kd_ee: float = number(20.0, tunable=(1.0, 200.0, "log"))
    mu: float = number(1.0)
    zmp_margin: float = number(0.01, strict=False)
    brake_fraction: float = number(0.5, high=1.0)
    speed_fraction: float = number(0.98, high=1.0)
    slack_weight: float = number(100.0)
    effort_limit: tuple[float | None, ...] | None = nested(None)
    velocity_limit: tuple[float | None, ...] | None = nested(None)
    supports: tuple[tuple[float, float], ...] | None = nested(None)
    period: float = number(1e-3, high=1.0)
    constraints: tuple[str, ...] = nested(CONSTRAINTS)
    eps_abs: float = number(1e-7, high=1.0)
    max_iter: int = integer(1000, low=10, high=1_000_000)
    warm_start: bool = flag(True)

    def _coerce_effort_limit(self, value: Any) -> tuple[float | None, ...] | None:
        return coerce_limits(type(self).__name__, "effort_limit", value)

    def _coerce_velocity_limit(self, value: Any) -> tuple[float | None, ...] | None:
        return coerce_limits(type(self).__name__, "velocity_limit", value)

    def _coerce_supports(self, value: Any) -> tuple[tuple[float, float], ...] | None:
        if value is None:
            return None
        where = f"{type(self).__name__}.supports"
        rng = Range(-100.0, 100.0)
        bad = ParameterError(f"{where} must be a list of [x, y] points [m], got {shown(value)}")
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
            raise bad
        out = []
        for point in value:
            if isinstance(point, (str, bytes)) or not isinstance(point, Sequence):
                raise bad
            if len(point) != 2:
                raise bad
            xy = []
            for v in point:
                problem = rng.problem(v)
                if problem is not None:
                    raise ParameterError(f"{where} entry {problem}")
                xy.append(float(v))
            out.append((xy[0], xy[1]))
        return tuple(out) or None

    def _coerce_constraints(self, value: Any) -> tuple[str, ...]:
        where = f"{type(self).__name__}.constraints"
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise ParameterError(f"{where} must be a list of {', '.join(CONSTRAINTS)}")
        for item in value:
            if item not in CONSTRAINTS:
                raise ParameterError(
                    f"{where}: unknown constraint {shown(item)}; known: {', '.join(CONSTRAINTS)}"
                )
        return tuple(c for c in CONSTRAINTS if c in value)

    def robot_defaults(self, nominal: ReducedDynamics) -> dict[str, Any]:
        return {**super().robot_defaults(nominal), "K4": 20.0 if is_case_a(nominal) else 10.0}


# ----------------------------------------------------------------- the QP's pieces
def dynamics_equality(
    Mbar: np.ndarray, Bbar: np.ndarray, bias: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` with ``A x = b`` the reduced dynamics ``Mbar etadot - Bbar tau = -(Cbar eta +
    Gbar)`` for ``x = (etadot, tau)``. ``Mbar``, ``Bbar`` (n, n); ``bias`` (n,): ``Cbar eta +
    Gbar``."""
    return np.hstack([Mbar, -Bbar]), -np.asarray(bias, dtype=float)


def least_squares(
    rows: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray | float]], size: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(H, g)`` of ``sum_k |W_k^(1/2) (J_k x - r_k)|^2 / 2 = x^T H x / 2 + g^T x + const``.

    ``rows``: ``(J_k (m, size), r_k (m,), w_k)`` each, ``w_k`` a weight per row or one for
    all; ``size``: the length of ``x``."""
    H = np.zeros((size, size))
    g = np.zeros(size)
    for J, r, w in rows:
        weight = np.asarray(w, dtype=float)
        WJ = (weight[:, None] if weight.ndim else weight) * J
        H += J.T @ WJ
        g -= WJ.T @ r
    return H, g


def speed_bounds(speed: np.ndarray, limit: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration bounds ``(lo, hi)`` that keep ``|speed + a dt| <= limit`` one period
    ``dt`` [s] ahead. ``speed``, ``limit`` (k,) [rad/s or m/s] (``inf``: no bound)."""
    return (-limit - speed) / dt, (limit - speed) / dt


def _stop_bound(gap: np.ndarray, speed: np.ndarray, dt: float, brake: np.ndarray) -> np.ndarray:
    """The largest acceleration towards a bound ``gap`` away (>= 0 inside) after which the
    joint, braking at ``brake``, still stops before it; ``speed`` towards the bound."""
    one_step = 2.0 * (gap - speed * dt) / (dt * dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        # q1 + v1^2 / (2 brake) <= bound with q1 = q + (v + v1) dt / 2, v1 = v + a dt
        disc = 0.25 * dt * dt + 2.0 * (gap - 0.5 * speed * dt) / brake
        v1 = brake * (-0.5 * dt + np.sqrt(np.maximum(disc, 0.0)))
        # past the point of stopping in range: brake as hard as counted on
        viable = np.where(disc >= 0.0, (v1 - speed) / dt, -brake)
    viable = np.where(np.isinf(brake), one_step, viable)
    return np.minimum(one_step, viable)


def range_bounds(
    q: np.ndarray,
    dq: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    dt: float,
    brake: np.ndarray,
    reach: np.ndarray | float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration bounds ``(lo, hi)`` [rad/s^2] that keep each joint inside ``[lower,
    upper]`` one period ``dt`` [s] ahead *and* able to stop inside it afterwards braking at
    ``brake`` [rad/s^2] (``inf``: one period ahead only): ``q1 + max(v1, 0)^2 / (2 brake)
    <= upper`` with ``v1 = dq + a dt``, ``q1 = q + (dq + v1) dt / 2``, and the same towards
    ``lower``. ``q``, ``dq``: positions [rad] and rates [rad/s] (k,). A joint that can no
    longer stop in range must brake at ``brake`` at least (``hi = -brake``); a joint
    already beyond a bound is asked for no more than ``reach`` [rad/s^2] (what its
    actuator gives) back towards its range: ``hi >= -reach``, ``lo <= reach``."""
    hi = np.maximum(_stop_bound(upper - q, dq, dt, brake), -reach)
    lo = np.minimum(-_stop_bound(q - lower, -dq, dt, brake), reach)
    return lo, hi


def active_groups(
    values: np.ndarray, lower: np.ndarray, upper: np.ndarray, rows: Mapping[str, slice]
) -> int:
    """The constraint groups with a row at its bound (within 1e-6 of the bound's size, at
    least 1e-6) or beyond it (a relaxed row), as bits: bit ``k`` for the ``k``-th group of
    :data:`CONSTRAINTS` (the signal ``qp_active``). ``values`` ``C x`` of the solution,
    ``lower``/``upper`` the rows' bounds (``inf``: none), ``rows``: group -> its rows."""
    values, lower, upper = (np.asarray(a, dtype=float) for a in (values, lower, upper))
    with np.errstate(invalid="ignore"):  # an infinite bound: inf - inf, never at it
        at = (values >= upper - 1e-6 * (1.0 + np.abs(upper))) | (
            values <= lower + 1e-6 * (1.0 + np.abs(lower))
        )
    return sum(1 << k for k, name in enumerate(CONSTRAINTS) if np.any(at[rows[name]]))


def traction_bounds(loads: np.ndarray, mu: float, radius: float) -> np.ndarray:
    """``mu N_w r`` [N m] per driving wheel: the torque its ground contact passes without
    slipping (``loads`` ``N_w`` [N], negative ones read as 0: a wheel off the ground);
    ``mu`` the friction coefficient, ``radius`` ``r`` [m]."""
    return mu * np.maximum(np.asarray(loads, dtype=float), 0.0) * radius


def zmp_rows(
    Ag: np.ndarray,
    drift: np.ndarray,
    com: np.ndarray,
    weight: float,
    normals: np.ndarray,
    offsets: np.ndarray,
    margin: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(G, h)`` with ``G a <= h`` exactly when the zero-moment point lies inside the
    support polygon by ``margin`` [m] and the ground pushes up, for accelerations ``a``.

    ``hdot = Ag a + drift`` is the centroidal momentum rate (linear first, then angular
    about the centre of mass ``com`` (3,), world axes): ``Ag`` (6, k), ``drift`` (6,).
    ``weight`` ``m g`` [N]; the polygon: ``normals @ p <= offsets`` (world ground plane,
    unit outward normals). With the ground force ``F = hdot_lin + (0, 0, m g)`` the ZMP
    is ``p = c_xy - (c_z F_xy + (Ldot_y, -Ldot_x)) / F_z``; ``n . p <= o - margin`` is
    multiplied by ``F_z > 0`` into a linear row. The last row keeps ``F_z >= m g / 10``.
    """
    cz = float(com[2])
    lin_a, ang_a = Ag[:3], Ag[3:]
    lin_d, ang_d = drift[:3], drift[3:]
    Fz_a, Fz_d = lin_a[2], lin_d[2] + weight
    # p F_z = (c_x F_z - c_z F_x - Ldot_y, c_y F_z - c_z F_y + Ldot_x): affine in a
    px_a = com[0] * Fz_a - cz * lin_a[0] - ang_a[1]
    px_d = com[0] * Fz_d - cz * lin_d[0] - ang_d[1]
    py_a = com[1] * Fz_a - cz * lin_a[1] + ang_a[0]
    py_d = com[1] * Fz_d - cz * lin_d[1] + ang_d[0]
    bound = offsets - margin
    G = normals[:, :1] * px_a + normals[:, 1:2] * py_a - bound[:, None] * Fz_a
    h = -(normals[:, 0] * px_d + normals[:, 1] * py_d - bound * Fz_d)
    G = np.vstack([G, -Fz_a])
    h = np.append(h, Fz_d - 0.1 * weight)
    return G, h


def frame_task(
    J: np.ndarray,
    drift: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    target_position: np.ndarray,
    target_velocity: np.ndarray,
    target_acceleration: np.ndarray,
    kp: float,
    kd: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(J, r)`` of the task ``J a + drift = a_d + kd (v_d - v) + kp (p_d - p)``: ``J``
    (3, k) the frame's Jacobian rows, ``drift`` (3,) its acceleration at ``a = 0`` (``Jdot
    v``), ``position``/``velocity`` the frame's (3,), the targets' ``target_position``,
    ``target_velocity``, ``target_acceleration`` (3,), ``kp`` [1/s^2], ``kd`` [1/s]. For an
    orientation ``position`` is the error ``log(R_d R^T)`` and ``target_position`` zero."""
    a_ref = (
        target_acceleration + kd * (target_velocity - velocity) + kp * (target_position - position)
    )
    return J, a_ref - drift


def _aligned_like(a: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 array of ``a``'s shape whose data starts on 64 bytes."""
    buf = np.empty(a.size + 8)
    skip = (-buf.ctypes.data % 64) // 8
    return buf[skip : skip + a.size].reshape(a.shape)


# ----------------------------------------------------------------- the controller
@dataclasses.dataclass
class _Frame:
    """An end-effector task bound to the model: its frame id and coordinate masks."""

    task: EETask
    fid: int
    moves: np.ndarray  # (n,) bool: the coordinates the task may move
    rotates: bool  # the task holds an orientation (its targets have a rotation)
    moved: np.ndarray  # (n,) float: moves as 1.0 and 0.0 (the tick's kernel reads it)
    #: the task's references on the next :data:`EE_CHUNK` control instants from tick
    #: ``k0`` (``task.targets``), or None
    chunk: tuple[int, tuple[np.ndarray, ...]] | None = None


class QPProblem(NamedTuple):
    """One tick's QP: ``min x^T H x / 2 + g^T x`` s.t. ``A x = b``, ``l <= C x <= u`` (no
    equality when ``A`` and ``b`` are None: the tick paths' program in the accelerations)."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray | None
    b: np.ndarray | None
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray


class QP(TrackingController, name="qp", params=QPParams, tick=qp_tick.SPEC):
    """Whole-body QP: accelerations and torques under the dynamics and every limit.

    The module docstring gives the program. ``ee_tasks``: the end-effector tasks
    (:class:`~mmctrl.signals.ee.EETask`) it tracks besides the joint-space reference."""

    params: QPParams
    #: the scenario assembly hands its end-effector tasks to a controller with this flag
    takes_ee_tasks = True

    def __init__(
        self,
        nominal: ReducedDynamics,
        params: TrackingParams | None = None,
        *,
        path: str | None = None,
        ee_tasks: Sequence[EETask] = (),
        **overrides: Any,
    ) -> None:
        self._tasks = tuple(ee_tasks)
        super().__init__(nominal, params, path=path, **overrides)

    # ------------------------------------------------------------ set-up
    def _setup(self) -> None:
        p, robot, n = self.params, self.robot, self.n
        self.K4 = self._vector("K4", n, self.eta_description)
        self.effort = effort_vector(p.effort_limit, n, f"actuator of {robot.name}")
        self.velocity_limit = effort_vector(p.velocity_limit, n, f"actuator of {robot.name}")
        model = self.nominal.model
        self._pdata = model.createData()
        self._mass = float(pin.computeTotalMass(model))
        self._weight = self._mass * float(np.linalg.norm(model.gravity.linear))
        self._frames = [self._bind(task) for task in self._tasks]
        ee_moved = np.zeros(n, dtype=bool)
        for frame in self._frames:
            ee_moved |= frame.moves
        w = np.full(n, p.w_arm)
        w[ee_moved] = p.w_posture
        w[:2] = p.w_base  # the platform keeps its own task
        self._w_joint = w
        # constraints: sizes fixed for the whole run (the QP's shape never changes)
        on = set(p.constraints)
        none = np.zeros(0, dtype=int)
        self._effort_idx: np.ndarray = (
            np.flatnonzero(np.isfinite(self.effort)) if "effort" in on else none
        )
        speeds = np.isfinite(self.velocity_limit)
        self._speed_idx: np.ndarray = np.flatnonzero(speeds) if "speed" in on else none
        ranges = robot.joint_ranges() if "range" in on else {}
        arm_pos = {name: 2 + i for i, name in enumerate(robot.arm_joints)}
        self._range_eta = np.array([arm_pos[j] for j in ranges], dtype=int)
        self._range_coord = np.array([v[0] for v in ranges.values()], dtype=int)
        self._range_lo = np.array([v[1] for v in ranges.values()])
        self._range_hi = np.array([v[2] for v in ranges.values()])
        q0 = robot.configuration(robot.neutral_coordinates())
        acc = reachable(np.linalg.solve(self.nominal.mass(q0), self.nominal.Bbar), self.effort)
        self._reach = acc[self._range_eta] if len(ranges) else np.zeros(0)
        self._brake = p.brake_fraction * self._reach
        self._traction = "traction" in on
        self._zmp = "zmp" in on
        points, _names = ground_points(robot, p.supports)
        self._load_map = load_map(points)[:2]  # the two wheels' rows
        self._normals, self._offsets = support_polygon(points)
        groups = {
            "effort": len(self._effort_idx),
            "traction": 2 if self._traction else 0,
            "speed": len(self._speed_idx),
            "range": len(self._range_eta),
            "zmp": len(self._offsets) + 1 if self._zmp else 0,
        }
        start = 0
        self._rows: dict[str, slice] = {}
        for name in CONSTRAINTS:
            self._rows[name] = slice(start, start + groups[name])
            start += groups[name]
        self._n_in = start
        self._solvers: dict[int, Any] = {}
        self._inputs: dict[int, tuple[np.ndarray | None, ...]] = {}
        self._BbarT = np.ascontiguousarray(self.nominal.Bbar.T)
        self._speed_lim = p.speed_fraction * self.velocity_limit[self._speed_idx]

    # ------------------------------------------------------------ the tick path's buffers
    def _dims(self) -> dict[str, int]:
        return {"rows": self._n_in, "edges": len(self._offsets)}

    def _layout(self, lay: Layout) -> None:
        # W_GV: K4, the joint task weights, COUNTS, the row tables (kernels/ticks/qp.py)
        p = self.params
        counts = {
            "effort_rows": len(self._effort_idx),
            "traction_rows": 2 if self._traction else 0,
            "speed_rows": len(self._speed_idx),
            "range_rows": len(self._range_eta),
            "edges": len(self._offsets),
            "zmp": int(self._zmp),
            "weight": self._weight,
            "radius": self.robot.radius,
            "mu": p.mu,
            "zmp_margin": p.zmp_margin,
            "w_acc": p.w_acc,
            "w_tau": p.w_tau,
            "eps_abs": p.eps_abs,
            "w_ee": p.w_ee,
            "w_ee_rot": p.w_ee_rot,
            "Kp_ee": p.Kp_ee,
            "Kd_ee": p.Kd_ee,
        }
        tables = [
            np.column_stack([self._effort_idx, self.effort[self._effort_idx]]).ravel(),
            np.column_stack([self._speed_lim, self._BbarT[self._speed_idx]]).ravel(),
            np.column_stack(
                [
                    self._range_eta,
                    self._range_coord,
                    self._range_lo,
                    self._range_hi,
                    self._brake,
                    self._reach,
                ]
            ).ravel(),
            self._load_map.ravel(),
            np.column_stack([self._normals, self._offsets]).ravel(),
        ]
        head = [counts[name] for name in qp_tick.COUNTS]
        lay.floats(tick.W_GV, np.concatenate([self.K4, self._w_joint, head, *tables]))
        nv = self.robot.nv
        self._v = np.zeros(nv)  # S eta, for Pinocchio
        self._frame_target_row = np.zeros(qp_tick.FRAME_TARGET)

    def _build_buffers(self) -> None:
        super()._build_buffers()
        n, m = self.n, self._n_in
        data = self._pdata
        # Pinocchio's results as views of its data (filled in place by crba,
        # nonLinearEffects, computeCentroidalMapTimeVariation, centerOfMass)
        self._pin_views = (data.M, data.nle, data.Ag, data.dAg, data.com[0])

        def scratch(slot: int, size: int) -> np.ndarray:
            return self._view(tick.W_TMP, int(self._ip[slot]), size)

        self._Hf, self._gf = scratch(qp_tick.T_HF, n * n).reshape(n, n), scratch(qp_tick.T_GF, n)
        self._xs = scratch(qp_tick.T_XS, n)
        self._act = scratch(qp_tick.T_ACT, m)
        self._zs = scratch(qp_tick.T_ZS, m)
        self._u_joint = scratch(qp_tick.T_U, n)
        # the eliminated QP in the accelerations (views of the tick's buffer)
        self._reduced = QPProblem(
            scratch(qp_tick.T_HQ, n * n).reshape(n, n),
            scratch(qp_tick.T_GQ, n),
            None,
            None,
            scratch(qp_tick.T_CQ, m * n).reshape(m, n),
            scratch(qp_tick.T_LQ, m),
            scratch(qp_tick.T_UQ, m),
        )

    def warm_kernels(self) -> None:
        """Compile (or load from numba's cache) the tick's kernels a run reaches only on
        some ticks, with this controller's buffers: the end-effector terms (``qp_frame``)
        and the polish of a solver's solution (``qp_polish``). The buffers are put back and
        the controller reset; nothing on the numpy path. For ``mmctrl warmup``."""
        if self._ticks is None:
            return
        saved = self._w.copy()
        nv = self.robot.nv
        zeros6 = np.zeros(6)
        J = np.zeros((6, nv))  # as getFrameJacobian returns it (C order)
        moved = np.zeros(self.n)
        self._ticks.qp_frame(
            self._ip, self._w, J, zeros6, zeros6, self._frame_target_row, moved, 0, 1
        )
        self._ticks.qp_polish(self._ip, self._w, self._n_in)
        self._w[:] = saved
        self.reset()

    @property
    def last_solution(self) -> np.ndarray | None:
        """The last tick's ``(etadot, tau)`` (None before the first tick); on the tick
        paths ``tau`` is the command (on the effort box), on the numpy path the solver's."""
        if self._ticks is None:
            return self._last_x
        out = self._last_out
        if out is None:
            return None
        return np.concatenate([self._xs, out[: self.n]])

    def _bind(self, task: EETask) -> _Frame:
        model, robot = self.nominal.model, self.robot
        if not model.existFrame(task.frame):
            raise ParameterError(
                f"qp: end-effector task {task.name!r}: no frame {task.frame!r} on {robot.name}"
            )
        moves = np.zeros(self.n, dtype=bool)
        arm_pos = {name: 2 + i for i, name in enumerate(robot.arm_joints)}
        for joint in task.joints:
            if joint not in arm_pos:
                raise ParameterError(
                    f"qp: end-effector task {task.name!r}: {joint!r} is not an arm joint of "
                    f"{robot.name} ({', '.join(robot.arm_joints)})"
                )
            moves[arm_pos[joint]] = True
        rotates = task.target(0.0).rotation is not None
        return _Frame(task, int(model.getFrameId(task.frame)), moves, rotates, moves.astype(float))

    def _reset_states(self) -> None:
        self._dt = self.params.period
        self._last_x: np.ndarray | None = None
        self.relaxed_ticks = 0
        self._solvers.clear()  # a run does not start from the last run's solver state
        for frame in self._frames:
            frame.chunk = None
        if self._ticks is not None:
            self._act[:] = 0.0  # no active set guessed before the first tick
            self._zs[:] = 0.0

    # ------------------------------------------------------------ one tick
    def _control(
        self, dt: float | None, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, dict[str, np.ndarray | float], float]:
        if dt is not None and dt > 0:
            self._dt = dt
        # the measurement as float arrays (compute() takes lists, as the kernel paths do)
        state = Measurement(
            state.t,
            np.asarray(state.coords, dtype=float),
            np.asarray(state.q, dtype=float),
            np.asarray(state.eta, dtype=float),
        )
        H, g, A, b, C, l, u = self.problem(state, ref, kin)
        x, level, iters = self.solve(QPProblem(H, g, A, b, C, l, u))
        n = self.n
        if level:
            self.relaxed_ticks += 1
        self._last_x = x
        # onto the effort box: moves a torque by at most the solver's tolerance, so the
        # actuator never clamps the command (commanded = applied, bit for bit)
        tau = np.clip(x[n:], -self.effort, self.effort) if len(self._effort_idx) else x[n:]
        signals: dict[str, np.ndarray | float] = {
            "qp_relaxed": float(level),
            "qp_iterations": float(iters),
            "zmp_margin": self._zmp_margin(x[:n]),
            "qp_active": float(active_groups(C @ x, l, u, self._rows)),
        }
        return tau.copy(), signals, 0.5 * float(kin.e_s @ kin.e_s)

    def _run_tick(self, dt: float, coords: Vec, eta: Vec, q: Vec, ref: Vec, out: Vec) -> None:
        ip, w, v, ticks = self._ip, self._w, self._v, self._ticks
        if status := self._entry(ip, w, dt, coords, eta, ref, v, out):
            self._check_status(status, out)
        if dt > 0:
            self._dt = dt
        model, data = self._model, self._pdata
        M, nle, Ag, dAg, com = self._pin_views
        _crba(model, data, q)  # into data.M (upper triangle), nle into data.nle: views
        _nle(model, data, q, v)
        if self._frames:
            self._frame_terms(q, v)
        if self._zmp:
            _centroidal(model, data, q, v)  # data.Ag, data.dAg, data.com[0]
        elif self._traction:
            _com(model, data, q, False)
        if ticks.qp_build(ip, w, self._dt, coords, eta, M, nle, Ag, dAg, v, com, out):
            x, level, iters = self._solve_tick()
            if level:
                self.relaxed_ticks += 1
            self._xs[:] = x
            ticks.qp_finish(ip, w, float(level), float(iters), out)

    def _solve_tick(self) -> tuple[np.ndarray, int, int]:
        """The tick paths' QP when the last active set no longer holds: proxsuite at
        :data:`SCREEN_EPS` from the last active set's point on this tick's problem and the
        last tick's multipliers (the solver's own last result may be many ticks old), its
        active set polished (:meth:`_polished`); when that fails, :meth:`solve` (``eps_abs``,
        relaxation) and the same polish. Returns :meth:`solve`'s triple."""
        problem = self._reduced
        soft = np.zeros(self._n_in, dtype=bool)
        x, status, iters = self._solve_level(0, soft, problem, (self._xs, self._zs), SCREEN_EPS)
        if status is not None and self._polished():
            return self._xs, 0, iters
        x, level, more = self.solve(problem)
        if level:
            self._act[:] = 0.0  # the next tick guesses no active row
        elif self._polished():
            x = self._xs
        else:
            self._zs[:] = self._solvers[0].results.z
        return x, level, iters + more

    def _polished(self) -> bool:
        """The unrelaxed solver's active rows (its multipliers of magnitude above 1e-9 of
        the largest: inactive ones decay towards 0 without reaching it) into the tick's
        ``act``, and whether their KKT point holds (``qp_polish``: then it is at ``xs``,
        the QP's solution to rounding)."""
        z, act = self._solvers[0].results.z, self._act
        big = float(np.max(np.abs(z), initial=0.0))
        np.copysign(np.abs(z) > 1e-9 * big, z, out=act) if big > 0 else act.fill(0.0)
        return bool(self._ticks.qp_polish(self._ip, self._w, self._n_in))

    def _frame_terms(self, q: np.ndarray, v: np.ndarray) -> None:
        """The end-effector tasks' ``(H, g)`` at ``(q, v)`` into the tick's ``hf``, ``gf``."""
        model, data = self.nominal.model, self._pdata
        pin.computeJointJacobians(model, data, q)
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        t, world, ip, w = float(self._t_prev or 0.0), _LWA, self._ip, self._w
        target, kernel = self._frame_target_row, self._ticks.qp_frame
        for i, frame in enumerate(self._frames):
            fid = frame.fid
            J = _frame_jacobian(model, data, fid, world)
            acc = _frame_acceleration(model, data, fid, world).vector
            vel = _frame_velocity(model, data, fid, world).vector
            pose = data.oMf[fid]
            ref = self._frame_target(frame, t)
            target[:3], target[3:6], target[6:9] = ref.position, ref.velocity, ref.acceleration
            target[9:12], target[12:15] = ref.angular_velocity, ref.angular_acceleration
            if ref.rotation is not None:
                target[15:18] = pin.log3(ref.rotation @ pose.rotation.T)
            target[18:21] = pose.translation
            kernel(ip, w, J, acc, vel, target, frame.moved, int(frame.rotates), int(i == 0))

    def problem(
        self, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, ...]:
        """``(H, g, A, b, C, l, u)`` of the tick's QP (no slacks) at the measured ``state``
        with the reference sample ``ref`` and the kinematic law's output ``kin``."""
        p, n, q, eta = self.params, self.n, state.q, state.eta
        nominal, model, data = self.nominal, self.nominal.model, self._pdata
        Mbar, bias = nominal.mass_and_bias(q, eta)
        A, b = dynamics_equality(Mbar, nominal.Bbar, bias)
        v = nominal.velocity(eta)
        S = nominal.S
        u_joint = kin.V_cd_dot + self.K4 * kin.e_s  # the joint-space task accelerations
        eye = np.eye(n)
        rows: list[tuple[np.ndarray, np.ndarray, np.ndarray | float]] = [
            (eye, u_joint, self._w_joint),
            (eye, np.zeros(n), p.w_acc),
        ]
        if self._frames or self._zmp:
            pin.computeJointJacobians(model, data, q)
            pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
            pin.updateFramePlacements(model, data)
        t = state.t
        for frame in self._frames:
            rows += self._frame_rows(frame, t, S, u_joint)
        Hs, gs = least_squares(rows, n)
        H = np.zeros((2 * n, 2 * n))
        g = np.zeros(2 * n)
        H[:n, :n] = Hs
        g[:n] = gs
        H[n:, n:] = p.w_tau * eye
        C, l, u = self._inequalities(state, v, S)
        return H, g, A, b, C, l, u

    def _frame_rows(
        self, frame: _Frame, t: float, S: np.ndarray, u_joint: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | float]]:
        p, model, data = self.params, self.nominal.model, self._pdata
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J = pin.getFrameJacobian(model, data, frame.fid, world) @ S  # (6, n)
        acc = pin.getFrameClassicalAcceleration(model, data, frame.fid, world)
        vel = pin.getFrameVelocity(model, data, frame.fid, world)
        pose = data.oMf[frame.fid]
        target = self._frame_target(frame, t)
        fixed = ~frame.moves
        # the coordinates the task may not move follow their own task accelerations
        drift = np.concatenate([acc.linear, acc.angular]) + J[:, fixed] @ u_joint[fixed]
        Jm = np.where(frame.moves[None, :], J, 0.0)
        out: list[tuple[np.ndarray, np.ndarray, np.ndarray | float]] = [
            (
                *frame_task(
                    Jm[:3],
                    drift[:3],
                    pose.translation,
                    vel.linear,
                    target.position,
                    target.velocity,
                    target.acceleration,
                    p.Kp_ee,
                    p.Kd_ee,
                ),
                p.w_ee,
            )
        ]
        if target.rotation is not None:
            error = pin.log3(target.rotation @ pose.rotation.T)
            out.append(
                (
                    *frame_task(
                        Jm[3:],
                        drift[3:],
                        -error,
                        vel.angular,
                        np.zeros(3),
                        target.angular_velocity,
                        target.angular_acceleration,
                        p.Kp_ee,
                        p.Kd_ee,
                    ),
                    p.w_ee_rot,
                )
            )
        return out

    def _frame_target(self, frame: _Frame, t: float) -> EETarget:
        """``frame.task.target(t)``, read from the task's references on the control grid
        (``k period``, the simulator's instants) evaluated :data:`EE_CHUNK` at a time by
        ``task.targets``; an instant off the grid is evaluated alone."""
        period = self.params.period
        k = round(t / period)
        if float(k) * period != t:
            return frame.task.target(t)
        chunk = frame.chunk
        if chunk is None or not chunk[0] <= k < chunk[0] + EE_CHUNK:
            chunk = frame.chunk = (k, frame.task.targets(np.arange(k, k + EE_CHUNK) * period))
        i = k - chunk[0]
        p, v, a, rot, w, wd = (x[i] for x in chunk[1])
        return EETarget(p, v, a, rot if frame.rotates else None, w, wd)

    def _inequalities(
        self, state: Measurement, v: np.ndarray, S: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, n, rows, dt = self.params, self.n, self._rows, self._dt
        C = np.zeros((self._n_in, 2 * n))
        l = np.full(self._n_in, -_LARGE)
        u = np.full(self._n_in, _LARGE)
        idx = self._effort_idx
        if len(idx):
            r = rows["effort"]
            C[r, n + np.asarray(idx)] = np.eye(len(idx))
            l[r], u[r] = -self.effort[idx], self.effort[idx]
        if self._traction:
            r = rows["traction"]
            com = self._com_local(state)
            loads = self._load_map @ np.array([1.0, com[0], com[1]]) * self._weight
            bound = traction_bounds(loads, p.mu, self.robot.radius)
            C[r, n : n + 2] = np.eye(2)
            l[r], u[r] = -bound, bound
        idx = self._speed_idx
        if len(idx):
            r = rows["speed"]
            speed = self._BbarT[idx] @ state.eta
            lo, hi = speed_bounds(speed, p.speed_fraction * self.velocity_limit[idx], dt)
            C[r, :n] = self._BbarT[idx]
            l[r], u[r] = lo, hi
        if len(self._range_eta):
            r = rows["range"]
            lo, hi = range_bounds(
                state.coords[self._range_coord],
                state.eta[self._range_eta],
                self._range_lo,
                self._range_hi,
                dt,
                self._brake,
                self._reach,
            )
            C[r, self._range_eta] = np.eye(len(self._range_eta))
            l[r], u[r] = lo, hi
        if self._zmp:
            r = rows["zmp"]
            G, h = self._zmp_constraint(state, v, S)
            C[r, :n] = G
            u[r] = h
        return C, l, u

    def _com_local(self, state: Measurement) -> np.ndarray:
        """The centre of mass in P0's frame (x, y, z) at the measured configuration."""
        com = pin.centerOfMass(self.nominal.model, self._pdata, state.q, False)
        x, y, th = state.coords[:3]
        c, s = math.cos(th), math.sin(th)
        dx, dy = com[0] - x, com[1] - y
        return np.array([c * dx + s * dy, -s * dx + c * dy, com[2]])

    def _world_polygon(self, state: Measurement) -> tuple[np.ndarray, np.ndarray]:
        x, y, th = state.coords[:3]
        c, s = math.cos(th), math.sin(th)
        R = np.array([[c, -s], [s, c]])
        normals = self._normals @ R.T
        return normals, self._offsets + normals @ np.array([x, y])

    def _zmp_constraint(
        self, state: Measurement, v: np.ndarray, S: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        model, data = self.nominal.model, self._pdata
        pin.computeCentroidalMapTimeVariation(model, data, state.q, v)
        com = pin.centerOfMass(model, data, state.q, False)
        Ag = np.asarray(data.Ag) @ S
        drift = np.asarray(data.dAg) @ v
        normals, offsets = self._world_polygon(state)
        self._zmp_parts = (Ag, drift, com.copy(), normals, offsets)
        return zmp_rows(Ag, drift, com, self._weight, normals, offsets, self.params.zmp_margin)

    def _zmp_margin(self, etadot: np.ndarray) -> float:
        """The signed distance [m] of the solution's ZMP inside the support polygon (> 0
        inside); NaN when the ZMP constraint is off."""
        if not self._zmp:
            return math.nan
        Ag, drift, com, normals, offsets = self._zmp_parts
        hdot = Ag @ etadot + drift
        Fz = hdot[2] + self._weight
        px = com[0] - (com[2] * hdot[0] + hdot[4]) / Fz
        py = com[1] - (com[2] * hdot[1] - hdot[3]) / Fz
        return float(np.min(offsets - normals @ np.array([px, py])))

    # ------------------------------------------------------------ the solver
    def _aligned(self, level: int, arrays: tuple[np.ndarray | None, ...]) -> tuple[Any, ...]:
        """``arrays`` copied into 64-byte aligned buffers kept per relaxation ``level``:
        proxsuite's results depend in the last bits on its inputs' alignment (measured:
        3.6e-15 between offsets), which would make a run depend on where numpy put them."""
        kept = self._inputs.get(level)
        if kept is None or any(
            (a is None) != (k is None) or (a is not None and k is not None and a.shape != k.shape)
            for a, k in zip(arrays, kept)
        ):
            kept = self._inputs[level] = tuple(
                None if a is None else _aligned_like(a) for a in arrays
            )
        for a, k in zip(arrays, kept):
            if a is not None and k is not None:
                np.copyto(k, a)
        return kept

    def solve(self, problem: QPProblem) -> tuple[np.ndarray, int, int]:
        """The solution ``x`` of ``problem`` (:class:`QPProblem`; ``(etadot, tau)`` on the
        numpy path, ``etadot`` on the tick paths), the number of constraint groups relaxed
        (0: none) and proxsuite's iterations; raises :class:`QPSolveError` when even every
        relaxation fails."""
        relaxable = [c for c in RELAXATION_ORDER if self._rows[c].stop > self._rows[c].start]
        status = None
        for level in range(len(relaxable) + 1):
            soft = np.zeros(self._n_in, dtype=bool)
            for name in relaxable[:level]:
                soft[self._rows[name]] = True
            x, status, iters = self._solve_level(level, soft, problem)
            if status is not None:
                return x[: problem.H.shape[0]], level, iters
        raise QPSolveError(
            f"qp on {self.robot.name}: proxsuite found no solution with "
            f"{', '.join(relaxable) or 'no constraint'} relaxed (only the effort limits hard)"
        )

    def _solve_level(
        self,
        level: int,
        soft: np.ndarray,
        problem: QPProblem,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
        eps: float | None = None,
    ) -> tuple[np.ndarray, Any, int]:
        from proxsuite import proxqp

        H, g, A, b, C, l, u = problem

        p = self.params
        k = int(np.count_nonzero(soft))
        size = H.shape[0]
        nx = size + k
        if k:
            Hk = np.zeros((nx, nx))
            Hk[:size, :size] = H
            Hk[size:, size:] = p.slack_weight * np.eye(k)
            H = Hk
            g = np.concatenate([g, np.zeros(k)])
            if A is not None:
                A = np.hstack([A, np.zeros((A.shape[0], k))])
            Ck = np.zeros((C.shape[0], k))
            Ck[np.flatnonzero(soft), np.arange(k)] = 1.0
            C = np.hstack([C, Ck])
            crossed = soft & (l > u)  # an empty interval no slack can reach: its middle
            if crossed.any():
                l, u = l.copy(), u.copy()
                l[crossed] = u[crossed] = 0.5 * (l[crossed] + u[crossed])
        H, g, A, b, C, l, u = self._aligned(level, (H, g, A, b, C, l, u))
        solver = self._solvers.get(level)
        if solver is None or not p.warm_start:
            solver = proxqp.dense.QP(nx, 0 if A is None else A.shape[0], C.shape[0])
            solver.settings.eps_abs = p.eps_abs
            solver.settings.eps_rel = 0.0
            solver.settings.max_iter = p.max_iter
            solver.settings.max_iter_in = 1500
            solver.settings.verbose = False
            solver.settings.eps_abs = p.eps_abs if eps is None else eps
            solver.init(H, g, A, b, C, l, u)
            solver.solve()
            self._solvers[level] = solver
        else:
            # the previous primal and dual solution as the initial guess (WARM_START);
            # WARM_START_WITH_PREVIOUS_RESULT keeps the previous penalties too and took
            # over 10^4 iterations on ticks where the active set changes
            res = solver.results
            start = (res.x, res.y, res.z) if guess is None else (guess[0], res.y, guess[1])
            x0, y0, z0 = self._aligned(-1 - level, start)
            solver.settings.initial_guess = proxqp.InitialGuess.WARM_START
            solver.settings.eps_abs = p.eps_abs if eps is None else eps
            solver.update(H, g, A, b, C, l, u, update_preconditioner=False)
            solver.solve(x0, y0, z0)
        info = solver.results.info
        if info.status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return np.zeros(0), None, int(info.iter)
        return np.array(solver.results.x), info.status, int(info.iter)
