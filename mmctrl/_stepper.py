"""The true plant's per-step arithmetic as plain Python on flat buffers: the single source.

The reduced model ``S^T M S`` and ``S^T nle``, a small Cholesky solve and the classical RK4
stages, written as explicit loops. Like the controllers' ticks
(:mod:`mmctrl.controllers._tick`), the same functions run two ways:

* **fast path**: :mod:`mmctrl._kernels` compiles them with numba
  (:func:`~mmctrl._kernels.compile_family`: ``njit``, ``error_model="numpy"``, no
  ``fastmath``, so LLVM neither reassociates nor fuses ``a * b + c``);
* **reference path** (``fast=False``, ``MMCTRL_PURE_PYTHON=1`` or numba not installed):
  CPython runs them as written (:class:`Interpreted`), with :mod:`math`'s ``sin``, ``cos``
  and ``sqrt`` (the C library's, which the compiled code calls too).

Both perform the same IEEE-754 operations in the same order and give bit-identical states,
so a closed loop (plant and controller) on the reference path reproduces the fast path
exactly, which HSMNN's adaptation, amplifying a last-bit difference about twofold per tick
in Case A's transient, demands. The numpy formulas (:meth:`mmctrl.plant.TruePlant.acceleration`
and :meth:`~mmctrl.plant.TruePlant.derivatives` with ``fast=False``, SciPy's Cholesky, the
generic RK4 of :func:`mmctrl.simulate.rk4_step`) stay the specification; the tests check
these functions against them (to 1e-12 per evaluation and per step). This module imports
neither numba nor Pinocchio.

Data layout. Numba's dispatcher costs about 0.15 us per argument, so every function works
on two flat arrays of a :class:`Pack` instead of a dozen small ones: ``ip`` (int64) holds
the sizes, offsets and index maps, ``w`` (float64) the constant coefficients (the nonzeros
of ``S``, ``Bbar``) followed by the work buffers (stage states, ``q``, ``v``, the Cholesky
factor, ...). Python keeps views into ``w`` (:attr:`Pack.q`, :attr:`Pack.v`, ...) and hands
them to Pinocchio directly. A pack is one object's scratch space: not thread-safe.

``S`` is stored column by column (CSC): ``Mbar = S^T M S`` is a sum over pairs of nonzeros
(at most two per row of ``S``), read from the upper triangle of ``M`` only (``crba`` leaves
the lower triangle undefined).

The functions raise nothing: they return a status (:data:`OK`, :data:`NONFINITE_MATRIX`,
...; ``k > 0`` means the k-th leading minor of ``Mbar`` is not positive definite), which
the callers turn into the exceptions SciPy's ``cho_factor``/``cho_solve`` raise on the
numpy path. Rules that keep both executions identical (as in the controllers' ticks):
explicit loops, sums left to right, no numpy reductions, no ``min``/``max`` on values
that may be NaN.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "KERNELS",
    "NONFINITE_MATRIX",
    "NONFINITE_RHS",
    "OK",
    "STATE_BEYOND_BOUNDS",
    "STATE_NONFINITE",
    "Interpreted",
    "Pack",
    "configure",
    "csc_columns",
    "forward",
    "interpreted",
    "lift",
    "prepare",
    "project",
    "record",
    "reduce_full",
    "reduce_upper",
    "rk4_first",
    "rk4_stage",
    "tau_ok",
]

# ------------------------------------------------------------------------ status codes
OK = 0
NONFINITE_MATRIX = -1  # Mbar has a NaN or an infinity
NONFINITE_RHS = -2  # the right-hand side has a NaN or an infinity
STATE_NONFINITE = -3  # after an RK4 step: the state is not finite
STATE_BEYOND_BOUNDS = -4  # after an RK4 step: |x|, |y| or |eta| beyond the bounds

# ----------------------------------------------------------- header of ``ip`` (indices)
NQ, NV, N, NNZ, NC, NL = 0, 1, 2, 3, 4, 5
O_COLPTR, O_ROWS, O_CONT, O_LIN = 6, 7, 8, 9  # offsets into ip
# offsets into w
O_SVAL, O_BBAR = 10, 11
O_COORDS, O_ETA, O_CS, O_ES, O_Q, O_V = 12, 13, 14, 15, 16, 17
O_KC, O_KE, O_BT, O_FR, O_DIST, O_L, O_RHS, O_H, O_BOUNDS = 18, 19, 20, 21, 22, 23, 24, 25, 26
O_MPTR, O_MI, O_MJ = 27, 28, 29  # offsets into ip: the terms of Mbar's upper triangle
O_MCOEF = 30  # offset into w: their coefficients
HEADER = 31


def csc_columns(S: np.ndarray) -> tuple[list[int], list[int], list[float]]:
    """``S`` column by column (CSC): column pointers, row indices, values of its nonzeros."""
    colptr = [0]
    rows: list[int] = []
    vals: list[float] = []
    for a in range(S.shape[1]):
        nz = np.flatnonzero(S[:, a])
        rows.extend(int(i) for i in nz)
        vals.extend(float(S[i, a]) for i in nz)
        colptr.append(len(rows))
    return colptr, rows, vals


def interpreted(fn: Callable[..., Any], written: Sequence[str]) -> Callable[..., Any]:
    """``fn`` (one of these plain functions) wrapped to run on Python lists, for CPython.

    Each call hands every 1-D array argument to ``fn`` as a Python list (element access
    and arithmetic on Python floats are several times faster than on numpy scalars, and
    give the same IEEE-754 results), leaves other arguments (2-D arrays: Pinocchio's
    matrices, logs) as they are, and copies the lists of the 1-D arguments named in
    ``written`` back into their arrays. Used for the reference paths here and in
    :mod:`mmctrl.controllers._tick`.
    """
    params = list(inspect.signature(fn).parameters)
    indices = tuple(i for i, p in enumerate(params) if p in written)

    def call(*args: Any) -> Any:
        plain = [a.tolist() if isinstance(a, np.ndarray) and a.ndim == 1 else a for a in args]
        result = fn(*plain)
        for i in indices:
            target = args[i]
            if isinstance(target, np.ndarray) and target.ndim == 1:
                target[:] = plain[i]
        return result

    call.__name__ = call.__qualname__ = fn.__name__
    call.__doc__ = fn.__doc__
    return call


class Pack:
    """The integer map ``ip`` and the float buffer ``w`` of one robot, with named views.

    ``S`` (nv x n) and ``Bbar`` (n x n) are the constant matrices of the reduction;
    ``continuous`` and ``linear`` are the ``(idx_q, idx_v)`` pairs of the non-root joints
    with a (cos, sin) pair and with a plain coordinate. The planar root is ``q[0:4]`` from
    ``coords[0:3]``.
    """

    def __init__(
        self,
        nq: int,
        S: np.ndarray,
        Bbar: np.ndarray,
        continuous: list[tuple[int, int]],
        linear: list[tuple[int, int]],
    ) -> None:
        nv, n = S.shape
        colptr, rows, vals = csc_columns(S)
        nnz = len(rows)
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
        ints = np.zeros(HEADER, dtype=np.int64)
        extra: list[int] = []

        def put_int(key: int, values: list[int]) -> None:
            ints[key] = HEADER + len(extra)
            extra.extend(values)

        ints[NQ], ints[NV], ints[N], ints[NNZ] = nq, nv, n, nnz
        ints[NC], ints[NL] = len(continuous), len(linear)
        put_int(O_COLPTR, colptr)
        put_int(O_ROWS, rows)
        put_int(O_CONT, [i for pair in continuous for i in pair])
        put_int(O_LIN, [i for pair in linear for i in pair])
        put_int(O_MPTR, mptr)
        put_int(O_MI, mi)
        put_int(O_MJ, mj)
        sizes = [
            (O_SVAL, nnz),
            (O_MCOEF, len(coef)),
            (O_BBAR, n * n),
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
        ]
        offset = 0
        for key, size in sizes:
            ints[key] = offset
            offset += size
        self.ip = np.concatenate([ints, np.array(extra, dtype=np.int64)])
        self.w = np.zeros(offset)
        self.nq, self.nv, self.n = nq, nv, n
        self.w[self.ip[O_SVAL] : self.ip[O_SVAL] + nnz] = vals
        self.w[self.ip[O_MCOEF] : self.ip[O_MCOEF] + len(coef)] = coef
        self.w[self.ip[O_BBAR] : self.ip[O_BBAR] + n * n] = np.asarray(Bbar, dtype=float).ravel()
        #: views into ``w`` (written by the kernels, read by Pinocchio and the callers)
        self.coords = self._view(O_COORDS, nv)
        self.eta = self._view(O_ETA, n)
        self.q = self._view(O_Q, nq)
        self.v = self._view(O_V, nv)
        self.coords_dot = self._view(O_KC, nv)  # first RK4 stage; prepare() writes it
        self.bounds = self._view(O_BOUNDS, 2)

    def _view(self, key: int, size: int) -> np.ndarray:
        start = int(self.ip[key])
        return self.w[start : start + size]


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


def _lift(
    src: np.ndarray, s0: int, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int
) -> None:
    """``dst[d0:d0+nv] = S src[s0:s0+n]``."""
    cp, rw, sv = ip[O_COLPTR], ip[O_ROWS], ip[O_SVAL]
    for i in range(ip[NV]):
        dst[d0 + i] = 0.0
    for a in range(ip[N]):
        x = src[s0 + a]
        for p in range(ip[cp + a], ip[cp + a + 1]):
            dst[d0 + ip[rw + p]] += w[sv + p] * x


def _project(src: np.ndarray, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+n] = S^T src``."""
    cp, rw, sv = ip[O_COLPTR], ip[O_ROWS], ip[O_SVAL]
    for a in range(ip[N]):
        acc = 0.0
        for p in range(ip[cp + a], ip[cp + a + 1]):
            acc += w[sv + p] * src[ip[rw + p]]
        dst[d0 + a] = acc


def _reduce_upper(M: np.ndarray, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+n*n] = S^T M S`` (row-major, exactly symmetric) from the upper triangle of M.

    One pass over the precomputed terms ``coef[k] M[mi[k], mj[k]]`` of each upper entry.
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


def _reduce_full(M: np.ndarray, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+n*n] = S^T M S`` (row-major) for a general ``M``."""
    n, cp, rw, sv = ip[N], ip[O_COLPTR], ip[O_ROWS], ip[O_SVAL]
    for a in range(n):
        for b in range(n):
            acc = 0.0
            for p in range(ip[cp + a], ip[cp + a + 1]):
                i = ip[rw + p]
                sp = w[sv + p]
                for r in range(ip[cp + b], ip[cp + b + 1]):
                    acc += sp * w[sv + r] * M[i, ip[rw + r]]
            dst[d0 + a * n + b] = acc


def _all_finite(x: np.ndarray, start: int, size: int) -> bool:
    for i in range(start, start + size):  # noqa: SIM110 (explicit loops compile best in numba)
        if not math.isfinite(x[i]):
            return False
    return True


def _cholesky_solve(w: np.ndarray, a0: int, b0: int, n: int, dst: np.ndarray, d0: int) -> int:
    """Solve ``A x = b`` for SPD ``A = w[a0:a0+n*n]`` (row-major) and ``b = w[b0:b0+n]``.

    Factors ``A = L L^T`` in place (lower triangle), then substitutes forward and back into
    ``dst[d0:d0+n]``. Returns ``OK``, ``NONFINITE_MATRIX``, ``NONFINITE_RHS`` or ``k > 0``
    when the k-th leading minor is not positive definite (LAPACK's ``potrf`` convention).
    """
    if not _all_finite(w, a0, n * n):
        return NONFINITE_MATRIX
    for j in range(n):
        d = w[a0 + j * n + j]
        for k in range(j):
            d -= w[a0 + j * n + k] * w[a0 + j * n + k]
        if not d > 0.0:
            return j + 1
        d = math.sqrt(d)
        w[a0 + j * n + j] = d
        for i in range(j + 1, n):
            s = w[a0 + i * n + j]
            for k in range(j):
                s -= w[a0 + i * n + k] * w[a0 + j * n + k]
            w[a0 + i * n + j] = s / d
    if not _all_finite(w, b0, n):
        return NONFINITE_RHS
    for i in range(n):  # L y = b
        s = w[b0 + i]
        for k in range(i):
            s -= w[a0 + i * n + k] * dst[d0 + k]
        dst[d0 + i] = s / w[a0 + i * n + i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = dst[d0 + i]
        for k in range(i + 1, n):
            s -= w[a0 + k * n + i] * dst[d0 + k]
        dst[d0 + i] = s / w[a0 + i * n + i]
    return OK


def _stage_inputs(ip: np.ndarray, w: np.ndarray, kc0: int) -> None:
    """From the stage state (cs, es): ``q``, ``v = S es`` and ``coords_dot`` at ``w[kc0:]``."""
    nv = ip[NV]
    cs, es, v = ip[O_CS], ip[O_ES], ip[O_V]
    _configure(w, cs, ip, w, ip[O_Q])
    _lift(w, es, ip, w, w, v)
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
    _project(nle, ip, w, w, rhs)
    for a in range(n):
        w[rhs + a] = w[bt + a] - w[rhs + a] - w[fr + a] * w[e0 + a] - w[dist + a]
    return _cholesky_solve(w, L, rhs, n, dst, d0)


def _set_inputs(
    tau: np.ndarray, fr: np.ndarray, dist: np.ndarray, ip: np.ndarray, w: np.ndarray
) -> None:
    """``bt = Bbar tau``, friction and disturbance into the pack."""
    n, bb, bt = ip[N], ip[O_BBAR], ip[O_BT]
    for a in range(n):
        acc = 0.0
        for b in range(n):
            acc += w[bb + a * n + b] * tau[b]
        w[bt + a] = acc
        w[ip[O_FR] + a] = fr[a]
        w[ip[O_DIST] + a] = dist[a]


# ----------------------------------------------------------------------- public kernels


def configure(coords: np.ndarray, q: np.ndarray, ip: np.ndarray) -> None:
    """``q`` (nq) of ``coords`` (nv), as :meth:`mmctrl.robot.Robot.configuration`."""
    _configure(coords, 0, ip, q, 0)


def lift(eta: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S eta``."""
    _lift(eta, 0, ip, w, out, 0)


def project(x: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S^T x``."""
    _project(x, ip, w, out, 0)


def reduce_upper(M: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S^T M S`` for symmetric ``M`` given by its upper triangle; ``out`` C-contiguous."""
    _reduce_upper(M, ip, w, out.reshape(out.size), 0)


def reduce_full(M: np.ndarray, out: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``out = S^T M S`` for a general ``M``; ``out`` C-contiguous."""
    _reduce_full(M, ip, w, out.reshape(out.size), 0)


def prepare(coords: np.ndarray, eta: np.ndarray, ip: np.ndarray, w: np.ndarray) -> None:
    """``q``, ``v = S eta`` and ``coords_dot`` of ``(coords, eta)`` into the pack's views."""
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
    """``out = Mbar^-1 (Bbar tau - S^T nle - fr * eta - dist)``; returns a status."""
    _set_inputs(tau, fr, dist, ip, w)
    es = ip[O_ES]
    for a in range(ip[N]):
        w[es + a] = eta[a]
    return _solve_stage(M, nle, ip, w, es, out, 0)


def rk4_stage(s: int, M: np.ndarray, nle: np.ndarray, ip: np.ndarray, w: np.ndarray) -> int:
    """Finish RK4 stage ``s`` (0-3) with Pinocchio's ``M`` and ``nle`` at the pack's ``q``, ``v``.

    Stages 0-2 then prepare the next stage's ``q``, ``v``; stage 3 writes the new state (the
    classical RK4 combination, in the reference path's order of operations), prepares
    stage 0 of the next step at it (so :attr:`Pack.q` is then the new state's
    configuration) and returns ``STATE_NONFINITE`` / ``STATE_BEYOND_BOUNDS`` / ``OK``.
    The step's inputs come from :func:`rk4_first`; :func:`prepare` starts from a new state.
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
    if not (_all_finite(w, coords, nv) and _all_finite(w, eta, n)):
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
    stage 3): ``M``, ``nle`` are Pinocchio's at the pack's ``q``, ``v``.
    """
    w[ip[O_H]] = h
    _set_inputs(tau, fr, dist, ip, w)
    return rk4_stage(0, M, nle, ip, w)


def record(
    k: int,
    tau: np.ndarray,
    bound: float,
    log_coords: np.ndarray,
    log_eta: np.ndarray,
    log_tau: np.ndarray,
    ip: np.ndarray,
    w: np.ndarray,
) -> bool:
    """Row ``k`` of the state and torque logs from the pack's state and ``tau``; ``tau_ok``."""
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
    """Every entry finite and none with ``|tau_i| > bound`` (the reference path's test)."""
    for i in range(len(tau)):  # noqa: SIM110
        if not math.isfinite(tau[i]) or abs(tau[i]) > bound:
            return False
    return True


class Interpreted:
    """The functions above for the reference path, run by CPython (:func:`interpreted`).

    Attribute names as :mod:`mmctrl._kernels`: the public functions, the status codes and
    :class:`Pack`.
    """

    def __init__(self) -> None:
        for name in PUBLIC:
            setattr(self, name, interpreted(globals()[name], ("w", "q", "out")))
        self.OK, self.NONFINITE_MATRIX, self.NONFINITE_RHS = OK, NONFINITE_MATRIX, NONFINITE_RHS
        self.STATE_NONFINITE, self.STATE_BEYOND_BOUNDS = STATE_NONFINITE, STATE_BEYOND_BOUNDS
        self.Pack = Pack


#: the functions the fast path and :class:`Interpreted` expose
PUBLIC = (
    "configure",
    "lift",
    "project",
    "reduce_upper",
    "reduce_full",
    "prepare",
    "forward",
    "rk4_stage",
    "rk4_first",
    "record",
    "tau_ok",
)
#: the functions :func:`mmctrl._kernels.compile_family` compiles (helpers first)
KERNELS = (
    "_configure",
    "_lift",
    "_project",
    "_reduce_upper",
    "_reduce_full",
    "_all_finite",
    "_cholesky_solve",
    "_stage_inputs",
    "_solve_stage",
    "_set_inputs",
    "tau_ok",
    *(name for name in PUBLIC if name != "tau_ok"),
)
