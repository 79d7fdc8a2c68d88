r"""Computed-torque control (CTC) on the nominal model: the Fierro-Lewis baseline (Case B).

With the kinematic command ``V_cd`` (eq. 13) and ``e_s = V_cd - eta``,

.. math::

    u = \dot V_{cd} + K_4 e_s,\qquad
    \tau = \bar B^{-1}\left(\bar M_0(q)\, u + \bar C_0(q, \eta)\,\eta + \bar G_0(q)\right)

on the nominal model (subscript 0; its friction is zero, so ``Fbar_nominal = 0``). On an
exact model the closed loop is ``etadot = u``, i.e. ``e_s_dot = -K4 e_s``: every entry of
``e_s`` decays as ``exp(-K4 t)``. The parameters are never updated when the plant changes.

Lyapunov monitor: ``e_s^T e_s / 2`` (the function of that proof), non-increasing on the
exact model; the kinematic ``V_kin`` is logged beside it.

Tick (compiled and interpreted paths, :mod:`mmctrl.kernels.ticks`): the generalized force
``Mbar0 u + Cbar0 eta + Gbar0`` is ``S^T rnea(q, S eta, S u)`` (``Sdot = 0``), one
Pinocchio call instead of crba, nonLinearEffects and a matrix product.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from ..kernels.layout import Layout
from ..kernels.ticks import common as tick
from ..kernels.ticks import ctc as ctc_tick
from ..model.dynamics import ReducedDynamics
from ..signals.reference import ReferenceSample
from ._params import gain
from .base import Measurement
from .kinematic import KinematicOutput
from .tracking import TrackingController, TrackingParams, Vec, is_case_a

_rnea = pin.rnea

__all__ = ["CTC", "CTCParams"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class CTCParams(TrackingParams):
    """CTC gains; see :class:`TrackingParams` for the kinematic ones.

    ``K4`` [1/s]: velocity-error gain, scalar or one per reduced coordinate; ``None``
    gives 20 on a robot with arms (Case A), 10 on a base-only robot (Case B).
    """

    K4: float | tuple[float, ...] | None = gain(None, optional=True, tunable=(1.0, 200.0, "log"))

    def robot_defaults(self, nominal: ReducedDynamics) -> dict[str, Any]:
        return {**super().robot_defaults(nominal), "K4": 20.0 if is_case_a(nominal) else 10.0}


class CTC(TrackingController, name="ctc", params=CTCParams, tick=ctc_tick.SPEC):
    """Computed torque ``tau = Bbar^-1 (Mbar0 (Vdot_cd + K4 e_s) + Cbar0 eta + Gbar0)``."""

    params: CTCParams

    def _setup(self) -> None:
        self.K4 = self._vector("K4", self.n, self.eta_description)

    def _layout(self, lay: Layout) -> None:
        lay.floats(tick.W_GV, self.K4)
        self._va = (np.zeros(self.robot.nv), np.zeros(self.robot.nv))  # S eta, S u: for rnea

    def _run_tick(self, dt: float, coords: Vec, eta: Vec, q: Vec, ref: Vec, out: Vec) -> None:
        # the base class's tick written out (no super() call, no _tick_inputs call: this
        # runs once per control step): ctc_accel writes S eta and S u into v, a for rnea
        v, a = self._va
        ip, w = self._ip, self._w
        if status := self._entry(ip, w, dt, coords, eta, ref, v, a, out):
            self._check_status(status, out)
        self._ticks.ctc_torque(ip, w, _rnea(self._model, self._data, q, v, a), out)

    def _control(
        self, dt: float | None, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, dict[str, np.ndarray | float], float]:
        Mbar, bias = self.nominal.mass_and_bias(state.q, state.eta)
        u = kin.V_cd_dot + self.K4 * kin.e_s
        tau = self.Bbar_inv @ (Mbar @ u + bias)
        return tau, {}, 0.5 * float(kin.e_s @ kin.e_s)
