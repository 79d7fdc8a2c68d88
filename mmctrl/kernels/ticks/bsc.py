"""The BSC tick (backstepping, eqs. 11-12): see :mod:`mmctrl.controllers.bsc`."""

from __future__ import annotations

from ..layout import Segments
from ..sparse import lift, matvec, project, reduce
from . import common as tick
from .common import Vec, block_energy, coupling, kinematics, solve_block

__all__ = ["SPEC", "bsc_kinematics", "bsc_torque"]

#: the BSC tick's declaration: the scratch at W_TMP, c(e), the commanded accelerations a,
#: Gbar, the block right-hand side (up to n) and the elimination workspace (up to n*n)
SPEC = tick.Spec(
    "bsc_kinematics",
    "bsc_torque",
    scratch=Segments(("c", 2), ("a", "n"), ("Gbar", "n"), ("rhs", "n"), ("work", "n * n")),
)
#: the own header slots (Spec): the offsets of the scratch within W_TMP
T_C, T_A, T_GBAR, T_RHS, T_WORK = SPEC.scratch_slots.values()


def bsc_kinematics(
    ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, v: Vec, out: Vec
) -> int:
    """BSC, part 1: kinematics, the cross term c(e) and ``v = S eta`` (for the Coriolis matrix).

    ``dt``: the time since the previous tick [s] (the command filter's step; BSC has no
    states of its own).
    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer; ``coords`` (nv), ``eta`` (n): the measured state; ``ref``: the
    reference row; ``v`` (nv): written; ``out``: the tick's output vector (:mod:`.common`).
    """
    status = kinematics(ip, w, dt, coords, eta, ref, out)
    if status != tick.OK:
        return status
    coupling(ip, w, out, ip[tick.W_TMP] + ip[T_C])
    lift(eta, 0, ip, w, v, 0)
    return tick.OK


def bsc_torque(ip: Vec, w: Vec, eta: Vec, M: Vec, C: Vec, g: Vec, out: Vec) -> int:
    """BSC, part 2, eqs. (11)-(12) as block acceleration commands (see :mod:`.bsc`).

    ``M``, ``C``, ``g``: Pinocchio's crba, Coriolis matrix and gravity at ``(q, S eta)``.
    ``out`` scalars: V_kin, lyapunov (``V_b``). Returns :data:`SINGULAR` when a diagonal
    block of ``Mbar`` is singular (where ``np.linalg.solve`` raises).
    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer (after :func:`bsc_kinematics`).
    """
    n, oz, oes, ovd = ip[tick.N], ip[tick.O_Z1], ip[tick.O_ES], ip[tick.O_VD]
    mb, cb = ip[tick.W_MBAR], ip[tick.W_CBAR]
    t0 = ip[tick.W_TMP]  # c(e), a, Gbar, rhs, workspace (SCRATCH)
    cpl, acc_, gbar = t0 + ip[T_C], t0 + ip[T_A], t0 + ip[T_GBAR]
    rhs, work = t0 + ip[T_RHS], t0 + ip[T_WORK]
    gv = ip[tick.W_GV]  # K4 (2) then K_b (n_arm)
    sub, nsub = ip[tick.I_SUB], ip[tick.NSUB]
    idx0 = sub + nsub + 1
    reduce(M, True, ip, w, w, mb)
    reduce(C, False, ip, w, w, cb)
    project(g, ip, w, w, gbar)
    cross = (ip[tick.FLAGS] & tick.CROSS_TERM) != 0
    for s in range(nsub):
        p0, p1 = ip[sub + s], ip[sub + s + 1]
        m = p1 - p0
        for r in range(m):
            i = ip[idx0 + p0 + r]
            cz = 0.0
            for c in range(m):
                j = ip[idx0 + p0 + c]
                z = out[oes + j] if s == 0 else -out[oes + j]
                cz += w[cb + i * n + j] * z
            if s == 0:  # base, eq. (11): K4 e_v + Cbar_vv e_v (+ c(e))
                val = w[gv + r] * out[oes + i] + cz
                if cross:
                    val = val + w[cpl + r]
            else:  # arm, eq. (12): z1 + K_b z2 + Cbar_ii z2
                val = out[oz + i - 2] + w[gv + i] * -out[oes + i] + cz
            w[rhs + r] = val
        status = solve_block(w, mb, n, ip, idx0 + p0, m, rhs, work)
        if status != tick.OK:
            return status
        for r in range(m):
            i = ip[idx0 + p0 + r]
            if s == 0:
                w[acc_ + i] = out[ovd + i] + w[rhs + r]
            else:
                w[acc_ + i] = out[ovd + i] - w[rhs + r]
    lyap = out[ip[tick.O_F] + tick.F_VKIN] + block_energy(ip, w, mb, out, oes)
    if (ip[tick.FLAGS] & tick.INTERACTION) == 0:  # Mbar * mask, Cbar * mask
        sid = ip[tick.I_SID]
        for i in range(n):
            for j in range(n):
                f = 1.0 if ip[sid + i] == ip[sid + j] else 0.0
                w[mb + i * n + j] = w[mb + i * n + j] * f
                w[cb + i * n + j] = w[cb + i * n + j] * f
    for i in range(n):
        ma = 0.0
        for j in range(n):
            ma += w[mb + i * n + j] * w[acc_ + j]
        ce = 0.0
        for j in range(n):
            ce += w[cb + i * n + j] * eta[j]
        w[rhs + i] = ma + ce + w[gbar + i]
    matvec(w, ip[tick.W_BINV], n, w, rhs, out, 0)
    out[ip[tick.O_F] + tick.F_LYAP] = lyap
    return tick.OK
