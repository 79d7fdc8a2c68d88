"""The true plant's per-step arithmetic as plain Python on flat buffers: the single source.

The reduced model ``S^T M S`` and ``S^T nle`` (:mod:`mmctrl.kernels.sparse`), a small
Cholesky solve and the classical RK4 stages, written as explicit loops. :data:`FAMILY`
runs them compiled (numba) or interpreted (CPython), bit for bit the same states (see
:mod:`mmctrl.kernels.family`); HSMNN's adaptation, amplifying a last-bit difference about
twofold per tick in Case A's transient, demands that. The numpy formulas
(:meth:`mmctrl.plants.reduced.TruePlant.acceleration` and
:meth:`~mmctrl.plants.reduced.TruePlant.derivatives` on the ``"numpy"`` path, SciPy's Cholesky, the
generic RK4 of :func:`mmctrl.sim.simulate.rk4_step`) stay the specification; the tests check these
functions against them (to 1e-12 per evaluation and per step). This module imports neither numba nor
Pinocchio.

Data layout (:data:`PLANT`, built by :class:`Pack`). Numba's dispatcher costs about 0.15 us
per argument, so every function works on two flat arrays instead of a dozen small ones:
``ip`` (int64) holds the sizes, offsets and index maps, ``w`` (float64) the constant
coefficients (the nonzeros of ``S``, ``Bbar``) followed by the work buffers (stage states,
``q``, ``v``, the Cholesky factor, ...). Python keeps views into ``w`` (:attr:`Pack.q`,
:attr:`Pack.v`, ...) and hands them to Pinocchio directly. A pack is one object's scratch
space: not thread-safe.

``Mbar = S^T M S`` is a sum over pairs of nonzeros of ``S`` (at most two per row), read
from the upper triangle of ``M`` only (``crba`` leaves the lower triangle undefined).

The functions raise nothing: they return a status (:data:`OK`, :data:`NONFINITE_MATRIX`,
...; ``k > 0`` means the k-th leading minor of ``Mbar`` is not positive definite), which
the callers turn into the exceptions SciPy's ``cho_factor``/``cho_solve`` raise on the
numpy path. Rules that keep both executions identical: explicit loops, sums left to
right, no numpy reductions, no ``min``/``max`` on values that may be NaN.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence

import numpy as np

from . import sparse as _sparse
from .family import Family
from .layout import Layout, view
from .sparse import (
    CP,
    NNZ,
    NONFINITE_MATRIX,
    NONFINITE_RHS,
    NV,
    OK,
    RW,
    SPARSE,
    SV,
    N,
    all_finite,
    cholesky_solve,
    cholesky_substitute,
    csc_columns,
    lift,
    matvec,
    project,
    reduce,
)

__all__ = [
    "ENTRIES",
    "FAMILY",
    "NONFINITE_MATRIX",
    "NONFINITE_RHS",
    "OK",
    "PLANT",
    "STATE_BEYOND_BOUNDS",
    "STATE_NONFINITE",
    "STATE_TIPPED",
    "STOP_BANDWIDTH",
    "STOP_DAMPING",
    "Pack",
    "configure",
    "forward",
    "lift_vector",
    "prepare",
    "project_vector",
    "record",
    "reduce_full",
    "reduce_upper",
    "rk4_first",
    "rk4_stage",
    "stop_gains",
    "tau_ok",
]

# ------------------------------------------------------------------------ status codes
STATE_NONFINITE = -3  # after an RK4 step: the state is not finite
STATE_BEYOND_BOUNDS = -4  # after an RK4 step: |x|, |y| or |eta| beyond the bounds
STATE_TIPPED = -5  # a contact plant (mmctrl.plants.mujoco): the base tipped over

# ------------------------------------------------------- the declared layout of a pack
#: header slots: the sparse ones, sizes, then offsets into ip (O_CONT, O_LIN, O_MPTR,
#: O_MI, O_MJ) and into w (the others)
PLANT = (
    *SPARSE,
    *("NQ", "NC", "NL", "O_CONT", "O_LIN", "O_BBAR", "O_COORDS", "O_ETA", "O_CS", "O_ES"),
    *("O_Q", "O_V", "O_KC", "O_KE", "O_BT", "O_FR", "O_DIST", "O_L", "O_RHS", "O_H"),
    *("O_BOUNDS", "O_MPTR", "O_MI", "O_MJ", "O_MCOEF"),
    *("NS", "O_SI", "O_SF", "O_SY", "O_SX"),
)
# the slot numbers, in the order of PLANT (tests/test_kernels.py checks the two agree)
NQ, NC, NL, O_CONT, O_LIN, O_BBAR, O_COORDS, O_ETA, O_CS, O_ES = range(6, 16)
O_Q, O_V, O_KC, O_KE, O_BT, O_FR, O_DIST, O_L, O_RHS, O_H = range(16, 26)
O_BOUNDS, O_MPTR, O_MI, O_MJ, O_MCOEF = range(26, 31)
NS, O_SI, O_SF, O_SY, O_SX = range(31, 36)

#: a joint stop's bandwidth times the plant step, ``beta = omega_n h`` (see :func:`stop_gains`)
STOP_BANDWIDTH = 0.5
#: a joint stop's damping ratio (critical: no bounce)
STOP_DAMPING = 1.0


class Pack:
    """The integer map ``ip`` and the float buffer ``w`` of one robot, with named views.

    ``S`` (nv x n) and ``Bbar`` (n x n) are the constant matrices of the reduction;
    ``continuous`` and ``linear`` are the ``(idx_q, idx_v)`` pairs of the non-root joints
    with a (cos, sin) pair and with a plain coordinate. The planar root is ``q[0:4]`` from
    ``coords[0:3]``. ``stops``: the joint stops of the RK4 stages (:func:`stop_gains`), one
    ``(a, iq, lower, upper)`` per joint kept in its range: its reduced coordinate ``a`` (its
    rate is ``eta[a]``, ``S[:, a]`` the unit vector of the joint), its position ``q[iq]``
    and its range [rad or m]; none (the default) leaves the stages as they were.
    """

    def __init__(
        self,
        nq: int,
        S: np.ndarray,
        Bbar: np.ndarray,
        continuous: list[tuple[int, int]],
        linear: list[tuple[int, int]],
        stops: Sequence[tuple[int, int, float, float]] = (),
    ) -> None:
        nv, n = S.shape
        colptr, rows, vals = csc_columns(S)
        # Mbar[a, b] (a <= b, in row order) = sum_k coef[k] M[mi[k], mj[k]] with mi <= mj
        mptr, mi, mj, coef = [0], [], [], []
        for a in range(n):
            for b in range(a, n):
                for p in range(colptr[a], colptr[a + 1]):
                    for r in range(colptr[b], colptr[b + 1]):
                        i, j = sorted((rows[p], rows[r]))
                        mi.append(i)
                        mj.append(j)
                        coef.append(vals[p] * vals[r])
                mptr.append(len(mi))
        lay = Layout(PLANT)
        for slot, value in ((NQ, nq), (NV, nv), (N, n), (NNZ, len(rows))):
            lay.set(slot, value)
        lay.set(NC, len(continuous))
        lay.set(NL, len(linear))
        lay.ints(CP, colptr)
        lay.ints(RW, rows)
        lay.ints(O_CONT, [i for pair in continuous for i in pair])
        lay.ints(O_LIN, [i for pair in linear for i in pair])
        lay.ints(O_MPTR, mptr)
        lay.ints(O_MI, mi)
        lay.ints(O_MJ, mj)
        lay.floats(SV, vals)
        lay.floats(O_MCOEF, coef)
        lay.set(NS, len(stops))
        lay.ints(O_SI, [int(i) for a, iq, _, _ in stops for i in (a, iq)])
        lay.floats(O_SF, [float(x) for _, _, lo, up in stops for x in (lo, up)])
        lay.floats(O_BBAR, np.asarray(Bbar, dtype=float))
        for slot, size in (
            (O_COORDS, nv),
            (O_ETA, n),
            (O_CS, nv),
            (O_ES, n),
            (O_Q, nq),
            (O_V, nv),
            (O_KC, 4 * nv),
            (O_KE, 4 * n),
            (O_BT, n),
            (O_FR, n),
            (O_DIST, n),
            (O_L, n * n),
            (O_RHS, n),
            (O_H, 1),
            (O_BOUNDS, 2),
            (O_SY, n),
            (O_SX, n),
        ):
            lay.floats(slot, size)
        self.ip, self.w = lay.build()
        self.nq, self.nv, self.n = nq, nv, n
        #: views into ``w`` (written by the kernels, read by Pinocchio and the callers)
        self.coords = view(self.ip, self.w, O_COORDS, 0, nv)
        self.eta = view(self.ip, self.w, O_ETA, 0, n)
        self.q = view(self.ip, self.w, O_Q, 0, nq)
        self.v = view(self.ip, self.w, O_V, 0, nv)
        self.coords_dot = view(self.ip, self.w, O_KC, 0, nv)  # first RK4 stage; prepare()
        self.bounds = view(self.ip, self.w, O_BOUNDS, 0, 2)


# ------------------------------------------------------------------------------ helpers


def _configure(src: np.ndarray, s0: int, ip: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+nq] = q(src[s0:s0+nv])`` with exact unit (cos, sin) pairs."""
    dst[d0] = src[s0]
    dst[d0 + 1] = src[s0 + 1]
    th = src[s0 + 2]
    dst[d0 + 2] = math.cos(th)
    dst[d0 + 3] = math.sin(th)
    oc = ip[O_CONT]
    for k in range(ip[NC]):
        iq = ip[oc + 2 * k]
        angle = src[s0 + ip[oc + 2 * k + 1]]
        dst[d0 + iq] = math.cos(angle)
        dst[d0 + iq + 1] = math.sin(angle)
    ol = ip[O_LIN]
    for k in range(ip[NL]):
        dst[d0 + ip[ol + 2 * k]] = src[s0 + ip[ol + 2 * k + 1]]


def _reduce_upper(M: np.ndarray, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+n*n] = S^T M S`` (row-major, exactly symmetric) from the upper triangle of M.

    One pass over the precomputed terms ``coef[k] M[mi[k], mj[k]]`` of each upper entry
    (the same products, in the same order, as :func:`mmctrl.kernels.sparse.reduce`).
    """
    n, ptr, mi, mj, cf = ip[N], ip[O_MPTR], ip[O_MI], ip[O_MJ], ip[O_MCOEF]
    e = 0
    for a in range(n):
        for b in range(a, n):
            acc = 0.0
            for k in range(ip[ptr + e], ip[ptr + e + 1]):
                acc += w[cf + k] * M[ip[mi + k], ip[mj + k]]
            dst[d0 + a * n + b] = acc
            dst[d0 + b * n + a] = acc
            e += 1


def _stage_inputs(ip: np.ndarray, w: np.ndarray, kc0: int) -> None:
    """From the stage state (cs, es): ``q``, ``v = S es`` and ``coords_dot`` at ``w[kc0:]``."""
    nv = ip[NV]
    cs, es, v = ip[O_CS], ip[O_ES], ip[O_V]
    _configure(w, cs, ip, w, ip[O_Q])
    lift(w, es, ip, w, w, v)
    for i in range(nv):
        w[kc0 + i] = w[v + i]
    th = w[cs + 2]
    w[kc0] = w[es] * math.cos(th)
    w[kc0 + 1] = w[es] * math.sin(th)


def _solve_stage(
    M: np.ndarray, nle: np.ndarray, ip: np.ndarray, w: np.ndarray, e0: int, dst: np.ndarray, d0: int
) -> int:
    """``dst[d0:] = Mbar^-1 (bt - S^T nle - fr * eta - dist)`` with ``eta = w[e0:e0+n]``."""
    n, L, rhs = ip[N], ip[O_L], ip[O_RHS]
    bt, fr, dist = ip[O_BT], ip[O_FR], ip[O_DIST]
    _reduce_upper(M, ip, w, w, L)
    project(nle, ip, w, w, rhs)
    for a in range(n):
        w[rhs + a] = w[bt + a] - w[rhs + a] - w[fr + a] * w[e0 + a] - w[dist + a]
    status = cholesky_solve(w, L, rhs, n, dst, d0)
    if status != OK or ip[NS] == 0:
        return status
    return _add_stops(ip, w, e0, dst, d0)


def stop_gains(inertia: float, h: float) -> tuple[float, float]:
    """``(k, c)`` of a joint stop [N m/rad, N m s/rad; N/m, N s/m if prismatic] for the
    joint's effective ``inertia`` ``m = 1 / (Mbar^-1)_aa`` [kg m^2 or kg] at the plant step
    ``h`` [s]: ``k = m (beta / h)^2``, ``c = 2 zeta m beta / h`` (:data:`STOP_BANDWIDTH`
    ``beta``, :data:`STOP_DAMPING` ``zeta``), so that the joint in contact is a critically
    damped mode at ``lambda h = -beta`` (twice), well inside RK4's stability interval
    (``|lambda h| < 2.78``) whatever the robot and the step (docs/plants.md, Joint ranges)."""
    rate = STOP_BANDWIDTH / h
    return inertia * rate * rate, 2.0 * STOP_DAMPING * inertia * rate


def _add_stops(ip: np.ndarray, w: np.ndarray, e0: int, dst: np.ndarray, d0: int) -> int:
    """Add ``Mbar^-1 f`` to the solved stage ``dst[d0:d0+n]``: ``f_a = -(k d + c eta_a)``
    at a joint ``d`` beyond its upper bound (``+(k d - c eta_a)`` below its lower), only
    while it pushes (a stop never pulls), with :func:`stop_gains` of the joint's effective
    inertia ``1 / (Mbar^-1)_aa`` at this stage (from the factor ``L`` the solve left) and
    the plant step ``h``. Nothing is computed while no joint is beyond a bound."""
    n, L, h = ip[N], ip[O_L], w[ip[O_H]]
    si, sf, sy, sx, q = ip[O_SI], ip[O_SF], ip[O_SY], ip[O_SX], ip[O_Q]
    touching = False
    for a in range(n):
        w[sx + a] = 0.0
    for s in range(ip[NS]):
        a = ip[si + 2 * s]
        x = w[q + ip[si + 2 * s + 1]]
        lower, upper = w[sf + 2 * s], w[sf + 2 * s + 1]
        if not (x > upper or x < lower):
            continue
        for i in range(n):  # y = L^-1 e_a, (Mbar^-1)_aa = |y|^2
            w[sy + i] = 0.0
        w[sy + a] = 1.0 / w[L + a * n + a]
        inverse = w[sy + a] * w[sy + a]
        for i in range(a + 1, n):
            acc = 0.0
            for j in range(a, i):
                acc -= w[L + i * n + j] * w[sy + j]
            w[sy + i] = acc / w[L + i * n + i]
            inverse += w[sy + i] * w[sy + i]
        k, c = stop_gains(1.0 / inverse, h)
        rate = w[e0 + a]
        if x > upper:
            push = k * (x - upper) + c * rate
            if push > 0.0:
                w[sx + a] -= push
                touching = True
        else:
            push = k * (lower - x) - c * rate
            if push > 0.0:
                w[sx + a] += push
                touching = True
    if not touching:
        return OK
    status = cholesky_substitute(w, L, sx, n, w, sy)
    for a in range(n):
        dst[d0 + a] = dst[d0 + a] + w[sy + a]
    return status


def _set_inputs(
    tau: np.ndarray, fr: np.ndarray, dist: np.ndarray, ip: np.ndarray, w: np.ndarray
) -> None:
    """``bt = Bbar tau``, friction and disturbance into the pack (``matvec`` compiled
    inlined: :data:`mmctrl.kernels.sparse.INLINE`)."""
    n = ip[N]
    matvec(w, ip[O_BBAR], n, tau, 0, w, ip[O_BT])
    for a in range(n):
        w[ip[O_FR] + a] = fr[a]
        w[ip[O_DIST] + a] = dist[a]


# ----------------------------------------------------------------------- public kernels


def configure(coords: np.ndarray, q: np.ndarray, ip: np.ndarray) -> None:
    """``q`` (nq) of ``coords`` (nv), as :meth:`mmctrl.model.robot.Robot.configuration`.

    ``ip``: the pack's :data:`PLANT` header and index maps (the joints' index pairs).
    """
    _configure(coords, 0, ip, q, 0)


def lift_vector(eta: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S eta``.

    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    lift(eta, 0, ip, w, out, 0)


def project_vector(x: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S^T x``.

    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    project(x, ip, w, out, 0)


def reduce_upper(M: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S^T M S`` for symmetric ``M`` given by its upper triangle; ``out`` C-contiguous.

    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    _reduce_upper(M, ip, w, out.reshape(out.size), 0)


def reduce_full(M: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S^T M S`` for a general ``M``; ``out`` C-contiguous.

    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    reduce(M, False, ip, w, out.reshape(out.size), 0)


def prepare(coords: np.ndarray, eta: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``q``, ``v = S eta`` and ``coords_dot`` of ``(coords, eta)`` into the pack's views.

    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    nv, n = ip[NV], ip[N]
    for i in range(nv):
        w[ip[O_CS] + i] = coords[i]
    for a in range(n):
        w[ip[O_ES] + a] = eta[a]
    _stage_inputs(ip, w, ip[O_KC])


def forward(
    M: np.ndarray,
    nle: np.ndarray,
    eta: np.ndarray,
    tau: np.ndarray,
    fr: np.ndarray,
    dist: np.ndarray,
    out: np.ndarray,
    ip: np.ndarray,
    w: np.ndarray,
) -> int:
    """``out = Mbar^-1 (Bbar tau - S^T nle - fr * eta - dist)``; returns a status.

    ``M``: Pinocchio's crba (upper triangle read) and ``nle`` its nonlinear effects at the
    state; ``fr`` (n): viscous friction coefficients; ``dist`` (n): the disturbance.
    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    _set_inputs(tau, fr, dist, ip, w)
    es = ip[O_ES]
    for a in range(ip[N]):
        w[es + a] = eta[a]
    return _solve_stage(M, nle, ip, w, es, out, 0)


def rk4_stage(s: int, M: np.ndarray, nle: np.ndarray, ip: np.ndarray, w: np.ndarray) -> int:
    """Finish RK4 stage ``s`` (0-3) with Pinocchio's ``M`` and ``nle`` at the pack's ``q``, ``v``.

    Stages 0-2 then prepare the next stage's ``q``, ``v``; stage 3 writes the new state (the
    classical RK4 combination, in the numpy path's order of operations), prepares
    stage 0 of the next step at it (so :attr:`Pack.q` is then the new state's
    configuration) and returns ``STATE_NONFINITE`` / ``STATE_BEYOND_BOUNDS`` / ``OK``.
    The step's inputs come from :func:`rk4_first`; :func:`prepare` starts from a new state.
    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    nv, n = ip[NV], ip[N]
    kc, ke = ip[O_KC], ip[O_KE]
    coords, eta, cs, es = ip[O_COORDS], ip[O_ETA], ip[O_CS], ip[O_ES]
    h = w[ip[O_H]]
    status = _solve_stage(M, nle, ip, w, es, w, ke + s * n)
    if status != OK:
        return status
    if s < 3:
        a = 0.5 * h if s < 2 else h
        for i in range(nv):
            w[cs + i] = w[coords + i] + a * w[kc + s * nv + i]
        for i in range(n):
            w[es + i] = w[eta + i] + a * w[ke + s * n + i]
        _stage_inputs(ip, w, kc + (s + 1) * nv)
        return OK
    c6 = h / 6.0
    for i in range(nv):
        k1, k2, k3, k4 = w[kc + i], w[kc + nv + i], w[kc + 2 * nv + i], w[kc + 3 * nv + i]
        w[coords + i] = w[coords + i] + c6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        w[cs + i] = w[coords + i]
    for i in range(n):
        k1, k2, k3, k4 = w[ke + i], w[ke + n + i], w[ke + 2 * n + i], w[ke + 3 * n + i]
        w[eta + i] = w[eta + i] + c6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        w[es + i] = w[eta + i]
    _stage_inputs(ip, w, kc)
    if not (all_finite(w, coords, nv) and all_finite(w, eta, n)):
        return STATE_NONFINITE
    position, velocity = w[ip[O_BOUNDS]], w[ip[O_BOUNDS] + 1]
    beyond = max(abs(w[coords]), abs(w[coords + 1])) > position
    for i in range(n):
        beyond = beyond or abs(w[eta + i]) > velocity
    return STATE_BEYOND_BOUNDS if beyond else OK


def rk4_first(
    h: float,
    tau: np.ndarray,
    fr: np.ndarray,
    dist: np.ndarray,
    M: np.ndarray,
    nle: np.ndarray,
    ip: np.ndarray,
    w: np.ndarray,
) -> int:
    """Stage 0 of an RK4 step of length ``h`` with ``tau``, friction and disturbance held.

    The pack must be prepared at its state (:func:`prepare`, or the previous step's
    stage 3): ``M``, ``nle`` are Pinocchio's at the pack's ``q``, ``v``. ``fr`` (n): the
    viscous friction coefficients (``fr * eta``); ``dist`` (n): the disturbance force.
    ``ip``, ``w``: the pack's :data:`PLANT` header and index maps, and its float64 buffer.
    """
    w[ip[O_H]] = h
    _set_inputs(tau, fr, dist, ip, w)
    return rk4_stage(0, M, nle, ip, w)


def record(
    ip: np.ndarray,
    w: np.ndarray,
    log_coords: np.ndarray,
    log_eta: np.ndarray,
    log_tau: np.ndarray,
    bound: float,
    k: int,
    tau: np.ndarray,
) -> bool:
    """Row ``k`` of the state and torque logs from the pack's state and ``tau``; ``tau_ok``.

    The arguments that stay the same for a run come first (the plant binds them once):
    ``ip``, ``w`` (the pack's :data:`PLANT` header and float64 buffer), the log's arrays
    ``log_coords`` (rows x nv), ``log_eta`` and ``log_tau`` (rows x n), and ``bound``, the
    torque bound [N m]."""
    coords, eta = ip[O_COORDS], ip[O_ETA]
    for i in range(ip[NV]):
        log_coords[k, i] = w[coords + i]
    n = ip[N]
    for i in range(n):
        log_eta[k, i] = w[eta + i]
    for i in range(n):
        log_tau[k, i] = tau[i]
    return tau_ok(tau, bound)


def tau_ok(tau: np.ndarray, bound: float) -> bool:
    """Every entry of the torque ``tau`` (n) finite and none with ``|tau_i| > bound``
    (the numpy path's test)."""
    for i in range(len(tau)):  # noqa: SIM110
        if not math.isfinite(tau[i]) or abs(tau[i]) > bound:
            return False
    return True


#: the kernels callers use, compiled or interpreted (:mod:`mmctrl.kernels.family`)
ENTRIES = (
    "configure",
    "lift_vector",
    "project_vector",
    "reduce_upper",
    "reduce_full",
    "prepare",
    "forward",
    "rk4_stage",
    "rk4_first",
    "record",
    "tau_ok",
)

#: the plant's kernels with the sparse ones they call
FAMILY = Family((_sparse, sys.modules[__name__]), ENTRIES, ("w", "q", "out"))
