"""The NN tick (Lewis-style RBF compensation): see :mod:`mmctrl.controllers.nn`."""

from __future__ import annotations

import math

from ..layout import Segments
from ..sparse import matvec, reduce
from . import common as tick
from .common import (
    Vec,
    kinematics,
    project_ball,
    saturate_command,
    saturation_deficit,
    sum_squares,
)

__all__ = ["SPEC", "nn_tick"]

#: the NN tick's declaration: W_PAR holds these NNParams fields in this order; the states
#: xi (n, the auxiliary state of controllers.saturation), W (hidden x n) then V (n_x x
#: hidden), their rates at W_DX in the same layout
SPEC = tick.Spec(
    "nn_tick",
    parameters=("F", "G", "kappa", "Z_M", "adapt_step", "robust_step"),
    extras=Segments(("f_hat", "n"), ("xi", "n")),
    scalars=(*tick.SCALARS, "W_norm", "V_norm"),
    states=Segments(("xi", "n"), ("W", "hidden * n"), ("V", "n_x * hidden")),
    scratch=Segments(
        ("x", "n_x"),
        ("h", "hidden"),
        ("sigma", "hidden"),
        ("dsigma", "hidden"),
        ("We", "hidden"),
        ("tau_bar", "n"),
        ("e_a", "n"),
        ("dtau", "n"),
        ("du", "n"),
        ("work", "n * n + n"),
    ),
)
P_F, P_G, P_KAPPA, P_ZM, P_STEP, P_RSTEP = range(len(SPEC.parameters))
F_WNORM, F_VNORM = range(len(tick.SCALARS), len(SPEC.scalars))
#: the own header slots (Spec): the offset of f_hat in ``out``, of the states
#: within W_X (and W_DX), of the scratch within W_TMP
O_FHAT, O_XI = SPEC.out_slots.values()
X_XI, X_W, X_V = SPEC.state_slots.values()
T_X, T_H, T_SIG, T_DSIG, T_WE, T_TAU, T_EA, T_DTAU, T_DU, T_WORK = SPEC.scratch_slots.values()


def nn_tick(ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, M: Vec, out: Vec) -> int:
    """The Fierro-Lewis NN tick (see :mod:`.nn`): Euler step of W, V, then the control law.

    ``dt < 0`` on the first tick after a reset (nothing to integrate). States in ``w``:
    ``xi`` (n), ``W`` (hidden x n) then ``V`` (n_x x hidden), row-major; their rates follow
    at ``W_DX``. With ``ANTI_WINDUP`` in ``FLAGS`` the torque is saturated, ``xi`` filters
    the deficit and ``e_s - xi`` drives the adaptation (:mod:`mmctrl.controllers.saturation`).
    ``out`` extras: f_hat, xi (n each); scalars: V_kin, lyapunov, W_norm, V_norm.
    ``ip``: the tick's :data:`~.common.TICK` header and index maps; ``coords`` (nv),
    ``eta`` (n): the measured state; ``ref``: the reference row; ``M``: crba at q.
    """
    n, hid, nx = ip[tick.N], ip[tick.NHID], ip[tick.NX]
    oW, dW = ip[tick.W_X] + ip[X_W], ip[tick.W_DX] + ip[X_W]
    oV, dV = ip[tick.W_X] + ip[X_V], ip[tick.W_DX] + ip[X_V]
    oxi, dxi = ip[tick.W_X] + ip[X_XI], ip[tick.W_DX] + ip[X_XI]
    aw = (ip[tick.FLAGS] & tick.ANTI_WINDUP) != 0
    gv = ip[tick.W_GV]  # K4, E (n each), Bbar (n x n), K_xi, W_max, K_Z, Mbar0_ii (n each)
    lim, bb = gv + n, gv + 2 * n
    K_xi, W_max = w[bb + n * n], w[bb + n * n + 1]
    kz = bb + n * n + 2
    m0 = kz + n
    par = ip[tick.W_PAR]
    F = w[par + P_F]
    if dt >= 0.0 and ip[tick.RATES] == 1:
        for i in range(n):  # xi
            w[oxi + i] = w[oxi + i] + dt * w[dxi + i]
        step = w[par + P_STEP]
        for i in range(n):  # W's column i at F Gamma_i (controllers.nn: NN.step_scale)
            g = 1.0
            if dt > 0.0:
                g = min(1.0, step * w[m0 + i] / (F * hid * dt * dt))
            for j in range(hid):
                k = j * n + i
                w[oW + k] = w[oW + k] + dt * (w[dW + k] * g)
        for i in range(nx * hid):  # V
            w[oV + i] = w[oV + i] + dt * w[dV + i]
        if aw:  # projection of W onto its ball (inactive inside)
            project_ball(w, oW, hid * n, W_max)
    status = kinematics(ip, w, dt, coords, eta, ref, out)
    if status != tick.OK:
        return status
    oes, ovc = ip[tick.O_ES], ip[tick.O_VC]
    ox, of = ip[O_FHAT], ip[tick.O_F]
    G, kappa = w[par + P_G], w[par + P_KAPPA]
    Z_M = w[par + P_ZM]
    t0 = ip[tick.W_TMP]  # x (n_x), h, sig, dsig, W e (hidden each), tau_bar (n)
    x, h, sg, ds = t0 + ip[T_X], t0 + ip[T_H], t0 + ip[T_SIG], t0 + ip[T_DSIG]
    we, tb = t0 + ip[T_WE], t0 + ip[T_TAU]
    ea, tdt, tdu, work = t0 + ip[T_EA], t0 + ip[T_DTAU], t0 + ip[T_DU], t0 + ip[T_WORK]
    for i in range(n):
        w[x + i] = eta[i]
    for i in range(2 * n):  # V_cd then V_cd_dot (adjacent in out)
        w[x + n + i] = out[ovc + i]
    w[x + nx - 1] = 1.0
    for j in range(hid):
        acc = 0.0
        for i in range(nx):
            acc += w[oV + i * hid + j] * w[x + i]
        w[h + j] = acc
        sig = 0.5 * (1.0 + math.tanh(0.5 * acc))
        w[sg + j] = sig
        w[ds + j] = sig * (1.0 - sig)
    for i in range(n):
        acc = 0.0
        for j in range(hid):
            acc += w[oW + j * n + i] * w[sg + j]
        out[ox + i] = acc
    W_norm = math.sqrt(sum_squares(w, oW, hid * n))
    V_norm = math.sqrt(sum_squares(w, oV, nx * hid))
    Z_norm = math.sqrt(W_norm * W_norm + V_norm * V_norm)
    Z_sum = Z_norm + Z_M
    rstep = w[par + P_RSTEP]
    for i in range(n):
        e = out[oes + i]
        robust = w[kz + i] * Z_sum
        if dt > 0.0:  # within one tick's stable step (NNParams.robust_step)
            robust = min(robust, rstep * w[m0 + i] / dt)
        w[tb + i] = out[ox + i] + w[gv + i] * e + robust * e
    matvec(w, ip[tick.W_BINV], n, w, tb, out, 0)
    mb = ip[tick.W_MBAR]
    reduce(M, True, ip, w, w, mb)
    oxo = ip[O_XI]
    for i in range(n):
        out[oxo + i] = w[oxi + i]
    if aw:  # the command saturated, the deficit through the model (controllers.saturation)
        if saturate_command(out, n, w, lim, tdt):
            if saturation_deficit(w, mb, bb, tdt, n, work, tdu) != tick.OK:
                return tick.SINGULAR
        else:
            for i in range(n):
                w[tdu + i] = 0.0
        for i in range(n):  # e_s - xi drives the adaptation; xi' = -K_xi,i xi - du
            w[ea + i] = out[oes + i] - w[oxi + i]
            g = 1.0  # K_xi,i = max(K_xi, sqrt(F Gamma_i hidden / Mbar0_ii)) (NN.xi_rate)
            if dt > 0.0:
                g = min(1.0, w[par + P_STEP] * w[m0 + i] / (F * hid * dt * dt))
            kx = max(K_xi, math.sqrt(F * g * hid / w[m0 + i]))
            w[dxi + i] = -kx * w[oxi + i] - w[tdu + i]
    else:
        for i in range(n):
            w[ea + i] = out[oes + i]
    ee = 0.0  # e-modification with the measured error |e_s| (not e_s - xi)
    for i in range(n):
        e = out[oes + i]
        ee += e * e
    ke = kappa * math.sqrt(ee)
    for j in range(hid):
        acc = 0.0
        lead = w[sg + j] - w[ds + j] * w[h + j]
        for i in range(n):
            e = w[ea + i]
            acc += w[oW + j * n + i] * e
            w[dW + j * n + i] = F * (lead * e - ke * w[oW + j * n + i])
        w[we + j] = w[ds + j] * acc
    for i in range(nx):
        xi = w[x + i]
        for j in range(hid):
            w[dV + i * hid + j] = G * (xi * w[we + j] - ke * w[oV + i * hid + j])
    ip[tick.RATES] = 1
    quad = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += w[mb + i * n + j] * out[oes + j]
        quad += out[oes + i] * row
    out[of + tick.F_LYAP] = out[of + tick.F_VKIN] + 0.5 * quad
    out[of + F_WNORM] = W_norm
    out[of + F_VNORM] = V_norm
    return tick.OK
