"""The CTC tick (computed torque on the reduced model): see :mod:`mmctrl.controllers.ctc`."""

from __future__ import annotations

from ..layout import Segments
from ..sparse import lift, matvec, project
from .common import F_LYAP, O_ES, O_F, O_VD, OK, TICK, W_BINV, W_GV, W_TMP, N, Vec, kinematics

__all__ = ["HEADER", "SCRATCH", "SCRATCH_SLOTS", "ctc_accel", "ctc_torque"]

#: the scratch at W_TMP: u (n), then ``S^T tau_joint`` (n)
SCRATCH = Segments(("u", "n"), ("projected", "n"))
#: the tick's header slots after TICK: the offsets of the scratch within W_TMP
HEADER = ("T_U", "T_PROJ")
T_U, T_PROJ = range(len(TICK), len(TICK) + len(HEADER))
SCRATCH_SLOTS = {"u": T_U, "projected": T_PROJ}


def ctc_accel(
    ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, v: Vec, a: Vec, out: Vec
) -> int:
    """CTC, part 1: kinematics, ``u = Vdot_cd + K4 e_s``, ``v = S eta`` and ``a = S u``.

    ``dt`` is not used (CTC has no states): the ticks all take the same leading arguments.

    The caller then evaluates ``pin.rnea(q, v, a) = M S u + C S eta + g``, whose projection
    ``S^T`` is ``Mbar u + Cbar eta + Gbar`` (``Sdot = 0``): one Pinocchio call instead of
    crba, nonLinearEffects and a matrix product. ``out`` scalars: V_kin, lyapunov.
    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer; ``coords`` (nv), ``eta`` (n): the measured state; ``ref``: the
    reference row.
    """
    status = kinematics(ip, w, coords, eta, ref, out)
    if status != OK:
        return status
    n, oes, ovd = ip[N], ip[O_ES], ip[O_VD]
    gv, u = ip[W_GV], ip[W_TMP] + ip[T_U]
    ss = 0.0
    for i in range(n):
        es = out[oes + i]
        w[u + i] = out[ovd + i] + w[gv + i] * es
        ss += es * es
    lift(eta, 0, ip, w, v, 0)
    lift(w, u, ip, w, a, 0)
    out[ip[O_F] + F_LYAP] = 0.5 * ss
    return OK


def ctc_torque(ip: Vec, w: Vec, tau_joint: Vec, out: Vec) -> int:
    """CTC, part 2: ``tau = Bbar^-1 S^T tau_joint`` into ``out[:n]``.

    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its float64 buffer.
    """
    n, t = ip[N], ip[W_TMP] + ip[T_PROJ]
    project(tau_joint, ip, w, w, t)
    matvec(w, ip[W_BINV], n, w, t, out, 0)
    return OK
