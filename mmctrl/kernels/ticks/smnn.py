"""The SMNN and HSMNN tick (eqs. 24-31): see :mod:`mmctrl.controllers.smnn`."""

from __future__ import annotations

import math

from ..sparse import matvec, reduce
from .common import (
    FLAGS,
    KINEMATIC_FF,
    MODEL_FF,
    NARM,
    NHID,
    O_F,
    O_X,
    OK,
    RATES,
    SAMPLED_LAYER,
    SAT,
    SWITCH,
    TANH,
    W_BINV,
    W_DX,
    W_GV,
    W_MBAR,
    W_PAR,
    W_TMP,
    W_X,
    N,
    Vec,
    block_energy,
    kinematics,
    sum_squares,
)

__all__ = ["PARAMETERS", "smnn_tick"]

#: the W_PAR segment: these SMNNParams fields, in this order
PARAMETERS = ("eta1", "eta2", "eta3", "eta4", "eta5", "boundary_layer", "c_min")
P_ETA1, P_ETA2, P_ETA3, P_ETA4, P_ETA5, P_LAYER, P_CMIN = range(len(PARAMETERS))


def smnn_tick(
    ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, M: Vec, bias: Vec, out: Vec
) -> int:
    """The SMNN / HSMNN tick (see :mod:`.smnn`): Euler step of the states, then eq. (21)/(22).

    ``dt < 0`` on the first tick after a reset. States in ``w`` at ``W_X`` (rates at
    ``W_DX``, same layout): the surface integral (n), ``W`` (n x k), ``V`` (k x n), ``m``,
    ``c`` (k each), ``psi``. ``M``: crba at q; ``bias``: the reduced ``Cbar eta + Gbar``
    (read only with ``model_feedforward``). ``out`` extras: S, U_nn, U_s (n each); scalars:
    V_kin, lyapunov, psi, W_norm, V_norm, m_norm, c_min, layer. ``ip``: the tick's
    :data:`~.common.TICK` header and index maps; ``coords`` (nv): the measured coordinates;
    ``ref``: the reference row.
    """
    n, narm, k = ip[N], ip[NARM], ip[NHID]
    oI, dI = ip[W_X], ip[W_DX]
    oW = oI + n
    oV = oW + n * k
    om = oV + k * n
    oc = om + k
    ops = oc + k
    par = ip[W_PAR]
    if dt >= 0.0 and ip[RATES] == 1:
        for i in range(ops - oI - k):  # integral, W, V, m
            w[oI + i] = w[oI + i] + dt * w[dI + i]
        c_min = w[par + P_CMIN]
        for j in range(k):
            cj = w[oc + j] + dt * w[dI + oc - oI + j]
            if cj < c_min:
                cj = c_min
            w[oc + j] = cj
        w[ops] = w[ops] + dt * w[dI + ops - oI]
    status = kinematics(ip, w, coords, eta, ref, out)
    if status != OK:
        return status
    oes = n + 3 + narm
    ovd = oes + 2 * n
    oS, of = ip[O_X], ip[O_F]
    oU, oUs = oS + n, oS + 2 * n
    gv = ip[W_GV]  # lambda (n) then k_v (n)
    sg = ip[W_TMP]  # sigma, sigma_v, sigma_c, back (k each), sw, U, generalized (n each)
    sv = sg + k
    sc = sv + k
    bk = sc + k
    sw = bk + k
    uu = sw + n
    gen = uu + n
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
    flags = ip[FLAGS]
    psi = w[ops]
    layer = w[par + P_LAYER]
    if dt >= 0.0 and (flags & SAMPLED_LAYER) != 0:
        wide = psi * dt
        if wide > layer:
            layer = wide
    kind = ip[SWITCH]
    s_sw = 0.0
    for i in range(n):
        S = out[oS + i]
        if kind == SAT:
            y = S / layer
            if y < -1.0:
                y = -1.0
            elif y > 1.0:
                y = 1.0
        elif kind == TANH:
            y = math.tanh(S / layer)
        elif S > 0.0:
            y = 1.0
        elif S < 0.0:
            y = -1.0
        elif S == 0.0:
            y = 0.0
        else:
            y = S  # NaN, as np.sign
        w[sw + i] = y
        s_sw += S * y
        out[oUs + i] = psi * y
    for i in range(n):
        es = out[oes + i]
        U = w[gv + n + i] * es + out[oU + i] + out[oUs + i]
        if (flags & KINEMATIC_FF) != 0:
            U = U + out[ovd + i] + w[gv + i] * es
        w[uu + i] = U
    mb = ip[W_MBAR]
    reduce(M, True, ip, w, w, mb)
    matvec(w, mb, n, w, uu, w, gen)
    if (flags & MODEL_FF) != 0:
        for i in range(n):
            w[gen + i] = w[gen + i] + bias[i]
    matvec(w, ip[W_BINV], n, w, gen, out, 0)
    # rates of eqs. (29)-(31) for the next tick
    eta1, eta2, eta3 = w[par + P_ETA1], w[par + P_ETA2], w[par + P_ETA3]
    eta4, eta5 = w[par + P_ETA4], w[par + P_ETA5]
    for j in range(k):  # back = W^T S
        acc = 0.0
        for i in range(n):
            acc += w[oW + i * k + j] * out[oS + i]
        w[bk + j] = acc
    for i in range(n):
        w[dI + i] = out[oes + i]
        S = out[oS + i]
        for j in range(k):
            w[dI + oW - oI + i * k + j] = eta1 * (S * w[sg + j])
    for j in range(k):
        row = w[sv + j] * w[bk + j]
        for i in range(n):
            w[dI + oV - oI + j * n + i] = eta2 * (row * out[oes + i])
        w[dI + om - oI + j] = eta3 * -w[sv + j] * w[bk + j]
        w[dI + oc - oI + j] = eta4 * w[sc + j] * w[bk + j]
    w[dI + ops - oI] = eta5 * s_sw
    ip[RATES] = 1
    c_low = w[oc]  # np.min: NaN propagates
    for j in range(1, k):
        cj = w[oc + j]
        if cj != cj:
            c_low = cj
            break
        if cj < c_low:
            c_low = cj
    out[of + 1] = out[of] + block_energy(ip, w, mb, out, oes) + 0.5 * ss
    out[of + 2] = psi
    out[of + 3] = math.sqrt(sum_squares(w, oW, n * k))
    out[of + 4] = math.sqrt(sum_squares(w, oV, k * n))
    out[of + 5] = math.sqrt(sum_squares(w, om, k))
    out[of + 6] = c_low
    out[of + 7] = layer
    return OK
