r"""Kinematic (velocity-level) tracking laws: the first backstepping step (paper eqs. 8-10, 13).

Units: m, rad, s. ``e`` is the platform tracking error in the frame of the robot
(paper eq. 8, Kanayama 1990):

.. math::

    e = T_e (q_r - q),\quad
    T_e = \begin{bmatrix}\cos\theta & \sin\theta & 0\\ -\sin\theta & \cos\theta & 0\\
    0 & 0 & 1\end{bmatrix}

with ``e1`` tangential, ``e2`` normal [m] and ``e3`` the heading error [rad] wrapped to
``(-pi, pi]``. Along the unicycle kinematics of robot and reference cart it obeys

    e1_dot = omega e2 - v + v_r cos e3,  e2_dot = -omega e1 + v_r sin e3,  e3_dot = omega_r - omega.

Every law returns its command and the command's *analytic* time derivative, evaluated
with the error dynamics above at the measured ``(v, omega)`` and the reference's
``(v_r_dot, omega_r_dot)`` (for the arms: with the measured joint rates and the
reference's ``ddq_d``). That is the exact derivative of the command along the actual
trajectory, so no numerical differentiation (and no spikes) is involved.

The functions are pure and broadcast over leading axes: ``e`` may be ``(3,)`` or
``(..., 3)`` (``eta_v`` then ``(..., 2)``), which the tests use to integrate many
closed loops at once.

* :func:`kanayama_law`: Kanayama / Fierro-Lewis law (gains ``k1, k2, k3``), used in Case B.
* :func:`tsai_law`: the paper's eq. (9) with its typo corrected (``sin e3`` for the
  printed ``sin e1``) in the smooth form of docs/model.md section 4 (gains ``k1, k2, delta,
  alpha``), used in Case A.
* :func:`arm_law`: the arms' eq. (10), ``alpha_i = -K_i z_i1 + qdot_id``.
* :class:`KinematicLaw`: base law plus arm law, giving ``V_cd`` of eq. (13) and its
  derivative for a given robot.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError, shown
from ..kernels.ticks.common import (
    SERIES_LIMIT,
    kanayama_turn,
    sinc_and_derivative,
    speed_command,
    tsai_numerator,
)
from ..model.robot import Robot
from ..signals.reference import BaseSample, ReferenceSample
from ._params import Params, gain_vector, number

__all__ = [
    "KINEMATIC_LAWS",
    "KanayamaGains",
    "KinematicLaw",
    "KinematicOutput",
    "TsaiGains",
    "alpha_bound_error",
    "arm_law",
    "arm_lyapunov",
    "error_rate",
    "kanayama_coupling",
    "kanayama_law",
    "kanayama_lyapunov",
    "tracking_error",
    "tsai_coupling",
    "tsai_law",
    "tsai_lyapunov",
    "tsai_phi",
    "wrap_angle",
]

#: The base laws a controller can use (parameter ``kinematic``).
KINEMATIC_LAWS = ("kanayama", "tsai")


# ------------------------------------------------------------------------------ gains
@dataclasses.dataclass(frozen=True, kw_only=True)
class KanayamaGains(Params):
    """Gains of the Kanayama / Fierro-Lewis law; defaults are the paper's Case B values."""

    k1: float = number(10.0)  # [1/s] tangential gain
    k2: float = number(16.0)  # [1/m^2] lateral gain
    k3: float = number(8.0)  # [1/m] heading gain


@dataclasses.dataclass(frozen=True, kw_only=True)
class TsaiGains(Params):
    """Gains of Tsai's law, eq. (9); defaults are our Case A values (docs/model.md section 6).

    ``alpha >= 0``; at run time ``1 + alpha e1 > 0`` must hold strictly (the paper's
    bound ``alpha < 1 / max|e1|``), which :func:`tsai_law` checks at every call.
    """

    k1: float = number(2.0)  # [1/s]
    k2: float = number(4.0)  # [m^2/s] (k2 delta is the ebar3 gain [1/s])
    delta: float = number(2.0)  # [1/m^2] V weights ebar3^2 by 1/(2 delta)
    alpha: float = number(0.05, strict=False)  # [1/m] mixes e2 into ebar3 = e3 + alpha e2


# ------------------------------------------------------------------ error and dynamics
def _pack(*xs: Any) -> np.ndarray:
    """Stack components on a last axis (fast path for scalars)."""
    if not any(isinstance(x, np.ndarray) and x.ndim for x in xs):
        return np.array(xs, dtype=float)
    return np.stack(np.broadcast_arrays(*xs), axis=-1)


def _sin(x: Any) -> Any:
    """``sin`` of a scalar (math, fast) or of an array (numpy)."""
    return math.sin(x) if isinstance(x, float) else np.sin(x)


def _cos(x: Any) -> Any:
    return math.cos(x) if isinstance(x, float) else np.cos(x)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """``angle`` wrapped to ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def tracking_error(pose: np.ndarray, pose_r: np.ndarray) -> np.ndarray:
    """``e = T_e (q_r - q)`` (eq. 8) with ``e3`` wrapped; poses ``(..., 3)`` = (x, y, th).

    ``pose``: the measured platform pose ``q``; ``pose_r``: the reference pose ``q_r``
    [m, m, rad].
    """
    pose = np.asarray(pose, dtype=float)
    pose_r = np.asarray(pose_r, dtype=float)
    dx = pose_r[..., 0] - pose[..., 0]
    dy = pose_r[..., 1] - pose[..., 1]
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    return _pack(c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose_r[..., 2] - pose[..., 2]))


def _rates(
    e1: Any, e2: Any, e3: Any, v: Any, omega: Any, v_r: Any, omega_r: Any
) -> tuple[Any, Any, Any]:
    return omega * e2 - v + v_r * _cos(e3), -omega * e1 + v_r * _sin(e3), omega_r - omega


def _base_terms(
    e: np.ndarray, eta_v: np.ndarray, ref: BaseSample
) -> tuple[tuple[Any, Any, Any], tuple[Any, Any, Any], tuple[Any, Any]]:
    """What both base laws start from: ``(e1, e2, e3)``, their rates at ``eta_v`` and
    ``(sin e3, cos e3)`` (``ref``: the reference's base sample)."""
    e = np.asarray(e, dtype=float)
    eta_v = np.asarray(eta_v, dtype=float)
    e1, e2, e3 = e[..., 0], e[..., 1], e[..., 2]
    rates = _rates(e1, e2, e3, eta_v[..., 0], eta_v[..., 1], ref.v, ref.omega)
    return (e1, e2, e3), rates, (_sin(e3), _cos(e3))


def error_rate(
    e: np.ndarray, eta_v: np.ndarray, v_r: float | np.ndarray, omega_r: float | np.ndarray
) -> np.ndarray:
    """``e_dot`` of the unicycle tracking error at base velocity ``eta_v = (v, omega)``.

    ``e``: the tracking error ``(..., 3)`` (:func:`tracking_error`); ``v_r``, ``omega_r``:
    the reference's velocities [m/s, rad/s].
    """
    e = np.asarray(e, dtype=float)
    eta_v = np.asarray(eta_v, dtype=float)
    return _pack(
        *_rates(e[..., 0], e[..., 1], e[..., 2], eta_v[..., 0], eta_v[..., 1], v_r, omega_r)
    )


# ------------------------------------------------------------------ Kanayama's law
def kanayama_law(
    e: np.ndarray, eta_v: np.ndarray, ref: BaseSample, gains: KanayamaGains
) -> tuple[np.ndarray, np.ndarray]:
    """Kanayama / Fierro-Lewis velocity command and its time derivative.

    ``v_c = v_r cos e3 + k1 e1``, ``omega_c = omega_r + k2 v_r e2 + k3 v_r sin e3``.
    Returns ``(cmd, cmd_dot)``, each ``(..., 2)`` = (v_c, omega_c) [m/s, rad/s] and
    their derivatives [m/s^2, rad/s^2].

    ``e``: the tracking error ``(..., 3)``; ``eta_v``: the measured base velocity
    ``(v, omega)``, ``(..., 2)``; ``ref``: the reference's base sample (``v_r``,
    ``omega_r`` and their derivatives); ``gains``: :class:`KanayamaGains`.
    """
    (e1, e2, e3), (de1, de2, de3), (s3, c3) = _base_terms(e, eta_v, ref)
    vr, wr, vr_dot, wr_dot = ref.v, ref.omega, ref.v_dot, ref.omega_dot
    v_c, v_c_dot = speed_command(vr, vr_dot, gains.k1, e1, de1, s3, c3, de3)
    w_c, w_c_dot = kanayama_turn(wr, wr_dot, vr, vr_dot, gains.k2, gains.k3, e2, de2, s3, c3, de3)
    return _pack(v_c, w_c), _pack(v_c_dot, w_c_dot)


def kanayama_lyapunov(e: np.ndarray, gains: KanayamaGains) -> np.ndarray:
    """``V1 = (e1^2 + e2^2)/2 + (1 - cos e3)/k2``.

    Along the closed loop with perfect velocity tracking,
    ``V1_dot = -k1 e1^2 - (k3/k2) v_r sin^2 e3 <= 0`` (for ``v_r >= 0``).

    ``e``: the tracking error ``(..., 3)``; ``gains``: :class:`KanayamaGains`.
    """
    e = np.asarray(e, dtype=float)
    return np.asarray(0.5 * (e[..., 0] ** 2 + e[..., 1] ** 2) + (1.0 - _cos(e[..., 2])) / gains.k2)


def kanayama_coupling(e: np.ndarray, gains: KanayamaGains) -> np.ndarray:
    """``c`` with ``V1_dot = V1_dot|_(eta_v = cmd) + c . e_v`` for ``e_v = cmd - eta_v``.

    ``c = (e1, sin(e3)/k2)``: the backstepping cross term a torque law cancels to keep
    ``V1 + e_v^T Mbar_v e_v / 2`` non-increasing.

    ``e``: the tracking error ``(..., 3)``; ``gains``: :class:`KanayamaGains`.
    """
    e = np.asarray(e, dtype=float)
    return _pack(e[..., 0], _sin(e[..., 2]) / gains.k2)


# ------------------------------------------------------------------ Tsai's law, eq. (9)


def _sinc_and_derivative(x: Any) -> tuple[Any, Any]:
    """``sin(x)/x`` and its derivative, smooth and accurate at ``x = 0``."""
    if np.ndim(x) == 0:
        return sinc_and_derivative(float(x))  # the ticks' scalar formula
    s = np.sinc(x / np.pi)
    small = np.abs(x) < SERIES_LIMIT
    xs = np.where(small, 1.0, x)  # avoid 0/0 in the unused branch
    exact = (xs * np.cos(xs) - np.sin(xs)) / (xs * xs)
    x2 = x * x
    series = x * (-1.0 / 3.0 + x2 * (1.0 / 30.0 - x2 / 840.0))
    return s, np.where(small, series, exact)


def tsai_phi(
    e2: np.ndarray | float, e3: np.ndarray | float, alpha: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""``phi = (sin e3 + sin(alpha e2)) / ebar3`` and its partials ``(dphi/de2, dphi/de3)``.

    With ``a = ebar3 = e3 + alpha e2`` and ``b = e3 - alpha e2``, the sum-to-product
    identity gives the smooth form

    .. math:: \phi = \frac{\sin(a/2)}{a/2} \cos(b/2),

    equal to ``cos(e3) = cos(alpha e2)`` at ``ebar3 = 0`` and to ``sin(e3)/e3`` at
    ``alpha = 0``.
    """
    e2 = np.asarray(e2, dtype=float)
    e3 = np.asarray(e3, dtype=float)
    a = e3 + alpha * e2
    b = e3 - alpha * e2
    s, ds = _sinc_and_derivative(0.5 * a)
    cb, sb = _cos(0.5 * b), _sin(0.5 * b)
    phi = s * cb
    dphi_da = 0.5 * ds * cb
    dphi_db = -0.5 * s * sb
    return phi, alpha * (dphi_da - dphi_db), dphi_da + dphi_db


def alpha_bound_error(e1: float, alpha: float) -> ParameterError:
    """The error of Tsai's law when ``1 + alpha e1 > 0`` fails at ``e1`` [m]."""
    return ParameterError(
        f"TsaiGains.alpha = {alpha:g} violates the bound 1 + alpha*e1 > 0 at "
        f"e1 = {e1:.6g} m (eq. 9 needs 0 <= alpha < 1/|e1| = {1.0 / abs(e1):.6g} "
        "1/m): reduce alpha or start closer to the reference"
    )


def _check_alpha_bound(e1: Any, alpha: float) -> Any:
    denom = 1.0 + alpha * e1
    if isinstance(denom, float):
        violated = not denom > 0.0 or not math.isfinite(denom)
    else:
        violated = bool(np.any(denom <= 0) or not np.all(np.isfinite(denom)))
    if violated:
        raise alpha_bound_error(float(np.min(e1)), alpha)
    return denom


def tsai_law(
    e: np.ndarray, eta_v: np.ndarray, ref: BaseSample, gains: TsaiGains
) -> tuple[np.ndarray, np.ndarray]:
    r"""Tsai's law, eq. (9) corrected (docs/model.md section 4), and its time derivative.

    .. math::

        v_c = v_r\cos e_3 + k_1 e_1,\qquad
        \omega_c = \frac{\omega_r + \alpha v_r \sin e_3 + k_2\delta\,\bar e_3
                   + \delta v_r e_2 \phi}{1 + \alpha e_1},\qquad
        \bar e_3 = e_3 + \alpha e_2

    with :func:`tsai_phi`. Raises ParameterError if ``1 + alpha e1 <= 0``.
    Returns ``(cmd, cmd_dot)``, each ``(..., 2)``.

    ``e``: the tracking error ``(..., 3)``; ``eta_v``: the measured base velocity
    ``(v, omega)``, ``(..., 2)``; ``ref``: the reference's base sample (``v_r``,
    ``omega_r`` and their derivatives); ``gains``: :class:`TsaiGains`.
    """
    alpha = gains.alpha
    denom = _check_alpha_bound(np.asarray(e, dtype=float)[..., 0], alpha)
    (e1, e2, e3), (de1, de2, de3), (s3, c3) = _base_terms(e, eta_v, ref)
    vr, wr, vr_dot, wr_dot = ref.v, ref.omega, ref.v_dot, ref.omega_dot
    phi, dphi_de2, dphi_de3 = tsai_phi(e2, e3, alpha)
    dphi = dphi_de2 * de2 + dphi_de3 * de3
    v_c, v_c_dot = speed_command(vr, vr_dot, gains.k1, e1, de1, s3, c3, de3)
    k2, delta = gains.k2, gains.delta
    num, num_dot = tsai_numerator(
        wr, wr_dot, vr, vr_dot, k2, delta, alpha, e2, e3 + alpha * e2, de2, de3, s3, c3, phi, dphi
    )
    w_c = num / denom
    w_c_dot = (num_dot - w_c * alpha * de1) / denom
    return _pack(v_c, w_c), _pack(v_c_dot, w_c_dot)


def tsai_lyapunov(e: np.ndarray, gains: TsaiGains) -> np.ndarray:
    """``V = (e1^2 + e2^2)/2 + ebar3^2/(2 delta)`` (the proof's V_b, typo corrected).

    Along the closed loop with perfect velocity tracking,
    ``V_dot = -k1 e1^2 - k2 ebar3^2 - v_r e2 sin(alpha e2)``, which is ``<= 0`` for
    ``v_r >= 0`` and ``|alpha e2| <= pi``.

    ``e``: the tracking error ``(..., 3)``; ``gains``: :class:`TsaiGains`.
    """
    e = np.asarray(e, dtype=float)
    eb = e[..., 2] + gains.alpha * e[..., 1]
    return np.asarray(0.5 * (e[..., 0] ** 2 + e[..., 1] ** 2) + eb * eb / (2.0 * gains.delta))


def tsai_coupling(e: np.ndarray, gains: TsaiGains) -> np.ndarray:
    """``c = (e1, (1 + alpha e1) ebar3 / delta)``: see :func:`kanayama_coupling`.

    ``e``: the tracking error ``(..., 3)``; ``gains``: :class:`TsaiGains`.
    """
    e = np.asarray(e, dtype=float)
    e1 = e[..., 0]
    eb = e[..., 2] + gains.alpha * e[..., 1]
    return _pack(e1, (1.0 + gains.alpha * e1) * eb / gains.delta)


# ------------------------------------------------------------------ arms, eq. (10)
def arm_law(
    q: np.ndarray,
    dq: np.ndarray,
    q_d: np.ndarray,
    dq_d: np.ndarray,
    ddq_d: np.ndarray,
    K: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (10): ``alpha = -K z1 + qdot_d`` with ``z1 = q - q_d``, and its derivative.

    ``alpha_dot = -K (qdot - qdot_d) + qddot_d`` with the measured rates ``qdot``.
    Returns ``(alpha, alpha_dot, z1)`` [rad/s, rad/s^2, rad].

    ``q``, ``dq``: the measured arm joint positions [rad] and rates [rad/s]; ``q_d``,
    ``dq_d``, ``ddq_d``: the desired positions, rates and accelerations [rad, rad/s,
    rad/s^2]; ``K``: the gain [1/s], a scalar or one per joint.
    """
    z1 = np.asarray(q, dtype=float) - q_d
    alpha = -K * z1 + dq_d
    alpha_dot = -K * (np.asarray(dq, dtype=float) - dq_d) + ddq_d
    return alpha, alpha_dot, z1


def arm_lyapunov(z1: np.ndarray) -> np.ndarray:
    """``sum_i z_i1^T z_i1 / 2``: with ``qdot = alpha`` its rate is ``-z1^T K z1``."""
    z1 = np.asarray(z1, dtype=float)
    return np.asarray(0.5 * np.sum(z1 * z1, axis=-1))


# ------------------------------------------------------------------ the combined law
@dataclasses.dataclass(frozen=True)
class KinematicOutput:
    """The kinematic step at one instant (eq. 13)."""

    e: np.ndarray  # (3,) e1, e2 [m], e3 [rad]
    e_dot: np.ndarray  # (3,) along the measured motion
    z1: np.ndarray  # (n_arm,) arm position errors q - q_d [rad], eta order
    V_cd: np.ndarray  # (n,) velocity command (v_c, omega_c, alpha_arm)
    V_cd_dot: np.ndarray  # (n,) its analytic time derivative
    e_s: np.ndarray  # (n,) velocity error V_cd - eta
    V_base: float  # kinematic Lyapunov function of the base law
    V_arm: float  # sum z1^T z1 / 2

    @property
    def lyapunov(self) -> float:
        """``V_kin = V_base + V_arm``: non-increasing when eta follows V_cd exactly."""
        return self.V_base + self.V_arm


class KinematicLaw:
    """``V_cd = (v_c, omega_c, alpha_r, alpha_l, ...)`` (eq. 13) for a robot.

    ``law`` is ``"kanayama"`` or ``"tsai"`` with the matching gains; ``K_arm`` is a
    scalar or one gain > 0 per arm joint (eta order).
    """

    def __init__(
        self,
        robot: Robot,
        law: str,
        gains: KanayamaGains | TsaiGains,
        K_arm: float | Sequence[float] = 5.0,
    ) -> None:
        if law not in KINEMATIC_LAWS:
            raise ParameterError(
                f"kinematic law must be one of {', '.join(map(repr, KINEMATIC_LAWS))}, "
                f"got {shown(law)}"
            )
        expected = KanayamaGains if law == "kanayama" else TsaiGains
        if not isinstance(gains, expected):
            raise ParameterError(
                f"kinematic law {law!r} needs {expected.__name__}, got {type(gains).__name__}"
            )
        self.robot = robot
        self.law = law
        self.gains = gains
        n_arm = len(robot.arm_joints)
        self.K_arm = gain_vector(
            "kinematic", "K_arm", K_arm, n_arm, f"arm joint ({', '.join(robot.arm_joints)})"
        )
        if np.any(self.K_arm <= 0) or not np.all(np.isfinite(self.K_arm)):
            raise ParameterError(f"K_arm must be finite and > 0, got {self.K_arm.tolist()}")
        self._arm_coords = robot.arm_coordinate_indices()

    @property
    def n(self) -> int:
        return self.robot.n

    def base_command(
        self, e: np.ndarray, eta_v: np.ndarray, ref: BaseSample
    ) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(self.gains, KanayamaGains):
            return kanayama_law(e, eta_v, ref, self.gains)
        return tsai_law(e, eta_v, ref, self.gains)

    def base_lyapunov(self, e: np.ndarray) -> float:
        if isinstance(self.gains, KanayamaGains):
            return float(kanayama_lyapunov(e, self.gains))
        return float(tsai_lyapunov(e, self.gains))

    def coupling(self, e: np.ndarray) -> np.ndarray:
        """The base law's backstepping cross term (:func:`kanayama_coupling`)."""
        if isinstance(self.gains, KanayamaGains):
            return kanayama_coupling(e, self.gains)
        return tsai_coupling(e, self.gains)

    def __call__(
        self, coords: np.ndarray, eta: np.ndarray, ref: ReferenceSample
    ) -> KinematicOutput:
        """The command at the measured ``coords`` (nv,) and ``eta`` (n,)."""
        e = tracking_error(coords[:3], ref.base.pose)
        eta_v = eta[:2]
        cmd, cmd_dot = self.base_command(e, eta_v, ref.base)
        alpha, alpha_dot, z1 = arm_law(
            coords[self._arm_coords], eta[2:], ref.q_d, ref.dq_d, ref.ddq_d, self.K_arm
        )
        V_cd = np.concatenate([cmd, alpha])
        return KinematicOutput(
            e=e,
            e_dot=error_rate(e, eta_v, ref.base.v, ref.base.omega),
            z1=z1,
            V_cd=V_cd,
            V_cd_dot=np.concatenate([cmd_dot, alpha_dot]),
            e_s=V_cd - eta,
            V_base=self.base_lyapunov(e),
            V_arm=float(arm_lyapunov(z1)),
        )
