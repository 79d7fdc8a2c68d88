"""The QP tick: see :mod:`mmctrl.controllers.qp` (the numpy path is its specification).

The tick path solves the same QP with the torques eliminated: ``Bbar`` is square and
invertible on every robot of the reduced model, so the equality ``Mbar a + h = Bbar tau``
gives ``tau = T a + t0`` with ``T = Bbar^-1 Mbar``, ``t0 = Bbar^-1 h`` (``h = Cbar eta +
Gbar``), and the program in the accelerations ``a`` alone is

    min a^T Hq a / 2 + gq^T a,   lq <= Cq a <= uq,

``Hq = Hs + w_tau T^T T``, ``gq = gs + w_tau T^T t0`` (``Hs``, ``gs``: the tasks and the
acceleration regulariser), the effort and traction rows ``T_j a`` within their bounds
less ``t0_j``, the speed, range and ZMP rows as on the numpy path. :func:`qp_build` forms
it in the tick's buffer and first tries the unconstrained minimiser ``a* = -Hq^-1 gq``:
when it satisfies every row it *is* the QP's solution (exactly; the caller then skips the
solver), otherwise the caller hands ``(Hq, gq, Cq, lq, uq)`` to proxsuite.

Layout of ``W_GV`` (written by :class:`~mmctrl.controllers.qp.QP`): ``K4`` (n), the joint
task weights (n), then :data:`COUNTS` (the row counts and constants), then the row
tables: effort ``(j, E_j)`` per row, speed ``(V_j, Bbar^T_j (n))``, range ``(a, iq, lower,
upper, brake, reach)``, the two wheels' load map ``(1, c_x, c_y)`` rows, the support
polygon's ``(n_x, n_y, offset)`` per edge (P0's frame).
"""

from __future__ import annotations

import math

from ..layout import Segments
from ..sparse import (
    CP,
    NV,
    RW,
    SV,
    cholesky_solve,
    cholesky_substitute,
    lift,
    matvec,
    project,
    reduce,
)
from . import common as tick
from .common import Vec, velocity_task

__all__ = [
    "COUNTS",
    "at_bound",
    "FRAME_TARGET",
    "SPEC",
    "qp_build",
    "qp_finish",
    "qp_frame",
    "qp_polish",
    "qp_tasks",
]

#: the QP tick's declaration: scratch at W_TMP (``rows``: the inequality rows, ``edges``:
#: the support polygon's edges); scalars after the common ones
SPEC = tick.Spec(
    "qp_tasks",
    "qp_build",
    "qp_polish",
    "qp_finish",
    "qp_frame",
    scalars=(*tick.SCALARS, "qp_relaxed", "qp_iterations", "zmp_margin", "qp_active"),
    scratch=Segments(
        ("u", "n"),
        ("mbar", "n * n"),
        ("h", "n"),
        ("ta", "n * n"),
        ("t0", "n"),
        ("hq", "n * n"),
        ("gq", "n"),
        ("hf", "n * n"),
        ("gf", "n"),
        ("chol", "n * n"),
        ("rhs", "n"),
        ("xs", "n"),
        ("act", "rows"),
        ("zs", "rows"),
        ("ky", "rows * n"),
        ("ks", "rows * rows"),
        ("kr", "rows"),
        ("kl", "rows"),
        ("cq", "rows * n"),
        ("lq", "rows"),
        ("uq", "rows"),
        ("ag", "6 * n"),
        ("dr", 6),
        ("com", 3),
        ("poly", "3 * edges"),
        ("js", "6 * n"),
    ),
)
(T_U, T_MBAR, T_H, T_TA, T_T0, T_HQ, T_GQ, T_HF, T_GF, T_CHOL, T_RHS, T_XS, T_ACT, T_ZS, T_KY,
 T_KS, T_KR, T_KL, T_CQ, T_LQ, T_UQ, T_AG, T_DR, T_COM,
 T_POLY, T_JS) = SPEC.scratch_slots.values()  # fmt: skip
F_RELAXED, F_ITER, F_ZMP, F_ACTIVE = range(len(tick.SCALARS), len(SPEC.scalars))

#: the entries of W_GV after K4 and the joint weights, in this order
COUNTS = (
    "effort_rows",
    "traction_rows",
    "speed_rows",
    "range_rows",
    "edges",
    "zmp",
    "weight",
    "radius",
    "mu",
    "zmp_margin",
    "w_acc",
    "w_tau",
    "eps_abs",
    "w_ee",
    "w_ee_rot",
    "Kp_ee",
    "Kd_ee",
)
(C_NE, C_NT, C_NS, C_NR, C_ED, C_ZMP, C_WEIGHT, C_RADIUS, C_MU, C_MARGIN, C_WACC, C_WTAU,
 C_EPS, C_WEE, C_WROT, C_KP, C_KD) = range(len(COUNTS))  # fmt: skip
#: the layout of :func:`qp_frame`'s ``target``: the reference's position, velocity,
#: acceleration, angular velocity and acceleration, the orientation error ``log(R_d
#: R^T)`` (zeros when free), the frame's position, 3 each
FRAME_TARGET = 21
#: build statuses: the unconstrained minimiser satisfies every row; it does not (solve)
FEASIBLE, SOLVE = 0, 1
#: active_set_solution's statuses: the set's point, a multiplier of the wrong sign, singular
HELD, WRONG_SIGN, SINGULAR_SET = 0, 1, 2
#: the active-set changes kkt_solution tries before the solver is called
KKT_ROUNDS = 4


def qp_tasks(ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, v: Vec, out: Vec) -> int:
    """QP, part 1: kinematics, the joint task accelerations ``u = Vdot_cd + K4 e_s`` (into
    the scratch ``u``) and ``v = S eta`` (for Pinocchio). ``out`` scalars: V_kin, lyapunov.

    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and its float64 buffer; ``dt``
    [s]: the time since the previous tick (the command filter's step, negative on the
    first); ``coords`` (nv), ``eta`` (n): the measured state; ``ref``: the reference row.
    """
    status = velocity_task(ip, w, dt, coords, eta, ref, out, ip[tick.W_TMP] + ip[T_U])
    if status != tick.OK:
        return status
    lift(eta, 0, ip, w, v, 0)
    return tick.OK


def qp_frame(
    ip: Vec, w: Vec, J: Vec, acc: Vec, vel: Vec, target: Vec, moves: Vec, rotates: int, first: int
) -> int:
    """One end-effector task's terms added to ``hf``, ``gf`` (cleared first when ``first``):
    :meth:`mmctrl.controllers.qp.QP._frame_rows` and ``least_squares`` on the numpy path.

    ``J``: the frame's Jacobian (6 x nv, world-aligned at the frame); ``acc``, ``vel``: its
    classical acceleration at ``etadot = 0`` and its velocity (6: linear, angular);
    ``target``: :data:`FRAME_TARGET`; ``moves`` (n): 1 for the coordinates the task moves;
    ``rotates``: the orientation rows too. The rows ``J_m a = a_ref - drift`` (``J_m``: the
    moved columns of ``J S``, ``drift = acc + J S u`` over the others, with their task
    accelerations ``u``) weigh ``w_ee`` (position) and ``w_ee_rot`` (orientation), ``a_ref =
    a_d + Kd (v_d - v) + Kp (p_d - p)``, for the orientation ``alpha_d + Kd (w_d - w) + Kp
    log(R_d R^T)``. ``ip``, ``w``: the tick's header and float64 buffer.
    """
    n, tmp = ip[tick.N], ip[tick.W_TMP]
    hf, gf, js, uu = tmp + ip[T_HF], tmp + ip[T_GF], tmp + ip[T_JS], tmp + ip[T_U]
    c = ip[tick.W_GV] + 2 * n
    kp, kd = w[c + C_KP], w[c + C_KD]
    cp, rw, sv = ip[CP], ip[RW], ip[SV]
    if first:
        for i in range(n * n):
            w[hf + i] = 0.0
        for i in range(n):
            w[gf + i] = 0.0
    for s in range(6 if rotates else 3):
        drift = acc[s]
        for a in range(n):  # (J S)[s, a]; the coordinates not moved go to the drift
            acc_sa = 0.0
            for p in range(ip[cp + a], ip[cp + a + 1]):
                acc_sa += w[sv + p] * J[s, ip[rw + p]]
            if moves[a] != 0.0:
                w[js + s * n + a] = acc_sa
            else:
                w[js + s * n + a] = 0.0
                drift += acc_sa * w[uu + a]
        if s < 3:
            ref = target[6 + s] + kd * (target[3 + s] - vel[s]) + kp * (target[s] - target[18 + s])
            weight = w[c + C_WEE]
        else:
            k = s - 3
            ref = target[12 + k] + kd * (target[9 + k] - vel[s]) + kp * target[15 + k]
            weight = w[c + C_WROT]
        r = ref - drift
        for a in range(n):
            ja = weight * w[js + s * n + a]
            if ja != 0.0:
                for b in range(n):
                    w[hf + a * n + b] += ja * w[js + s * n + b]
                w[gf + a] -= ja * r
    return tick.OK


def stop_bound(gap: float, speed: float, dt: float, brake: float) -> float:
    """:func:`mmctrl.controllers.qp.range_bounds`' bound towards one side, for one joint."""
    one_step = 2.0 * (gap - speed * dt) / (dt * dt)
    if math.isinf(brake):
        return one_step
    disc = 0.25 * dt * dt + 2.0 * (gap - 0.5 * speed * dt) / brake
    viable = (brake * (-0.5 * dt + math.sqrt(disc)) - speed) / dt if disc >= 0.0 else -brake
    if viable < one_step:
        return viable
    if one_step <= viable:
        return one_step
    return math.nan  # one of them NaN (as np.minimum)


def qp_build(
    ip: Vec,
    w: Vec,
    dt: float,
    coords: Vec,
    eta: Vec,
    M: Vec,
    nle: Vec,
    Ag: Vec,
    dAg: Vec,
    v: Vec,
    com: Vec,
    out: Vec,
) -> int:
    """QP, part 2: the eliminated program ``(Hq, gq, Cq, lq, uq)`` into the scratch; the
    minimiser with the last tick's active rows held at their bounds (none: the
    unconstrained one) into ``xs``; when it satisfies the KKT conditions (it is the QP's
    solution) :func:`qp_finish` into ``out`` and :data:`FEASIBLE`, else :data:`SOLVE` (the
    caller runs the solver, then :func:`qp_finish`).

    ``dt`` [s]: the control period of the bounds; ``coords`` (nv), ``eta`` (n): the
    measured state; ``M``: Pinocchio's ``crba`` (upper triangle), ``nle``: its
    ``nonLinearEffects`` at ``(q, v)``; ``Ag``, ``dAg``: the centroidal map and its time
    variation, ``com``: the centre of mass (world), read only with the ZMP or traction
    rows; ``v = S eta``; ``ip``, ``w``: the tick's header and float64 buffer (the frames'
    task terms already at ``hf``, ``gf``).
    """
    n, tmp = ip[tick.N], ip[tick.W_TMP]
    mb, hh, ta, t0 = tmp + ip[T_MBAR], tmp + ip[T_H], tmp + ip[T_TA], tmp + ip[T_T0]
    hq, gq, hf, gf = tmp + ip[T_HQ], tmp + ip[T_GQ], tmp + ip[T_HF], tmp + ip[T_GF]
    ch, rhs, xs, uu = tmp + ip[T_CHOL], tmp + ip[T_RHS], tmp + ip[T_XS], tmp + ip[T_U]
    cq, lq, uq = tmp + ip[T_CQ], tmp + ip[T_LQ], tmp + ip[T_UQ]
    gv = ip[tick.W_GV]
    wj = gv + n
    c = gv + 2 * n
    ne, nt, ns = int(w[c + C_NE]), int(w[c + C_NT]), int(w[c + C_NS])
    nr, ned, zmp = int(w[c + C_NR]), int(w[c + C_ED]), int(w[c + C_ZMP])
    weight, w_acc, w_tau = w[c + C_WEIGHT], w[c + C_WACC], w[c + C_WTAU]
    te = c + len(COUNTS)  # the row tables
    ts = te + 2 * ne
    tr = ts + ns * (n + 1)
    tl = tr + 6 * nr
    tp = tl + 6
    reduce(M, True, ip, w, w, mb)
    project(nle, ip, w, w, hh)
    binv = ip[tick.W_BINV]
    # the products as row updates (independent lanes: vectorised without reassociation),
    # each entry summed over k in increasing order; Bbar^-1's zeros skipped (the wheels'
    # block and the arms' identity)
    for i in range(n * n):
        w[ta + i] = 0.0
        w[ch + i] = 0.0
    for i in range(n):  # T = Bbar^-1 Mbar
        for k in range(n):
            bik = w[binv + i * n + k]
            if bik != 0.0:
                for j in range(n):
                    w[ta + i * n + j] += bik * w[mb + k * n + j]
    matvec(w, binv, n, w, hh, w, t0)
    for i in range(n):  # T^T T (upper triangle, at chol for now) and T^T t0 (at rhs)
        w[rhs + i] = 0.0
    for k in range(n):
        tk = t0 + k
        for i in range(n):
            tki = w[ta + k * n + i]
            for j in range(i, n):
                w[ch + i * n + j] += tki * w[ta + k * n + j]
            w[rhs + i] += tki * w[tk]
    for i in range(n):  # Hq = diag(w_joint + w_acc) + Hf + w_tau T^T T, gq likewise
        for j in range(i, n):
            w[hq + i * n + j] = w[hf + i * n + j] + w_tau * w[ch + i * n + j]
        for j in range(i):
            w[hq + i * n + j] = w[hf + i * n + j] + w_tau * w[ch + j * n + i]
        w[hq + i * n + i] += w[wj + i] + w_acc
        w[gq + i] = w[gf + i] - w[wj + i] * w[uu + i] + w_tau * w[rhs + i]
    r = 0
    for k in range(ne):  # effort: |T_j a + t0_j| <= E_j
        j = int(w[te + 2 * k])
        lim = w[te + 2 * k + 1]
        for b in range(n):
            w[cq + r * n + b] = w[ta + j * n + b]
        w[lq + r] = -lim - w[t0 + j]
        w[uq + r] = lim - w[t0 + j]
        r += 1
    if nt:  # traction: |tau_w| <= mu N_w r, N_w the wheel's static share at the COM
        x, y, th = coords[0], coords[1], coords[2]
        cs, sn = math.cos(th), math.sin(th)
        dx, dy = com[0] - x, com[1] - y
        cx, cy = cs * dx + sn * dy, -sn * dx + cs * dy
        for j in range(2):
            load = (w[tl + 3 * j] + w[tl + 3 * j + 1] * cx + w[tl + 3 * j + 2] * cy) * weight
            if not load > 0.0:
                load = 0.0
            bound = w[c + C_MU] * load * w[c + C_RADIUS]
            for b in range(n):
                w[cq + r * n + b] = w[ta + j * n + b]
            w[lq + r] = -bound - w[t0 + j]
            w[uq + r] = bound - w[t0 + j]
            r += 1
    for k in range(ns):  # speed one period ahead: |Bbar^T_j (eta + a dt)| <= V_j
        row = ts + k * (n + 1)
        lim = w[row]
        speed = 0.0
        for b in range(n):
            speed += w[row + 1 + b] * eta[b]
            w[cq + r * n + b] = w[row + 1 + b]
        w[lq + r] = (-lim - speed) / dt
        w[uq + r] = (lim - speed) / dt
        r += 1
    for k in range(nr):  # range: able to stop inside one period ahead
        row = tr + 6 * k
        a, iq = int(w[row]), int(w[row + 1])
        lower, upper, brake, reach = w[row + 2], w[row + 3], w[row + 4], w[row + 5]
        q, dq = coords[iq], eta[a]
        hi = stop_bound(upper - q, dq, dt, brake)
        if hi < -reach:
            hi = -reach
        lo = -stop_bound(q - lower, -dq, dt, brake)
        if lo > reach:
            lo = reach
        for b in range(n):
            w[cq + r * n + b] = 0.0
        w[cq + r * n + a] = 1.0
        w[lq + r] = lo
        w[uq + r] = hi
        r += 1
    if zmp:
        r = zmp_rows(ip, w, coords, Ag, dAg, v, com, r, cq, lq, uq, ned, tp, weight, c)
    # the unconstrained minimiser: Hq a = -gq
    for i in range(n * n):
        w[ch + i] = w[hq + i]
    for i in range(n):
        w[rhs + i] = -w[gq + i]
    if cholesky_solve(w, ch, rhs, n, w, xs) != tick.OK:  # Hq's factor at chol
        return SOLVE
    if not kkt_solution(ip, w, r):
        return SOLVE
    qp_finish(ip, w, 0.0, 0.0, out)
    return FEASIBLE


def kkt_solution(ip: Vec, w: Vec, rows: int) -> bool:
    """The minimiser with the active rows ``act`` held at their bounds into ``xs``
    (:func:`active_set_solution`, from ``Hq``'s factor at ``chol``), and whether it
    satisfies the KKT conditions: multipliers of the right signs and every row within its
    bounds up to ``eps_abs`` (then the multipliers, per row, into ``zs``). Up to
    :data:`KKT_ROUNDS` times the rows of wrong-signed multipliers are let go, or else the
    rows the point crosses held, and the point solved again (``act`` keeps the last set).
    ``rows``: the rows; ``ip``, ``w``: the tick's header and float64 buffer."""
    n, tmp = ip[tick.N], ip[tick.W_TMP]
    ch, rhs, xs, gq = tmp + ip[T_CHOL], tmp + ip[T_RHS], tmp + ip[T_XS], tmp + ip[T_GQ]
    cq, lq, uq = tmp + ip[T_CQ], tmp + ip[T_LQ], tmp + ip[T_UQ]
    act, kl = tmp + ip[T_ACT], tmp + ip[T_KL]
    eps = w[ip[tick.W_GV] + 2 * n + C_EPS]
    held = False
    for _ in range(KKT_ROUNDS):
        for i in range(n):  # the unconstrained minimiser -Hq^-1 gq (rhs is scratch below)
            w[rhs + i] = -w[gq + i]
        if cholesky_substitute(w, ch, rhs, n, w, xs) != tick.OK:
            return False
        status = active_set_solution(ip, w, rows)
        if status == SINGULAR_SET:
            return False
        changed = False
        if status == WRONG_SIGN:  # let go of the rows that pull instead of pressing
            j = 0
            for i in range(rows):
                side = w[act + i]
                if side == 1.0 or side == -1.0:
                    if not (w[kl + j] * side >= 0.0):
                        w[act + i] = 0.0
                        changed = True
                    j += 1
            if changed:
                continue
            return False
        for i in range(rows):  # hold the rows the point crosses
            acc = 0.0
            for b in range(n):
                acc += w[cq + i * n + b] * w[xs + b]
            if acc > w[uq + i] + eps:
                w[act + i] = 1.0
                changed = True
            elif acc < w[lq + i] - eps:
                w[act + i] = -1.0
                changed = True
            elif not (acc >= w[lq + i] - eps and acc <= w[uq + i] + eps):
                return False  # not finite
        if not changed:
            held = True
            break
    if not held:
        return False
    zs, k = tmp + ip[T_ZS], 0
    for i in range(rows):  # the multipliers per row (0 when free): the solver's next guess
        side = w[act + i]
        if side == 1.0 or side == -1.0:
            w[zs + i] = w[kl + k]
            k += 1
        else:
            w[zs + i] = 0.0
    return True


def qp_polish(ip: Vec, w: Vec, rows: int) -> int:
    """The solver's solution polished: its active rows (``act``, which the caller sets from
    the solver's multipliers) held at their bounds exactly (:func:`kkt_solution`). Returns
    1 when that point satisfies the KKT conditions (then it is at ``xs``: the QP's
    solution to rounding, whatever the solver's last bits), 0 when not (``xs`` then holds
    no solution: the caller puts the solver's back). ``rows``: the rows; ``ip``, ``w``:
    the tick's header and float64 buffer (``Hq``'s factor at ``chol``, from
    :func:`qp_build`). Rows held with a multiplier below 1e-9 of the largest (at their
    bound, but not pressing on it) are then let go when the point stays a KKT point
    without them: the result depends on the rows that press, not on which of the others
    the solver's last bits happened to mark."""
    if not kkt_solution(ip, w, rows):
        return 0
    tmp = ip[tick.W_TMP]
    act, kl = tmp + ip[T_ACT], tmp + ip[T_KL]
    big = 0.0
    k = 0
    for i in range(rows):
        if w[act + i] != 0.0:
            if abs(w[kl + k]) > big:
                big = abs(w[kl + k])
            k += 1
    weak = False
    k = 0
    for i in range(rows):
        if w[act + i] != 0.0:
            if abs(w[kl + k]) <= 1e-9 * big:
                w[act + i] = 3.0 * w[act + i]  # +-3: let go on trial (not held)
                weak = True
            k += 1
    if not weak:
        return 1
    held = kkt_solution(ip, w, rows)
    for i in range(rows):
        side = w[act + i]
        if side == 3.0 or side == -3.0:
            w[act + i] = 0.0 if held else side / 3.0
    if held:
        return 1
    kkt_solution(ip, w, rows)  # with them, as it held before
    return 1


def active_set_solution(ip: Vec, w: Vec, rows: int) -> int:
    """The minimiser with the rows of the last tick's active set (``act``: +1 at the upper
    bound, -1 at the lower, any other value free) held at their bounds, into ``xs`` (which holds the
    unconstrained minimiser, with ``Hq``'s Cholesky factor at ``chol``): ``a = a* - Hq^-1
    C_W^T lambda``, ``(C_W Hq^-1 C_W^T) lambda = C_W a* - b_W``. False (``xs`` unchanged
    or not) when a multiplier has the wrong sign (``lambda >= 0`` at an upper bound, ``<=
    0`` at a lower one: returns :data:`WRONG_SIGN`, the multipliers at ``kl``) or the system
    is singular (:data:`SINGULAR_SET`); :data:`HELD` otherwise. With
    every multiplier of the right sign and every row feasible (the caller checks) the
    point satisfies the QP's KKT conditions: it is its solution. ``rows``: the rows.
    ``ip``, ``w``: the tick's header and float64 buffer."""
    n, tmp = ip[tick.N], ip[tick.W_TMP]
    ch, rhs, xs, act = tmp + ip[T_CHOL], tmp + ip[T_RHS], tmp + ip[T_XS], tmp + ip[T_ACT]
    ky, ks, kr, kl = tmp + ip[T_KY], tmp + ip[T_KS], tmp + ip[T_KR], tmp + ip[T_KL]
    cq, lq, uq = tmp + ip[T_CQ], tmp + ip[T_LQ], tmp + ip[T_UQ]
    k = 0
    for i in range(rows):
        side = w[act + i]
        if side != 1.0 and side != -1.0:
            continue
        if k == n:
            return SINGULAR_SET  # more active rows than unknowns: let the solver decide
        for b in range(n):  # y_k = Hq^-1 C_i^T
            w[rhs + b] = w[cq + i * n + b]
        cholesky_substitute(w, ch, rhs, n, w, ky + k * n)
        acc = 0.0
        for b in range(n):
            acc += w[cq + i * n + b] * w[xs + b]
        w[kr + k] = acc - (w[uq + i] if side > 0.0 else w[lq + i])
        k += 1
    if k == 0:
        return HELD
    j = 0
    for i in range(rows):  # S = C_W Hq^-1 C_W^T (k x k)
        if w[act + i] != 1.0 and w[act + i] != -1.0:
            continue
        for m in range(k):
            acc = 0.0
            for b in range(n):
                acc += w[cq + i * n + b] * w[ky + m * n + b]
            w[ks + j * k + m] = acc
        j += 1
    if cholesky_solve(w, ks, kr, k, w, kl) != tick.OK:
        return SINGULAR_SET
    j = 0
    for i in range(rows):
        side = w[act + i]
        if side != 1.0 and side != -1.0:
            continue
        lam = w[kl + j]
        if not (lam * side >= 0.0):
            return WRONG_SIGN
        j += 1
    for m in range(k):
        lam = w[kl + m]
        for b in range(n):
            w[xs + b] -= lam * w[ky + m * n + b]
    return HELD


def zmp_rows(
    ip: Vec,
    w: Vec,
    coords: Vec,
    Ag: Vec,
    dAg: Vec,
    v: Vec,
    com: Vec,
    r: int,
    cq: int,
    lq: int,
    uq: int,
    ned: int,
    tp: int,
    weight: float,
    c: int,
) -> int:
    """The ZMP rows (:func:`mmctrl.controllers.qp.zmp_rows`) from row ``r`` on; returns the
    next row. Keeps ``Ag S``, ``dAg v``, the COM and the world polygon in the scratch for
    :func:`qp_finish`'s margin. ``cq``, ``lq``, ``uq``: the rows' offsets in ``w``;
    ``ned`` edges whose local ``(n_x, n_y, offset)`` start at ``w[tp]``; ``weight`` ``m g``;
    ``c``: the :data:`COUNTS` offset; ``ip``, ``coords``, ``Ag``, ``dAg``, ``v``,
    ``com`` as :func:`qp_build`."""
    n, tmp = ip[tick.N], ip[tick.W_TMP]
    ag, dr, cm, poly = tmp + ip[T_AG], tmp + ip[T_DR], tmp + ip[T_COM], tmp + ip[T_POLY]
    cp, rw, sv = ip[CP], ip[RW], ip[SV]
    nv = ip[NV]
    for s in range(6):  # Ag S (6 x n) and the drift dAg v
        for a in range(n):
            acc = 0.0
            for p in range(ip[cp + a], ip[cp + a + 1]):
                acc += w[sv + p] * Ag[s, ip[rw + p]]
            w[ag + s * n + a] = acc
        acc = 0.0
        for k in range(nv):
            acc += dAg[s, k] * v[k]
        w[dr + s] = acc
    for k in range(3):
        w[cm + k] = com[k]
    x, y, th = coords[0], coords[1], coords[2]
    cs, sn = math.cos(th), math.sin(th)
    cz = com[2]
    fz_d = w[dr + 2] + weight
    px_d = com[0] * fz_d - cz * w[dr] - w[dr + 4]
    py_d = com[1] * fz_d - cz * w[dr + 1] + w[dr + 3]
    margin = w[c + C_MARGIN]
    for k in range(ned):
        lx, ly, off = w[tp + 3 * k], w[tp + 3 * k + 1], w[tp + 3 * k + 2]
        nx = cs * lx - sn * ly
        ny = sn * lx + cs * ly
        ow = off + (nx * x + ny * y)
        w[poly + 3 * k] = nx
        w[poly + 3 * k + 1] = ny
        w[poly + 3 * k + 2] = ow
        bound = ow - margin
        for a in range(n):
            fz_a = w[ag + 2 * n + a]
            px_a = com[0] * fz_a - cz * w[ag + a] - w[ag + 4 * n + a]
            py_a = com[1] * fz_a - cz * w[ag + n + a] + w[ag + 3 * n + a]
            w[cq + r * n + a] = nx * px_a + ny * py_a - bound * fz_a
        w[lq + r] = -math.inf
        w[uq + r] = -(nx * px_d + ny * py_d - bound * fz_d)
        r += 1
    for a in range(n):  # the ground pushes up: F_z >= m g / 10
        w[cq + r * n + a] = -w[ag + 2 * n + a]
    w[lq + r] = -math.inf
    w[uq + r] = fz_d - 0.1 * weight
    return r + 1


def qp_finish(ip: Vec, w: Vec, relaxed: float, iterations: float, out: Vec) -> int:
    """QP, part 3: ``tau = T a + t0`` for the solution ``a`` at ``xs``, onto the effort box
    (moves a torque by at most the solver's tolerance: commanded = applied), into
    ``out[:n]``; the scalars ``qp_relaxed`` (``relaxed`` groups), ``qp_iterations``
    (``iterations``) and ``zmp_margin`` (the solution's ZMP inside the polygon [m], NaN
    without the ZMP rows). ``ip``, ``w``: the tick's header and float64 buffer."""
    n, tmp = ip[tick.N], ip[tick.W_TMP]
    ta, t0, xs = tmp + ip[T_TA], tmp + ip[T_T0], tmp + ip[T_XS]
    c = ip[tick.W_GV] + 2 * n
    for i in range(n):
        acc = 0.0
        for k in range(n):
            acc += w[ta + i * n + k] * w[xs + k]
        out[i] = acc + w[t0 + i]
    te = c + len(COUNTS)
    for k in range(int(w[c + C_NE])):
        j = int(w[te + 2 * k])
        lim = w[te + 2 * k + 1]
        if out[j] > lim:
            out[j] = lim
        elif out[j] < -lim:
            out[j] = -lim
    f = ip[tick.O_F]
    out[f + F_RELAXED] = relaxed
    out[f + F_ITER] = iterations
    margin = math.nan
    if int(w[c + C_ZMP]):
        ag, dr, cm, poly = tmp + ip[T_AG], tmp + ip[T_DR], tmp + ip[T_COM], tmp + ip[T_POLY]
        hd = [0.0] * 6
        for s in range(6):
            acc = 0.0
            for k in range(n):
                acc += w[ag + s * n + k] * w[xs + k]
            hd[s] = acc + w[dr + s]
        fz = hd[2] + w[c + C_WEIGHT]
        px = w[cm] - (w[cm + 2] * hd[0] + hd[4]) / fz
        py = w[cm + 1] - (w[cm + 2] * hd[1] - hd[3]) / fz
        for k in range(int(w[c + C_ED])):
            d = w[poly + 3 * k + 2] - (w[poly + 3 * k] * px + w[poly + 3 * k + 1] * py)
            if k == 0 or d < margin:
                margin = d
    out[f + F_ZMP] = margin
    # the constraint groups with a row at (or, relaxed, beyond) its bound: bit k for the
    # k-th group of the qp controller's CONSTRAINTS (effort, traction, speed, range, zmp)
    cq, lq, uq = tmp + ip[T_CQ], tmp + ip[T_LQ], tmp + ip[T_UQ]
    zmp_rows = int(w[c + C_ED]) + 1 if int(w[c + C_ZMP]) else 0
    sizes = (int(w[c + C_NE]), int(w[c + C_NT]), int(w[c + C_NS]), int(w[c + C_NR]), zmp_rows)
    mask, r = 0, 0
    for g in range(5):
        for _ in range(sizes[g]):
            acc = 0.0
            for k in range(n):
                acc += w[cq + r * n + k] * w[xs + k]
            if at_bound(acc, w[lq + r], w[uq + r]):
                mask |= 1 << g
            r += 1
    out[f + F_ACTIVE] = float(mask)
    return tick.OK


def at_bound(value: float, lower: float, upper: float) -> bool:
    """Whether a constraint row's ``value`` is at (within 1e-6 of the bound's size, at least
    1e-6) or beyond its ``lower`` or ``upper`` bound."""
    return value >= upper - 1e-6 * (1.0 + abs(upper)) or value <= lower + 1e-6 * (1.0 + abs(lower))
