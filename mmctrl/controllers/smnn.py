r"""Sliding-mode neural-network control (SMNN, eq. 21) and the core shared with HSMNN (eq. 22).

Sliding surface (PI type, eq. 14) on the velocity error ``e_s = V_cd - eta``:

.. math:: S = e_s + \lambda \int_0^t e_s\,dt

(note ``S(0) = e_s(0)``, not 0 as the paper states after eq. 14, unless ``eta(0) =
V_cd(0)``). RBF network (eq. 19) with ``n_i = n`` inputs (the robot's reduced
dimension: 2 for the base alone, 6 for the dual-arm robot), ``k`` hidden neurons and
``n_o = n`` outputs:

.. math:: u = \hat V e_s,\quad \sigma_j = \exp(-(u_j - \hat m_j)^2 / \hat c_j^2),\quad
          U_{NN} = \hat W\sigma

``V`` is ``k x n_i``, ``W`` is ``n_o x k``, ``m`` and ``c`` are ``k``-vectors. The control
in acceleration units (eq. 15 defines ``U = Mbar^-1 Bbar tau``) is

.. math::

    U = \underbrace{\dot V_{cd} + \lambda e_s}_{\text{kinematic feed-forward}}
        + k_v e_s + \hat W\sigma(\hat V e_s) + U_s,\qquad
    U_s = \hat\psi\,\mathrm{sw}(S),\qquad \tau = \bar B^{-1}\bar M_0(q)\, U

with the nominal ``Mbar_0`` (docs/model.md section 7.1: the torque needs some inertia
matrix) and ``k_v = 0`` for SMNN (eq. 21), ``k_v > 0`` for HSMNN (eq. 22).

*Kinematic feed-forward* (``kinematic_feedforward``, default True; our reading). By
eq. (17) the equivalent control is ``U_eq = Vdot_cd + lambda e_s + Mbar^-1 (Cbar eta + F
+ G + tau_d)``. Its first two terms are known signals, not model dynamics, so they are
added explicitly and the network only has to learn the unknown dynamics. False gives
the literal eq. (21)/(22), where the network must learn them too.
``model_feedforward`` (default False) also adds the nominal ``Mbar_0^-1 (Cbar_0 eta +
Gbar_0)``, i.e. ``tau += Bbar^-1 (Cbar_0 eta + Gbar_0)``; off by default because it makes
the controller a computed-torque law plus corrections.

Adaptation, eqs. (29)-(31) with the dimensions of docs/model.md section 5, ``sigma_v =
diag(-2 (u - m) sigma / c^2)``, ``sigma_m = -sigma_v``, ``sigma_c = diag(2 (u - m)^2 sigma
/ c^3)``:

.. math::

    \dot{\hat W} = \eta_1 S\sigma^T,\quad
    \dot{\hat V} = \eta_2(e_s S^T\hat W\sigma_v)^T,\quad
    \dot{\hat m} = \eta_3(S^T\hat W\sigma_m)^T,\quad
    \dot{\hat c} = \eta_4(S^T\hat W\sigma_c)^T,\quad
    \dot{\hat\psi} = \eta_5 S^T\mathrm{sw}(S)

Switching function ``sw``: ``"sgn"`` (the paper), ``"tanh"`` (``tanh(S/phi)``) or
``"sat"`` (``clip(S/phi, -1, 1)``, the default) with ``phi = boundary_layer``; the same
``sw`` is used in the psi law, so ``psi_dot >= 0`` in every case. Why not ``sgn`` by
default: at a 1 ms control period the sign term chatters at the sampling rate, ``|S|``
never reaches 0, so (31) makes ``psi`` grow without bound (HSMNN, nominal Case A, 12 s:
psi = 553 and a position error of 8e-3, rising). A boundary layer ends the chattering
only while the sampled loop gain ``psi dt / phi`` stays below ~1; since psi adapts,
``sampled_layer`` (default True) uses ``max(phi, psi dt)`` as the width, which keeps
that gain <= 1 and tends to ``phi`` as ``dt -> 0`` (without it, phi = 0.05 ends in a sampling-rate
oscillation in Case A: psi = 570 and an error of 1e-2 at 12 s).

Defaults (ours unless marked): eta1..eta5 = 50, 50, 10, 10, 40 (paper, Case B);
``hidden`` 10 with arms (net 6-10-6), 6 base-only (2-6-2, paper); ``lambda = 20`` s^-1,
``k_v = 10`` s^-1 (HSMNN), ``sat`` with ``phi = 0.1``. lambda = 2 (a first guess) is too
low; the network's only input is ``e_s``, so it cannot represent the configuration-dependent
gravity of the light distal arm links and acts as an adaptive bias; the residual leaves
``e_s ~ S s / (s + lambda)`` at the arms' 1 rad/s, i.e. a periodic floor on
``z_i1`` (max over the last 2 s of 12 s) of 3.5e-3 rad with lambda = 2 and 5.6e-4 with
lambda = 20 (nominal Case A). Case B converges either way (below 1e-4 at 8 s).

States and their integration: the surface integral, ``W, V, m, c`` and ``psi`` advance
once per control tick by forward Euler (see :mod:`~mmctrl.controllers.tracking`);
after each step the widths are projected to ``c >= c_min > 0``. The attributes ``W``,
``V``, ``m``, ``c`` and ``integral`` are views of the controller's state buffer, updated in
place (copy them to keep a snapshot); ``psi`` reads it. Initialisation:
``W, V, m`` uniform in ``+-init_scale`` from ``numpy.random.default_rng(seed)``,
``c = c_init``, ``psi = psi_init`` (0 in the paper), integral 0.

Lyapunov monitor: the computable part of the paper's ``V_a`` (eq. 32),
``V_b + S^T S / 2`` with ``V_b = V_kin + sum_j e_j^T Mbar0_jj e_j / 2`` (the e_v and
z_j2 terms); the weight-error terms need the unknown ideal weights and bound and are
left out, so this part is *not* guaranteed to be monotone.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from ..errors import DimensionError, ParameterError, shown
from ..kernels.layout import Layout
from ..kernels.ticks import common as tick
from ..kernels.ticks import smnn as smnn_tick
from ..model.dynamics import ReducedDynamics
from ..signals.reference import ReferenceSample
from . import saturation as sat
from ._params import choice, flag, gain, integer, number
from .base import Measurement
from .kinematic import KinematicOutput
from .tracking import (
    TrackingController,
    TrackingParams,
    Vec,
    frobenius,
    is_case_a,
    velocity_error_energy,
)

_crba = pin.crba

__all__ = ["SMNN", "SMNNParams", "SWITCHING", "rbf_layer", "switch"]

#: Switching functions of the robust term U_s (parameter ``switching``).
SWITCHING = ("sgn", "tanh", "sat")


def switch(S: np.ndarray, kind: str, boundary_layer: float) -> np.ndarray:
    """``sgn(S)``, ``tanh(S/phi)`` or ``sat(S/phi)`` element-wise.

    ``kind`` is ``"sgn"``, ``"tanh"`` or ``"sat"``; ``boundary_layer`` is phi > 0 (unused by
    ``sgn``).
    """
    if kind == "sgn":
        return np.sign(S)
    if kind == "tanh":
        return np.tanh(S / boundary_layer)
    if kind == "sat":
        return np.clip(S / boundary_layer, -1.0, 1.0)
    raise ParameterError(
        f"switching must be one of {', '.join(map(repr, SWITCHING))}, got {shown(kind)}"
    )


def rbf_layer(
    V: np.ndarray, m: np.ndarray, c: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hidden layer of eq. (19) at input ``x``: ``(sigma, sigma_v, sigma_m, sigma_c)``.

    The three derivative matrices are diagonal; their diagonals are returned
    (``sigma_v = -2 (u - m) sigma / c^2`` etc. with ``u = V x``).
    """
    d = V @ x - m
    c2 = c * c
    sigma = np.exp(-d * d / c2)
    sigma_v = -2.0 * d * sigma / c2
    sigma_c = 2.0 * d * d * sigma / (c2 * c)
    return sigma, sigma_v, -sigma_v, sigma_c


@dataclasses.dataclass(frozen=True, kw_only=True)
class SMNNParams(sat.SaturationParams, TrackingParams):
    """Parameters of SMNN (and, with ``k_v``, of HSMNN); see the module docstring.

    The saturation-aware fields (:class:`~.saturation.SaturationParams`: ``anti_windup``,
    ``effort_limit``, ``K_xi``, ``weight_bound``: the radius of each row of ``W``, None:
    ``2 a_i`` with ``a = |Mbar_0^-1 Bbar| E``) and ``psi_max``, the switching gain's bound
    (None: ``2 min(a)``); both infinite without effort limits.

    ``hidden = None`` gives 10 neurons with arms (Case A, net 6-10-6), 6 base-only
    (Case B, net 2-6-2). ``n_inputs`` / ``n_outputs`` may be given to assert the network
    size; both must equal the robot's reduced dimension n. ``lambda_`` (also accepted as
    ``lambda`` in a mapping) is the surface gain [1/s], scalar or one per coordinate.
    """

    aliases: ClassVar[dict[str, str]] = {"lambda": "lambda_"}

    lambda_: float | tuple[float, ...] = gain(20.0, tunable=(2.0, 200.0, "log"))
    eta1: float = number(50.0, tunable=(5.0, 500.0, "log"))
    eta2: float = number(50.0, tunable=(5.0, 500.0, "log"))
    eta3: float = number(10.0, tunable=(1.0, 100.0, "log"))
    eta4: float = number(10.0, tunable=(1.0, 100.0, "log"))
    eta5: float = number(40.0, tunable=(4.0, 400.0, "log"))
    hidden: int | None = integer(None, high="MAX_HIDDEN", optional=True)
    n_inputs: int | None = integer(None, optional=True)
    n_outputs: int | None = integer(None, optional=True)
    switching: str = choice("sat", SWITCHING)
    boundary_layer: float = number(0.1)  # [m/s, rad/s] phi of tanh / sat
    sampled_layer: bool = flag(True)  # widen phi to psi * dt when psi grows (see docs)
    init_scale: float = number(0.1, strict=False)  # half-width of W, V, m at start
    c_init: float = number(1.0)  # initial RBF widths
    c_min: float = number(0.1)  # widths are projected to c >= c_min
    psi_init: float = number(0.0, strict=False)  # initial bound estimate
    seed: int = integer(0, low=0)
    kinematic_feedforward: bool = flag(True)
    model_feedforward: bool = flag(False)
    psi_max: float | None = number(None, optional=True)

    def _check(self) -> None:
        super()._check()
        if self.c_init < self.c_min:
            raise ParameterError(
                f"{type(self).__name__}.c_init = {self.c_init:g} must be >= c_min = {self.c_min:g}"
            )

    def robot_defaults(self, nominal: ReducedDynamics) -> dict[str, Any]:
        return {**super().robot_defaults(nominal), "hidden": 10 if is_case_a(nominal) else 6}


class SMNN(TrackingController, name="smnn", params=SMNNParams, tick=smnn_tick.SPEC):
    """Sliding-mode NN controller, eq. (21): ``U = W sigma(V e_s) + psi sw(S)`` (+ feed-forward)."""

    params: SMNNParams
    #: the logged signals in the order of the numpy path's
    signal_order = (
        *("S", "psi", "U_nn", "U_s", "W_norm", "V_norm", "m_norm", "c_min", "layer", "xi"),
    )

    def _proportional_gain(self) -> np.ndarray:
        """``k_v`` of eq. (22); zero for SMNN."""
        return np.zeros(self.n)

    def _setup(self) -> None:
        p = self.params
        for what, given in (("n_inputs", p.n_inputs), ("n_outputs", p.n_outputs)):
            if given is not None and given != self.n:
                raise DimensionError(
                    f"{type(p).__name__}.{what} = {given} does not fit {self.robot.name}: "
                    f"expected {self.n} (its reduced dimension: {', '.join(self.robot.eta_names)})"
                )
        assert p.hidden is not None
        self.hidden = p.hidden
        self.lam = self._vector("lambda_", self.n, self.eta_description)
        self.k_v = self._proportional_gain()
        self._saturation_setup()

    def _saturation_setup(self) -> None:
        """The effort limits, ``Bbar`` and the projection bounds (:mod:`.saturation`)."""
        p = self.params
        self.effort = sat.effort_vector(p.effort_limit, self.n, f"actuator of {self.robot.name}")
        self.Bbar = np.array(self.nominal.Bbar, dtype=float)
        robot = self.robot
        Mbar0 = self.nominal.mass(robot.configuration(robot.neutral_coordinates()))
        a = sat.reachable(np.linalg.solve(Mbar0, self.Bbar), self.effort)
        self.weight_bound = np.full(self.n, p.weight_bound) if p.weight_bound else sat.MARGIN * a
        self.psi_max = p.psi_max if p.psi_max is not None else sat.MARGIN * float(np.min(a))

    def _dims(self) -> dict[str, int]:
        return {"hidden": self.hidden}

    def _layout(self, lay: Layout) -> None:
        p, n = self.params, self.n
        lay.set(tick.NHID, self.hidden)
        lay.set(tick.SWITCH, SWITCHING.index(p.switching))
        lay.set(
            tick.FLAGS,
            tick.SAMPLED_LAYER * p.sampled_layer
            + tick.KINEMATIC_FF * p.kinematic_feedforward
            + tick.MODEL_FF * p.model_feedforward
            + tick.ANTI_WINDUP * p.anti_windup,
        )
        bounds = [p.K_xi, self.psi_max, *self.weight_bound]
        lay.floats(
            tick.W_GV, np.concatenate([self.lam, self.k_v, self.effort, self.Bbar.ravel(), bounds])
        )
        self._no_bias = np.zeros(n)
        self._model_ff = p.model_feedforward

    @property
    def psi(self) -> float:
        """The adaptive bound estimate (eq. 31)."""
        return float(self._w[self._psi_at])

    @psi.setter
    def psi(self, value: float) -> None:
        self._w[self._psi_at] = value

    def _reset_states(self) -> None:
        # the states are views of the tick buffer (on the numpy path too), updated in place
        p = self.params
        rng = np.random.default_rng(p.seed)
        k, n, a = self.hidden, self.n, p.init_scale
        at = self._states  # the declared state segments (smnn_tick.SPEC.states)

        def view(name: str) -> np.ndarray:
            sl = at[name]
            return self._view(tick.W_X, sl.start, sl.stop - sl.start)

        self.xi = view("xi")
        self.integral = view("integral")
        self.W = view("W").reshape(n, k)
        self.V = view("V").reshape(k, n)
        self.m = view("m")
        self.c = view("c")
        self._psi_at = int(self._ip[tick.W_X]) + at["psi"].start
        self.W[...] = rng.uniform(-a, a, size=(n, k))
        self.V[...] = rng.uniform(-a, a, size=(k, n))
        self.m[...] = rng.uniform(-a, a, size=k)
        self.c[...] = p.c_init
        self.psi = float(p.psi_init)
        self.integral[...] = 0.0
        self.xi[...] = 0.0
        self._rates: (
            tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]
            | None
        ) = None
        self._ip[tick.RATES] = 0

    def _integrate(self, dt: float) -> None:
        if self._rates is None:
            return
        dI, dW, dV, dm, dc, dpsi, dxi = self._rates
        self.xi += dt * dxi
        self.integral += dt * dI
        self.W += dt * dW
        self.V += dt * dV
        self.m += dt * dm
        self.c[...] = np.maximum(self.c + dt * dc, self.params.c_min)
        self.psi = self.psi + dt * dpsi
        if self.params.anti_windup:  # projection (inactive inside the balls)
            for row, bound in zip(self.W, self.weight_bound.tolist()):
                sat.project_ball(row, bound)

    def _run_tick(self, dt: float, coords: Vec, eta: Vec, q: Vec, ref: Vec, out: Vec) -> None:
        # the base class's tick with its _tick_inputs written out (this runs once per control
        # step; the call and the argument tuple cost about 0.15 us of a 13 us Case B step)
        M = _crba(self._model, self._data, q)
        bias = self.nominal.bias(q, eta) if self._model_ff else self._no_bias
        if status := self._entry(self._ip, self._w, dt, coords, eta, ref, M, bias, out):
            self._check_status(status, out)

    def _control(
        self, dt: float | None, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, dict[str, np.ndarray | float], float]:
        p = self.params
        e_s = kin.e_s
        S = e_s + self.lam * self.integral
        sigma, sigma_v, sigma_m, sigma_c = rbf_layer(self.V, self.m, self.c, e_s)
        U_nn = self.W @ sigma
        layer = p.boundary_layer
        if dt is not None and p.sampled_layer:
            layer = max(layer, self.psi * dt)
        sw = switch(S, p.switching, layer)
        U_s_gain = self.psi
        U_s = U_s_gain * sw
        U = self.k_v * e_s + U_nn + U_s
        if p.kinematic_feedforward:
            U = U + kin.V_cd_dot + self.lam * e_s
        Mbar = self.nominal.mass(state.q)
        generalized = Mbar @ U
        if p.model_feedforward:
            generalized = generalized + self.nominal.bias(state.q, state.eta)
        tau = self.Bbar_inv @ generalized
        xi = self.xi.copy()
        z, dxi, clipped = S, np.zeros(self.n), False
        if p.anti_windup:  # the command saturated; z = S - xi drives the adaptation
            tau, dtau, clipped = sat.saturate(tau, self.effort)
            du = sat.saturation_deficit(Mbar, self.Bbar, dtau, clipped)
            z = S - xi
            dxi = -p.K_xi * xi - du

        back = self.W.T @ z  # (z^T W)^T, k entries
        self._rates = (
            np.zeros(self.n) if clipped else e_s,  # the surface's integral, clamped
            p.eta1 * np.outer(z, sigma),
            p.eta2 * np.outer(sigma_v * back, e_s),
            p.eta3 * sigma_m * back,
            p.eta4 * sigma_c * back,
            p.eta5 * float(z @ switch(z, p.switching, layer)),
            dxi,
        )
        if clipped and self.psi > self.psi_max:  # while the command saturates
            self.psi = self.psi_max
        lyap = kin.lyapunov + velocity_error_energy(e_s, Mbar, self.block_mask) + 0.5 * float(S @ S)
        signals: dict[str, np.ndarray | float] = {
            "S": S,
            "psi": U_s_gain,
            "U_nn": U_nn,
            "U_s": U_s,
            "W_norm": frobenius(self.W),
            "V_norm": frobenius(self.V),
            "m_norm": frobenius(self.m),
            "c_min": float(np.min(self.c)),
            "layer": layer,
            "xi": xi,
        }
        return tau, signals, lyap
