r"""Neural-network backstepping control of Fierro & Lewis (1998): the NN baseline of Case B.

A two-layer sigmoid network ``f_hat = W^T sigma(V^T x)`` learns the robot function
``f(x) = Mbar Vdot_c + Cbar V_c + F + G`` (generalized-force units) on line. With
``e_c = V_c - eta`` (``V_c`` is ``V_cd`` of eq. 13, ``e_c`` is ``e_s``):

.. math::

    \bar\tau = \hat f + K_4 e_c - \gamma,\qquad
    \gamma = -K_Z(\|\hat Z\|_F + Z_M)\, e_c,\qquad \tau = \bar B^{-1}\bar\tau,

    \dot W = F\sigma e_c^T - F\sigma' V^T x\, e_c^T - \kappa F\|e_c\| W,\qquad
    \dot V = G x (\sigma'^T W e_c)^T - \kappa G\|e_c\| V

(e-modification; as implemented the robust gain is capped per coordinate at
``robust_step Mbar0_ii / h`` and ``W``'s rate is right-multiplied by ``Gamma = diag(min(1,
adapt_step Mbar0_ii / (F hidden h^2)))``, 1 on case-a and case-b, see
docs/controllers.md "NN's learning rate per coordinate"; ``Z = diag(W, V)``, ``sigma' =
diag(sigma (1 - sigma))``; ``F`` and ``G`` are scalars times the identity). The torque uses
no model term but ``Bbar``.

Input ``x = (eta, V_c, Vdot_c, 1)``, sized from the robot: ``3 n + 1`` entries (7 for
the base alone, 19 for the dual-arm robot). With arms ``f`` also depends on the arm
angles; adding them to ``x`` changed nothing measurable in Case A (along the reference
they are functions of ``V_c`` already), so the input stays Fierro-Lewis's.

Defaults (ours; docs/model.md section 7.2 says why 10 hidden, F = G = 10 and K4 = 10 in
force units were too slow): kappa = 0.1, Z_M = 10, F = 300, G = 100; ``K4`` =
10 s^-1 (base-only) or 20 s^-1 (with arms) times the diagonal of the nominal ``Mbar`` at
the neutral pose, capped by the effort limits (a 1 m/s or 1 rad/s error asks at most a
coordinate's effort: :func:`~.tracking.torque_gains`); ``K_Z`` 0.1 on every coordinate,
capped likewise with the error times ``Z_M`` (:func:`~.tracking.effort_cap`: 0.032 on a
0.32 N m head joint). ``K_Z`` is not inertia-scaled: the robust term bounds the network's
approximation and weight errors, forces of the size of what the network learns (gravity,
a payload), not of a coordinate's inertia; 0.01/s times ``Mbar_ii`` left the Fetch-like
arm's joints a robust gain of 1e-5 to 0.05 (tests/test_untuned_robots.py: NN 3.6 m off on
the reduced plant, diverged on MuJoCo; 0.32 m and 0.24 m with these defaults). 10 hidden
neurons base-only, 80 with arms. Why: ``K4 e_c`` is a
generalized force, so K4 = 10 on the 52 kg dual-arm platform is a 0.2 rad/s velocity loop,
far slower than the kinematic loop, and the run oscillates (Case B) or never settles (Case
A). Near the equilibrium the weight update acts as an integrator of gain ``~F |sigma|^2``,
which adds a slow pole ``~F |sigma|^2 / K4``; F = 10 left a ~0.25 s^-1 tail (Case B still
2e-3 off at 10 s). With arms the tracking error is ultimately bounded by approximation
error / K4 (the law is UUB), and 10 sigmoid neurons leave ~1e-2 on the arm joints; 80
bring it below 1e-3 in the nominal Case A.

Initialisation: ``W = 0`` so the network output starts at zero (docs/model.md section
7.2). ``V`` starts small and random (uniform ``+-V_init``, seeded): with ``V = 0`` too,
every hidden neuron gets the same input and the same update forever, so the network could
never use more than one neuron (the usual practice of Lewis et al.). ``V_init = 0`` gives
the literal all-zero start. Weights advance by forward Euler once per control tick (see
:mod:`~mmctrl.controllers.tracking`); ``W`` and ``V`` are views of the controller's state
buffer, updated in place.

Lyapunov monitor: the computable part ``V_kin + e_c^T Mbar0 e_c / 2`` of the proof's
function (its weight-error terms need the unknown ideal weights), not guaranteed to be
monotone.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import DimensionError
from ..kernels.layout import Layout
from ..kernels.ticks import common as tick
from ..kernels.ticks import nn as nn_tick
from ..model.dynamics import ReducedDynamics
from ..signals.reference import ReferenceSample
from . import saturation as sat
from ._params import gain, integer, number
from .base import Measurement
from .kinematic import KinematicOutput
from .tracking import (
    TrackingController,
    TrackingParams,
    Vec,
    effort_cap,
    frobenius,
    is_case_a,
    neutral_inertia,
    torque_gains,
)

_crba = pin.crba

__all__ = ["NN", "NNParams", "ROBUST_GAIN", "logistic"]

#: NN's default robust-term gain ``K_Z`` per coordinate before the effort cap (ours: the
#: one number it was for every coordinate; not inertia-scaled, module docstring)
ROBUST_GAIN = 0.1


def logistic(h: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(-h))``, overflow-free."""
    return np.asarray(0.5 * (1.0 + np.tanh(0.5 * h)))


@dataclasses.dataclass(frozen=True, kw_only=True)
class NNParams(sat.SaturationParams, TrackingParams):
    """Parameters of the Fierro-Lewis NN controller (see the module docstring).

    The saturation-aware fields (:class:`~.saturation.SaturationParams`): ``anti_windup``,
    ``effort_limit``, ``K_xi`` and ``weight_bound`` (the ball of ``W``; None: ``2 |Bbar| E``,
    infinite without effort limits).

    ``None`` fields take robot-dependent defaults (ours): ``hidden`` 80 neurons with
    arms (Case A), 10 base-only (Case B); ``K4`` = 20 s^-1 (Case A) or 10 s^-1 (Case B)
    times the diagonal of the nominal ``Mbar`` at the neutral configuration (Case B:
    (100, 50)), capped by the effort limits; ``K_Z`` 0.1 per coordinate, capped likewise
    with the error times ``Z_M`` (module docstring). ``n_inputs`` / ``n_outputs`` may be
    given to assert the network size; they must be ``3 n + 1`` and ``n`` for the robot.
    """

    hidden: int | None = integer(None, high="MAX_HIDDEN", optional=True)
    F: float = number(300.0, tunable=(30.0, 3000.0, "log"))  # output-layer learning rate
    G: float = number(100.0, tunable=(10.0, 1000.0, "log"))  # input-layer learning rate
    kappa: float = number(0.1, strict=False, tunable=(0.01, 1.0, "log"))  # e-modification
    K_Z: float | tuple[float, ...] | None = gain(  # robust-term gain, per coordinate
        None, strict=False, optional=True, tunable=(0.01, 1.0, "log")
    )
    Z_M: float = number(10.0, strict=False)  # bound on the ideal weights' norm
    K4: float | tuple[float, ...] | None = gain(  # [N s/m, N m s/rad]
        None, optional=True, tunable=(10.0, 1e5, "log")
    )
    V_init: float = number(0.1, strict=False)  # input-layer initialisation half-width
    # the largest F hidden h^2 / Mbar_ii of one tick's output-weight step (module docstring)
    adapt_step: float = number(0.06)
    # the largest K_Z,i (|Z| + Z_M) h / Mbar0_ii of the robust term (module docstring)
    robust_step: float = number(0.25)
    seed: int = integer(0, low=0)
    n_inputs: int | None = integer(None, optional=True)
    n_outputs: int | None = integer(None, optional=True)

    def robot_defaults(self, nominal: ReducedDynamics) -> dict[str, Any]:
        case_a = is_case_a(nominal)
        rate = 20.0 if case_a else 10.0  # [1/s]
        return {
            **super().robot_defaults(nominal),
            "hidden": 80 if case_a else 10,
            "K4": tuple(float(x) for x in torque_gains(nominal, rate, self.effort_limit)),
            "K_Z": tuple(
                float(x)
                for x in np.minimum(
                    ROBUST_GAIN, effort_cap(nominal, self.effort_limit, scale=self.Z_M)
                )
            ),
        }


class NN(TrackingController, name="nn", params=NNParams, tick=nn_tick.SPEC):
    """Fierro & Lewis (1998) two-layer NN controller with e-modification and robust term."""

    params: NNParams

    def _setup(self) -> None:
        p = self.params
        n_x = 3 * self.n + 1
        for what, given, expected in (
            ("n_inputs", p.n_inputs, n_x),
            ("n_outputs", p.n_outputs, self.n),
        ):
            if given is not None and given != expected:
                raise DimensionError(
                    f"NNParams.{what} = {given} does not fit {self.robot.name}: expected "
                    f"{expected} (reduced dimension n = {self.n}; inputs are eta, V_c, "
                    "Vdot_c and a bias, 3 n + 1)"
                )
        self.n_x = n_x
        assert p.hidden is not None
        self.hidden = p.hidden
        self.K4 = self._vector("K4", self.n, self.eta_description)
        self.K_Z = self._vector("K_Z", self.n, self.eta_description)
        self.effort = sat.effort_vector(p.effort_limit, self.n, f"actuator of {self.robot.name}")
        self.Bbar = np.array(self.nominal.Bbar, dtype=float)
        # the step limits' inertias (adapt_step, robust_step, the auxiliary rate); the
        # literal paper's law (anti_windup = false) has none: inf makes Gamma = 1 and the
        # robust cap inactive exactly (min(1, inf) = 1, min(x, inf) = x)
        self.inertia = neutral_inertia(self.nominal) if p.anti_windup else np.full(self.n, np.inf)
        g = sat.reachable(self.Bbar, self.effort)
        self.weight_bound = (
            p.weight_bound if p.weight_bound is not None else sat.MARGIN * float(np.sqrt(g @ g))
        )

    def _dims(self) -> dict[str, int]:
        return {"hidden": self.hidden, "n_x": self.n_x}

    def _layout(self, lay: Layout) -> None:
        lay.set(tick.NHID, self.hidden)
        lay.set(tick.NX, self.n_x)
        p = self.params
        lay.set(tick.FLAGS, tick.ANTI_WINDUP * p.anti_windup)
        bounds = [p.K_xi, self.weight_bound]
        lay.floats(
            tick.W_GV,
            np.concatenate(
                [self.K4, self.effort, self.Bbar.ravel(), bounds, self.K_Z, self.inertia]
            ),
        )

    def _reset_states(self) -> None:
        # W and V are views of the tick buffer (on the numpy path too), updated in place
        p = self.params
        rng = np.random.default_rng(p.seed)
        assert p.hidden is not None
        hid, n = p.hidden, self.n
        W, V, xi = self._states["W"], self._states["V"], self._states["xi"]
        self.xi = self._view(tick.W_X, xi.start, n)
        self.xi[...] = 0.0
        self.W = self._view(tick.W_X, W.start, W.stop - W.start).reshape(hid, n)
        self.V = self._view(tick.W_X, V.start, V.stop - V.start).reshape(self.n_x, hid)
        self.W[...] = 0.0
        self.V[...] = rng.uniform(-p.V_init, p.V_init, size=(self.n_x, hid))
        self._rates: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._ip[tick.RATES] = 0

    def _integrate(self, dt: float) -> None:
        if self._rates is not None:
            W_dot, V_dot, xi_dot = self._rates
            self.xi += dt * xi_dot
            self.W += dt * (W_dot * self.step_scale(dt))
            self.V += dt * V_dot
            if self.params.anti_windup:  # projection (inactive inside the ball)
                sat.project_ball(self.W, self.weight_bound)

    def step_scale(self, dt: float) -> np.ndarray:
        """``Gamma_i = min(1, adapt_step Mbar0_ii / (F hidden dt^2))`` per output (module
        docstring): the output weights' learning rate of coordinate ``i`` is ``F Gamma_i``,
        so one tick's step of ``f_hat_i`` moves coordinate ``i`` at most ``adapt_step``
        times its error (1 for every coordinate when ``dt <= 0``)."""
        p = self.params
        if dt <= 0.0:
            return np.ones(self.n)
        return np.asarray(
            np.minimum(1.0, p.adapt_step * self.inertia / (p.F * self.hidden * dt * dt))
        )

    def xi_rate(self, dt: float | None) -> np.ndarray:
        """The auxiliary state's rate per coordinate, ``K_xi,i = max(K_xi, omega_i)`` with
        ``omega_i = sqrt(F Gamma_i hidden / Mbar0_ii)`` (module docstring): under saturation
        ``xi`` and the output weights form an oscillator of frequency up to ``omega_i``,
        damped by ``K_xi,i`` alone; ``dt``: the tick's period (None on the first tick)."""
        p = self.params
        scale = self.step_scale(-1.0 if dt is None else dt)
        return np.asarray(np.maximum(p.K_xi, np.sqrt(p.F * scale * self.hidden / self.inertia)))

    def _tick_inputs(self, eta: Vec, q: Vec) -> tuple[Vec, ...]:
        return (_crba(self._model, self._data, q),)

    def _control(
        self, dt: float | None, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, dict[str, np.ndarray | float], float]:
        p = self.params
        e = kin.e_s
        x = np.concatenate([state.eta, kin.V_cd, kin.V_cd_dot, [1.0]])
        h = self.V.T @ x
        sig = logistic(h)
        dsig = sig * (1.0 - sig)
        f_hat = self.W.T @ sig
        W_norm = frobenius(self.W)
        V_norm = frobenius(self.V)
        Z_norm = float(np.hypot(W_norm, V_norm))
        robust = self.K_Z * (Z_norm + p.Z_M)
        if dt is not None and dt > 0.0:  # within one tick's stable step (robust_step)
            robust = np.minimum(robust, p.robust_step * self.inertia / dt)
        tau_bar = f_hat + self.K4 * e + robust * e
        tau = self.Bbar_inv @ tau_bar
        Mbar = self.nominal.mass(state.q)
        xi = self.xi.copy()
        xi_dot = np.zeros(self.n)
        if p.anti_windup:  # the command saturated; e_s - xi drives the adaptation
            tau, dtau, clipped = sat.saturate(tau, self.effort)
            xi_dot = -self.xi_rate(dt) * xi - sat.saturation_deficit(Mbar, self.Bbar, dtau, clipped)
        e_norm = frobenius(e)  # e-modification with the measured error (not e_s - xi)
        if p.anti_windup:
            e = e - xi
        W_dot = p.F * (np.outer(sig - dsig * h, e) - p.kappa * e_norm * self.W)
        V_dot = p.G * (np.outer(x, dsig * (self.W @ e)) - p.kappa * e_norm * self.V)
        self._rates = (W_dot, V_dot, xi_dot)
        lyap = kin.lyapunov + 0.5 * float(kin.e_s @ Mbar @ kin.e_s)
        return tau, {"f_hat": f_hat, "xi": xi, "W_norm": W_norm, "V_norm": V_norm}, lyap
