r"""Model-based backstepping control (BSC): the paper's eqs. (11)-(12) on the nominal model.

Per subsystem (base ``v``, each arm ``i``) with the kinematic command of eq. (13):

* base, eq. (11): ``e_v = V_c - eta_v`` and

  .. math:: \bar B_v\tau_v = K_4 e_v + \bar M_{vv}\dot V_c + \bar C_{vv} V_c + \bar F_v
            + \bar G_v + c(e) + \bar f_{vr} + \bar f_{vl}

* arm ``i``, eq. (12) with its typo fixed (docs/model.md section 7): ``z_i2 = qdot_i - alpha_i`` and

  .. math:: \tau_i = f_{iv} + \bar C_{ii}\alpha_i + F_i + G_i + \bar M_{ii}\dot\alpha_i
            - z_{i1} - K_{bi} z_{i2},\qquad \dot\alpha_i = \ddot q_{id} - K_i \dot z_{i1}

(nominal friction ``F = 0``). Choices, all documented:

* ``cross_term`` (default True): ``c(e)`` is the base law's backstepping cross term
  (:func:`~mmctrl.controllers.kinematic.kanayama_coupling`), the base's counterpart of
  the arms' ``-z_i1``. Eq. (11) as printed omits it, but the proof's bound (34) on
  ``V_b_dot`` holds only with it. False gives the printed eq. (11).
* ``interaction`` (default True): the interaction terms ``f_iv = Mbar_iv etadot_v +
  Cbar_iv eta_v`` and ``fbar_vj = Mbar_vj etadot_j + Cbar_vj eta_j`` are evaluated with
  the accelerations the block laws command (``a_v``, ``a_i`` below). On the nominal
  model these are the closed-loop accelerations, so the interactions cancel exactly
  and the blocks follow their designed error dynamics. Writing each block law as an
  acceleration command

  .. math:: a_v = \dot V_c + \bar M_{vv}^{-1}(K_4 e_v + \bar C_{vv} e_v + c),\qquad
            a_i = \dot\alpha_i - \bar M_{ii}^{-1}(z_{i1} + (K_{bi} + \bar C_{ii}) z_{i2}),

  the torque is ``tau = Bbar^-1 (Mbar a + Cbar eta + Gbar)``, which equals (11)-(12)
  term by term. False drops every off-diagonal block (decentralised control).

Lyapunov monitor: the proof's ``V_b = V_kin + e_v^T Mbar_vv e_v / 2 + sum_i z_i2^T
Mbar_ii z_i2 / 2`` (V_kin includes ``z_i1^T z_i1 / 2``); with both options on and an
exact model, ``V_b_dot = V_kin_dot|_(eta = V_cd) - e_v^T K4 e_v - sum_i z_i2^T K_bi z_i2
<= 0`` (using the skew symmetry of ``Mbar_dot - 2 Cbar``).

Tick (compiled and interpreted paths, :mod:`mmctrl.kernels.ticks`): the kinematic part and
``S eta``, then crba, the Coriolis matrix and gravity (the law needs blocks of ``Cbar``
applied to other vectors than ``eta``), then the block solves and the torque.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from ..kernels.layout import Layout
from ..kernels.ticks import bsc as bsc_tick
from ..kernels.ticks import common as tick
from ..model.dynamics import ReducedDynamics
from ..signals.reference import ReferenceSample
from ._params import flag, gain
from .base import Measurement
from .kinematic import KinematicOutput
from .saturation import EffortParams
from .tracking import (
    TrackingController,
    TrackingParams,
    Vec,
    is_case_a,
    torque_gains,
    velocity_error_energy,
)

__all__ = ["BSC", "BSCParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class BSCParams(EffortParams, TrackingParams):
    """BSC gains; see :class:`TrackingParams` for the kinematic ones.

    ``K4`` [N s/m, N m s/rad]: base velocity gain of eq. (11), scalar or 2 values (v,
    omega). ``None`` gives 20 s^-1 (with arms, Case A) or 10 s^-1 (base-only, Case B)
    times the diagonal of the nominal ``Mbar_vv`` at the neutral configuration: (1049,
    783) for the dual-arm robot, (100, 50) for Case B. (A K4 of 20 I, read as a
    force gain on the 52 kg platform, is a 0.4 rad/s velocity loop, slower than the
    kinematic loop: the nominal Case A error is still 3e-2 at 12 s.) ``K_b``: the arms'
    K_bi of eq. (12) [N m s/rad], scalar or one per arm joint (docs/model.md section 7.2);
    ``None`` gives 20 s^-1 times each arm joint's diagonal entry of the nominal ``Mbar`` at
    the neutral configuration, like ``K4`` (one number for every joint, 20 N m s/rad,
    saturated Fetch's 0.68 N m head tilt 90 % of the time; the shipped Case A scenarios
    keep ``K_b = 20`` explicitly). Both defaults are capped per coordinate by the
    actuators' ``effort_limit`` (:class:`~.saturation.EffortParams`, a scenario's actuator
    table): a 1 m/s or 1 rad/s velocity error asks at most the coordinate's whole effort
    (:func:`~.tracking.torque_gains`); without limits the cap is infinite. BSC does not
    saturate its command itself.
    """

    K4: float | tuple[float, ...] | None = gain(None, optional=True, tunable=(10.0, 1e5, "log"))
    K_b: float | tuple[float, ...] | None = gain(None, optional=True, tunable=(2.0, 200.0, "log"))
    cross_term: bool = flag(True)
    interaction: bool = flag(True)

    def robot_defaults(self, nominal: ReducedDynamics) -> dict[str, Any]:
        rate = 20.0 if is_case_a(nominal) else 10.0  # [1/s]
        base = torque_gains(nominal, rate, self.effort_limit)
        K4 = tuple(float(x) for x in base[nominal.subsystems["base"]])
        arms = torque_gains(nominal, 20.0, self.effort_limit)[2:]  # the arm joints, eta order
        K_b = tuple(float(x) for x in arms) if len(arms) else 20.0
        return {**super().robot_defaults(nominal), "K4": K4, "K_b": K_b}


class BSC(TrackingController, name="bsc", params=BSCParams, tick=bsc_tick.SPEC):
    """The paper's model-based backstepping controller, eqs. (11)-(12)."""

    params: BSCParams

    def _setup(self) -> None:
        self.K4 = self._vector("K4", 2, "base velocity (v, omega)")
        self.K_b = self._vector("K_b", len(self.robot.arm_joints), self.arm_description)
        base = self.subsystems["base"]
        self._base = (base, np.ix_(base, base))
        # per arm: eta indices, their diagonal block, their positions in the arm arrays
        self._arms = [
            (idx, np.ix_(idx, idx), idx - 2)
            for name, idx in self.subsystems.items()
            if name != "base"
        ]

    def _layout(self, lay: Layout) -> None:
        n = self.n
        p = self.params
        lay.set(tick.FLAGS, tick.CROSS_TERM * p.cross_term + tick.INTERACTION * p.interaction)
        lay.floats(tick.W_GV, np.concatenate([self.K4, self.K_b]))
        lay.floats(tick.W_CBAR, n * n)
        self._v = (np.zeros(self.robot.nv),)  # S eta, handed to the Coriolis matrix

    def _tick_inputs(self, eta: Vec, q: Vec) -> tuple[Vec, ...]:
        return self._v  # bsc_kinematics writes it

    def _run_tick(self, dt: float, coords: Vec, eta: Vec, q: Vec, ref: Vec, out: Vec) -> None:
        super()._run_tick(dt, coords, eta, q, ref, out)  # bsc_kinematics
        model, data = self._model, self._data
        M = pin.crba(model, data, q)
        C = pin.computeCoriolisMatrix(model, data, q, self._v[0])
        g = pin.computeGeneralizedGravity(model, data, q)
        if status := self._ticks.bsc_torque(self._ip, self._w, eta, M, C, g, out):
            self._check_status(status, out)

    def _control(
        self, dt: float | None, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, dict[str, np.ndarray | float], float]:
        terms = self.nominal.terms(state.q, state.eta)
        Mbar, Cbar = terms.Mbar, terms.Cbar
        e_s = kin.e_s
        a = np.empty(self.n)
        b, blk = self._base
        rhs = self.K4 * e_s[b] + Cbar[blk] @ e_s[b]
        if self.params.cross_term:
            rhs = rhs + self.kinematics.coupling(kin.e)
        a[b] = kin.V_cd_dot[b] + np.linalg.solve(Mbar[blk], rhs)
        for idx, blk, arm in self._arms:
            z1 = kin.z1[arm]
            z2 = -e_s[idx]  # qdot_i - alpha_i
            K_b = self.K_b[arm]
            a[idx] = kin.V_cd_dot[idx] - np.linalg.solve(Mbar[blk], z1 + K_b * z2 + Cbar[blk] @ z2)
        if not self.params.interaction:
            Mbar = Mbar * self.block_mask
            Cbar = Cbar * self.block_mask
        tau = self.Bbar_inv @ (Mbar @ a + Cbar @ state.eta + terms.Gbar)
        V_b = kin.lyapunov + velocity_error_energy(e_s, terms.Mbar, self.block_mask)
        return tau, {}, V_b
