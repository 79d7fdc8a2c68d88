r"""Commands within reach: the command filter of command-filtered backstepping.

Farrell, Polycarpou, Sharma & Dong, *Command filtered backstepping*, IEEE Trans. Automatic
Control 54(6), 2009, section II-B: a second-order filter per coordinate ``i`` of the
kinematic command ``V_cd`` (eq. 13: ``v_c``, ``omega_c``, the arm rates ``alpha``), state
``(x1, x2)``,

.. math::

    \dot x_1 = x_2,\qquad
    \dot x_2 = 2\zeta\omega_n\Bigl(S_R\bigl(\tfrac{\omega_n}{2\zeta}(S_M(V_{cd}) - x_1)\bigr)
               - x_2\Bigr),

with ``S_M`` the magnitude (speed) saturation at ``M_i`` and ``S_R`` the rate
(acceleration) saturation at ``R_i``. ``x1`` replaces ``V_cd`` and ``x2`` replaces
``V_cd_dot`` in every torque law (so ``e_s = x1 - eta``); ``x2`` is ``x1``'s exact
derivative, so the torque law's own argument is unchanged. Below the limits the filter is
linear, ``x1'' = omega_n^2 (V_cd - x1) - 2 zeta omega_n x1'``, a critically damped
(``zeta = 1``) low-pass whose lag on a ramp is ``2 zeta / omega_n`` seconds.

Discrete form (one step of the controller's period ``h`` per tick; ``u = S_M(V_cd)`` at the
tick, ``k = 2 zeta omega_n``): semi-implicit Euler with the damping implicit,

.. math::

    r = S_R\bigl(\tfrac{\omega_n}{2\zeta}(u - x_1)\bigr),\quad
    x_2 \leftarrow \frac{x_2 + h k r}{1 + h k},\quad
    x_1 \leftarrow x_1 + h x_2 .

``x2`` is then a convex combination of its old value and ``r``, so ``|x2| <= R`` holds
exactly at every tick (from ``x2 = 0``); the linear part is stable for
``omega_n h < 2 zeta + 2 sqrt(zeta^2 + 1)`` (4.83 at ``zeta = 1``; 0.03 at the defaults).
On the first tick after a reset the filter starts at the measured state, ``x1 = S_M(eta)``,
``x2 = 0``: a start from rest asks no step of velocity.

The limits (:func:`command_limits`, once at build, from the actuators' nominal limits per
actuator ``j``: speed ``V_j``, effort ``E_j``):

* speed (the base's ``v``, ``omega``; the arm joints' rates too with ``joint_speed``):
  actuator ``j``'s rate is ``(Bbar^T eta)_j`` (power: ``tau^T qdot_a = tau^T Bbar^T
  eta``), so coordinate ``i`` alone reaches ``m_i = min_j V_j / |Bbar_ij|`` (a wheel pair:
  ``v <= r V``, ``omega <= r V / b``); the box ``|eta_i| <= M_i`` lies inside every
  actuator's limit exactly when ``sum_i |Bbar_ij| M_i <= V_j``: ``M_i = m_i min_j s_j``
  over the actuators ``j`` that move coordinate ``i``, ``s_j = min(1, V_j / sum_i |Bbar_ij|
  m_i)`` (a wheel pair: 1/2, so any combination of ``v_c`` and ``omega_c`` within the box
  is within the wheels' speed; an arm joint driven by its own motor: 1);
* acceleration: the torque that gives the accelerations ``a`` on the nominal model at
  the neutral configuration is ``A a`` with ``A = Bbar^-1 Mbar_0(q_0)``; coordinate ``i``
  alone reaches ``a_i = min_j E_j / |A_ji|``, and the box ``|x2_i| <= R_i`` asks at most
  ``sum_i |A_ji| R_i`` of actuator ``j``: ``R_i = fraction a_i min_j s_j`` with the
  shares ``s_j = min(1, E_j / sum_i |A_ji| a_i)`` as for the speeds, so the box asks at
  most ``fraction E_j`` of every actuator (the rest is left to gravity, Coriolis and the
  feedback terms).

A coordinate no limited actuator drives gets ``inf`` (no saturation): without limits the
filter is the linear low-pass alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..kernels.ticks.common import CF_ZETA
from ..model.dynamics import ReducedDynamics
from .saturation import effort_vector

__all__ = ["CF_ZETA", "command_limits", "filter_start", "filter_step"]


def _box(matrix: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """A box ``|x_i| <= X_i`` with ``sum_i |matrix_ji| X_i <= limit_j`` for every ``j``:
    ``X_i = m_i min_j s_j`` over the ``j`` with ``matrix_ji != 0``, where ``m_i = min_j
    limit_j / |matrix_ji|`` is what coordinate ``i`` reaches alone and ``s_j = min(1,
    limit_j / sum_i |matrix_ji| m_i)`` the share row ``j`` can give every coordinate at once
    (for row ``j``: ``sum_i |matrix_ji| X_i <= s_j sum_i |matrix_ji| m_i <= limit_j``);
    ``inf`` where no finite limit reaches coordinate ``i``."""
    absm = np.abs(matrix)
    rows, n = absm.shape
    single = np.full(n, math.inf)
    for j in range(rows):
        if not math.isfinite(limit[j]):
            continue
        for i in range(n):
            if absm[j, i] > 0.0:
                single[i] = min(single[i], limit[j] / absm[j, i])
    scale = np.ones(n)
    for j in range(rows):
        if not math.isfinite(limit[j]):
            continue
        need = sum(absm[j, i] * single[i] for i in range(n) if absm[j, i] > 0.0)
        if need > 0.0 and math.isfinite(need):
            share = min(1.0, limit[j] / need)
            for i in range(n):
                if absm[j, i] > 0.0:
                    scale[i] = min(scale[i], share)
    return single * scale


def command_limits(
    nominal: ReducedDynamics,
    effort_limit: Sequence[float | None] | None,
    velocity_limit: Sequence[float | None] | None,
    fraction: float,
    joint_speed: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """``(M, R)``: the command filter's speed and acceleration limits per reduced
    coordinate [m/s, rad/s; m/s^2, rad/s^2] (module docstring), ``inf`` where unlimited.

    ``nominal``: the controller's nominal model; ``effort_limit``, ``velocity_limit``: one
    per actuator (``robot.tau_names``; None entries or None: unlimited); ``fraction``: the
    share of each actuator's effort the acceleration box may ask; ``joint_speed``: whether
    the arm joints' rates get speed limits too (else only the base's ``v``, ``omega``).
    """
    robot = nominal.robot
    what = f"actuator of {robot.name}"
    n = nominal.n
    effort = effort_vector(None if effort_limit is None else tuple(effort_limit), n, what)
    speed = effort_vector(None if velocity_limit is None else tuple(velocity_limit), n, what)
    Bbar = np.asarray(nominal.Bbar, dtype=float)
    M = _box(Bbar.T, speed)  # actuator rates Bbar^T eta
    if not joint_speed:
        M[2:] = math.inf  # the base's v, omega only
    inertia = nominal.mass(robot.configuration(robot.neutral_coordinates()))
    A = np.linalg.solve(Bbar, inertia)  # torques per unit acceleration
    R = fraction * _box(A, effort)
    for x in (M, R):
        x.setflags(write=False)
    return M, R


def filter_start(eta: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The filter's state on the first tick: ``(S_M(eta), 0)``, the measured ``eta``
    within the speed limits ``M``."""
    return np.minimum(np.maximum(eta, -M), M), np.zeros_like(eta)


def filter_step(
    x1: np.ndarray,
    x2: np.ndarray,
    V_cd: np.ndarray,
    M: np.ndarray,
    R: np.ndarray,
    wn: float,
    h: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of ``h`` seconds of the filter (module docstring): the new ``(x1, x2)``.

    ``x1``, ``x2``: the state; ``V_cd``: the raw command at this tick; ``M``, ``R``: the
    speed and acceleration limits (:func:`command_limits`); ``wn``: ``omega_n`` [rad/s].
    """
    u = np.minimum(np.maximum(V_cd, -M), M)
    r = np.minimum(np.maximum(wn / (2.0 * CF_ZETA) * (u - x1), -R), R)
    k = 2.0 * CF_ZETA * wn
    x2 = (x2 + h * k * r) / (1.0 + h * k)
    return x1 + h * x2, x2
