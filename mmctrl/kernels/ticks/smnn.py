"""The SMNN and HSMNN tick (eqs. 24-31): see :mod:`mmctrl.controllers.smnn`."""

from __future__ import annotations

import math

from ..layout import Segments
from ..sparse import matvec, reduce
from . import common as tick
from .common import (
    Vec,
    block_energy,
    kinematics,
    project_ball,
    saturate_command,
    saturation_deficit,
    sum_squares,
)

__all__ = ["SPEC", "smnn_tick", "switch_value"]

#: the SMNN tick's declaration: W_PAR holds these SMNNParams fields in this order; the
#: states (their rates at W_DX, the same layout) with ``c`` and ``psi`` last (the tick
#: integrates the segments before ``c`` in one loop, then clips ``c``)
SPEC = tick.Spec(
    "smnn_tick",
    parameters=("eta1", "eta2", "eta3", "eta4", "eta5", "boundary_layer", "c_min"),
    extras=Segments(("S", "n"), ("U_nn", "n"), ("U_s", "n"), ("xi", "n")),
    scalars=(*tick.SCALARS, "psi", "W_norm", "V_norm", "m_norm", "c_min", "layer"),
    states=Segments(
        ("xi", "n"),
        ("integral", "n"),
        ("W", "n * hidden"),
        ("V", "hidden * n"),
        ("m", "hidden"),
        ("c", "hidden"),
        ("psi", 1),
    ),
    scratch=Segments(
        ("sigma", "hidden"),
        ("sigma_v", "hidden"),
        ("sigma_c", "hidden"),
        ("back", "hidden"),
        ("sw", "n"),
        ("U", "n"),
        ("generalized", "n"),
        ("z", "n"),
        ("dtau", "n"),
        ("du", "n"),
        ("work", "n * n + n"),
    ),
)
P_ETA1, P_ETA2, P_ETA3, P_ETA4, P_ETA5, P_LAYER, P_CMIN = range(len(SPEC.parameters))
F_PSI, F_WNORM, F_VNORM, F_MNORM, F_CMIN, F_LAYER = range(len(tick.SCALARS), len(SPEC.scalars))
#: the own header slots (Spec): the offsets of S, U_nn, U_s, xi in ``out``, of the
#: states within W_X (and W_DX), of the scratch within W_TMP
O_S, O_UNN, O_US, O_XI = SPEC.out_slots.values()
X_XI, X_INTEGRAL, X_W, X_V, X_M, X_C, X_PSI = SPEC.state_slots.values()
T_SIG, T_SIGV, T_SIGC, T_BACK, T_SW, T_U, T_GEN, T_Z, T_DTAU, T_DU, T_WORK = (
    SPEC.scratch_slots.values()
)


def switch_value(kind: int, S: float, layer: float) -> float:
    """``sw(S)`` of the switching term (``kind``: :data:`~.common.SAT`, ``TANH`` or ``SGN``;
    ``layer``: the boundary layer phi); :func:`mmctrl.controllers.smnn.switch` per entry."""
    if kind == tick.SAT:
        y = S / layer
        if y < -1.0:
            y = -1.0
        elif y > 1.0:
            y = 1.0
        return y
    if kind == tick.TANH:
        return math.tanh(S / layer)
    if S > 0.0:
        return 1.0
    if S < 0.0:
        return -1.0
    if S == 0.0:
        return 0.0
    return S  # NaN, as np.sign


def smnn_tick(
    ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, M: Vec, bias: Vec, out: Vec
) -> int:
    """The SMNN / HSMNN tick (see :mod:`.smnn`): Euler step of the states, then eq. (21)/(22).

    ``dt < 0`` on the first tick after a reset. States in ``w`` at ``W_X`` (rates at
    ``W_DX``, same layout): the auxiliary state xi (n), the surface integral (n), ``W``
    (n x k), ``V`` (k x n), ``m``, ``c`` (k each), ``psi``. With ``ANTI_WINDUP`` in
    ``FLAGS`` the torque is saturated, xi filters the deficit, ``S - xi`` drives (29)-(31),
    the integral and (above ``psi_max``) psi are held while saturated
    (:mod:`mmctrl.controllers.saturation`). ``M``: crba at q; ``bias``: the reduced
    ``Cbar eta + Gbar`` (read only with ``model_feedforward``). ``out`` extras: S, U_nn,
    U_s, xi (n each); scalars: V_kin, lyapunov, psi, W_norm, V_norm, m_norm, c_min, layer.
    ``ip``: the tick's :data:`~.common.TICK` header and index maps; ``coords`` (nv): the
    measured coordinates; ``ref``: the reference row.
    """
    n, k = ip[tick.N], ip[tick.NHID]
    x0, d0 = ip[tick.W_X], ip[tick.W_DX]
    oI, dI = x0 + ip[X_INTEGRAL], d0 + ip[X_INTEGRAL]
    oW, dW = x0 + ip[X_W], d0 + ip[X_W]
    oV, dV = x0 + ip[X_V], d0 + ip[X_V]
    om, dm = x0 + ip[X_M], d0 + ip[X_M]
    oc, dc = x0 + ip[X_C], d0 + ip[X_C]
    ops, dps = x0 + ip[X_PSI], d0 + ip[X_PSI]
    oxi, dxi = x0 + ip[X_XI], d0 + ip[X_XI]
    par = ip[tick.W_PAR]
    flags = ip[tick.FLAGS]
    aw = (flags & tick.ANTI_WINDUP) != 0
    gv = ip[tick.W_GV]  # lambda, k_v, E (n each), Bbar (n x n), K_xi, psi_max, W_max (n)
    lim, bb = gv + 2 * n, gv + 3 * n
    K_xi, psi_max, wmax = w[bb + n * n], w[bb + n * n + 1], bb + n * n + 2
    if dt >= 0.0 and ip[tick.RATES] == 1:
        for i in range(ip[X_C]):  # the segments before c: xi, integral, W, V, m
            w[x0 + i] = w[x0 + i] + dt * w[d0 + i]
        c_min = w[par + P_CMIN]
        for j in range(k):
            cj = w[oc + j] + dt * w[dc + j]
            if cj < c_min:
                cj = c_min
            w[oc + j] = cj
        w[ops] = w[ops] + dt * w[dps]
        if aw:  # projection: each row of W onto its ball (inactive inside)
            for i in range(n):
                project_ball(w, oW + i * k, k, w[wmax + i])
    status = kinematics(ip, w, dt, coords, eta, ref, out)
    if status != tick.OK:
        return status
    oes, ovd = ip[tick.O_ES], ip[tick.O_VD]
    oS, of = ip[O_S], ip[tick.O_F]
    oU, oUs = ip[O_UNN], ip[O_US]
    t0 = ip[tick.W_TMP]  # sigma, sigma_v, sigma_c, back (k each), sw, U, generalized (n each)
    sg, sv, sc, bk = t0 + ip[T_SIG], t0 + ip[T_SIGV], t0 + ip[T_SIGC], t0 + ip[T_BACK]
    sw, uu, gen = t0 + ip[T_SW], t0 + ip[T_U], t0 + ip[T_GEN]
    tz, tdt, tdu, work = t0 + ip[T_Z], t0 + ip[T_DTAU], t0 + ip[T_DU], t0 + ip[T_WORK]
    ss = 0.0
    for i in range(n):  # sliding surface, eq. (14)
        S = out[oes + i] + w[gv + i] * w[oI + i]
        out[oS + i] = S
        ss += S * S
    for j in range(k):  # RBF layer, eq. (19)
        acc = 0.0
        for i in range(n):
            acc += w[oV + j * n + i] * out[oes + i]
        d = acc - w[om + j]
        cj = w[oc + j]
        c2 = cj * cj
        sig = math.exp(-d * d / c2)
        w[sg + j] = sig
        w[sv + j] = -2.0 * d * sig / c2
        w[sc + j] = 2.0 * d * d * sig / (c2 * cj)
    for i in range(n):  # U_nn = W sigma
        acc = 0.0
        for j in range(k):
            acc += w[oW + i * k + j] * w[sg + j]
        out[oU + i] = acc
    psi = w[ops]
    layer = w[par + P_LAYER]
    if dt >= 0.0 and (flags & tick.SAMPLED_LAYER) != 0:
        wide = psi * dt
        if wide > layer:
            layer = wide
    kind = ip[tick.SWITCH]
    for i in range(n):
        y = switch_value(kind, out[oS + i], layer)
        w[sw + i] = y
        out[oUs + i] = psi * y
    for i in range(n):
        es = out[oes + i]
        U = w[gv + n + i] * es + out[oU + i] + out[oUs + i]
        if (flags & tick.KINEMATIC_FF) != 0:
            U = U + out[ovd + i] + w[gv + i] * es
        w[uu + i] = U
    mb = ip[tick.W_MBAR]
    reduce(M, True, ip, w, w, mb)
    matvec(w, mb, n, w, uu, w, gen)
    if (flags & tick.MODEL_FF) != 0:
        for i in range(n):
            w[gen + i] = w[gen + i] + bias[i]
    matvec(w, ip[tick.W_BINV], n, w, gen, out, 0)
    oxo = ip[O_XI]
    for i in range(n):
        out[oxo + i] = w[oxi + i]
    clipped = False
    if aw:  # the command saturated, the deficit through the model (controllers.saturation)
        clipped = saturate_command(out, n, w, lim, tdt)
        if clipped:
            if saturation_deficit(w, mb, bb, tdt, n, work, tdu) != tick.OK:
                return tick.SINGULAR
        else:
            for i in range(n):
                w[tdu + i] = 0.0
        for i in range(n):  # z = S - xi drives the adaptation; xi' = -K_xi xi - du
            w[tz + i] = out[oS + i] - w[oxi + i]
            w[dxi + i] = -K_xi * w[oxi + i] - w[tdu + i]
    else:
        for i in range(n):
            w[tz + i] = out[oS + i]
    # rates of eqs. (29)-(31) for the next tick, driven by z (S when nothing saturated)
    eta1, eta2, eta3 = w[par + P_ETA1], w[par + P_ETA2], w[par + P_ETA3]
    eta4, eta5 = w[par + P_ETA4], w[par + P_ETA5]
    for j in range(k):  # back = W^T z
        acc = 0.0
        for i in range(n):
            acc += w[oW + i * k + j] * w[tz + i]
        w[bk + j] = acc
    s_sw = 0.0
    for i in range(n):
        w[dI + i] = 0.0 if clipped else out[oes + i]  # clamped while the command saturates
        z = w[tz + i]
        s_sw += z * switch_value(kind, z, layer)
        for j in range(k):
            w[dW + i * k + j] = eta1 * (z * w[sg + j])
    for j in range(k):
        row = w[sv + j] * w[bk + j]
        for i in range(n):
            w[dV + j * n + i] = eta2 * (row * out[oes + i])
        w[dm + j] = eta3 * -w[sv + j] * w[bk + j]
        w[dc + j] = eta4 * w[sc + j] * w[bk + j]
    w[dps] = eta5 * s_sw
    if clipped and w[ops] > psi_max:  # while the command saturates, psi <= psi_max
        w[ops] = psi_max
    ip[tick.RATES] = 1
    c_low = w[oc]  # np.min: NaN propagates
    for j in range(1, k):
        cj = w[oc + j]
        if cj != cj:
            c_low = cj
            break
        if cj < c_low:
            c_low = cj
    out[of + tick.F_LYAP] = out[of + tick.F_VKIN] + block_energy(ip, w, mb, out, oes) + 0.5 * ss
    out[of + F_PSI] = psi
    out[of + F_WNORM] = math.sqrt(sum_squares(w, oW, n * k))
    out[of + F_VNORM] = math.sqrt(sum_squares(w, oV, k * n))
    out[of + F_MNORM] = math.sqrt(sum_squares(w, om, k))
    out[of + F_CMIN] = c_low
    out[of + F_LAYER] = layer
    return tick.OK
