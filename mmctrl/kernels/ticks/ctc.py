"""The CTC tick (computed torque on the reduced model): see :mod:`mmctrl.controllers.ctc`."""

from __future__ import annotations

from ..layout import Segments
from ..sparse import lift, matvec, project
from . import common as tick
from .common import Vec, velocity_task

__all__ = ["SPEC", "ctc_accel", "ctc_torque"]

#: the CTC tick's declaration: the scratch at W_TMP, u (n) then ``S^T tau_joint`` (n)
SPEC = tick.Spec("ctc_accel", "ctc_torque", scratch=Segments(("u", "n"), ("projected", "n")))
#: the own header slots (Spec): the offsets of the scratch within W_TMP
T_U, T_PROJ = SPEC.scratch_slots.values()


def ctc_accel(
    ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, v: Vec, a: Vec, out: Vec
) -> int:
    """CTC, part 1: kinematics, ``u = Vdot_cd + K4 e_s``, ``v = S eta`` and ``a = S u``.

    ``dt``: the time since the previous tick [s] (the command filter's step; CTC has no
    states of its own).

    The caller then evaluates ``pin.rnea(q, v, a) = M S u + C S eta + g``, whose projection
    ``S^T`` is ``Mbar u + Cbar eta + Gbar`` (``Sdot = 0``): one Pinocchio call instead of
    crba, nonLinearEffects and a matrix product. ``out`` scalars: V_kin, lyapunov.
    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer; ``coords`` (nv), ``eta`` (n): the measured state; ``ref``: the
    reference row.
    """
    u = ip[tick.W_TMP] + ip[T_U]
    status = velocity_task(ip, w, dt, coords, eta, ref, out, u)
    if status != tick.OK:
        return status
    lift(eta, 0, ip, w, v, 0)
    lift(w, u, ip, w, a, 0)
    return tick.OK


def ctc_torque(ip: Vec, w: Vec, tau_joint: Vec, out: Vec) -> int:
    """CTC, part 2: ``tau = Bbar^-1 S^T tau_joint`` into ``out[:n]``.

    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its float64 buffer.
    """
    n, t = ip[tick.N], ip[tick.W_TMP] + ip[T_PROJ]
    project(tau_joint, ip, w, w, t)
    matvec(w, ip[tick.W_BINV], n, w, t, out, 0)
    return tick.OK
