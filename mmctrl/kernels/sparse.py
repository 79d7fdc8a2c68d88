"""The sparse reduction ``x -> S x``, ``x -> S^T x``, ``M -> S^T M S`` and a small Cholesky
solve: written once, called by the plant's kernels and the controllers' ticks.

Plain Python on flat buffers (see :mod:`mmctrl.kernels.family` for how it runs compiled
and interpreted). ``S`` is stored column by column (CSC) in the :data:`SPARSE` segments
that every kernel layout starts with (:func:`mmctrl.kernels.layout.Layout` puts them
first): sizes ``ip[N]``, ``ip[NV]``, ``ip[NNZ]``, the column pointers at ``ip[ip[CP]:]``,
the row indices at ``ip[ip[RW]:]`` and the values at ``w[ip[SV]:]``. Rules that keep the
compiled and interpreted runs identical: explicit loops, sums left to right, no numpy
reductions, ``math`` functions only.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "CP",
    "INLINE",
    "N",
    "NNZ",
    "NONFINITE_MATRIX",
    "NONFINITE_RHS",
    "NV",
    "OK",
    "RW",
    "SPARSE",
    "SV",
    "all_finite",
    "cholesky_solve",
    "cholesky_substitute",
    "csc_columns",
    "lift",
    "matvec",
    "project",
    "reduce",
]

#: the header slots every kernel layout starts with (see the module docstring)
SPARSE = ("N", "NV", "NNZ", "CP", "RW", "SV")
N, NV, NNZ, CP, RW, SV = range(len(SPARSE))

#: the functions compiled inlined into their callers (numba's ``inline="always"``, see
#: :mod:`mmctrl.kernels.family`): ``matvec``, called once per RK4 step and per tick
INLINE = ("matvec",)

OK = 0
NONFINITE_MATRIX = -1  # the matrix has a NaN or an infinity
NONFINITE_RHS = -2  # the right-hand side has a NaN or an infinity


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


def lift(src: np.ndarray, s0: int, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+nv] = S src[s0:s0+n]``.

    ``ip``, ``w``: any kernel layout's header (starting with :data:`SPARSE`) and float64
    buffer, which hold ``S`` in CSC.
    """
    cp, rw, sv = ip[CP], ip[RW], ip[SV]
    for i in range(ip[NV]):
        dst[d0 + i] = 0.0
    for a in range(ip[N]):
        x = src[s0 + a]
        for p in range(ip[cp + a], ip[cp + a + 1]):
            dst[d0 + ip[rw + p]] += w[sv + p] * x


def project(src: np.ndarray, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int) -> None:
    """``dst[d0:d0+n] = S^T src``.

    ``ip``, ``w``: any kernel layout's header (starting with :data:`SPARSE`) and float64
    buffer, which hold ``S`` in CSC.
    """
    cp, rw, sv = ip[CP], ip[RW], ip[SV]
    for a in range(ip[N]):
        acc = 0.0
        for p in range(ip[cp + a], ip[cp + a + 1]):
            acc += w[sv + p] * src[ip[rw + p]]
        dst[d0 + a] = acc


def reduce(
    M: np.ndarray, upper: bool, ip: np.ndarray, w: np.ndarray, dst: np.ndarray, d0: int
) -> None:
    """``dst[d0:d0+n*n] = S^T M S`` (row-major); ``upper``: M symmetric, read above the diagonal.

    With ``upper`` the result is exactly symmetric (crba fills the upper triangle only).
    ``ip``, ``w``: any kernel layout's header (starting with :data:`SPARSE`) and float64
    buffer, which hold ``S`` in CSC.
    """
    n, cp, rw, sv = ip[N], ip[CP], ip[RW], ip[SV]
    for a in range(n):
        for b in range(a if upper else 0, n):
            acc = 0.0
            for p in range(ip[cp + a], ip[cp + a + 1]):
                i = ip[rw + p]
                for r in range(ip[cp + b], ip[cp + b + 1]):
                    j = ip[rw + r]
                    if upper and i > j:
                        acc += w[sv + p] * w[sv + r] * M[j, i]
                    else:
                        acc += w[sv + p] * w[sv + r] * M[i, j]
            dst[d0 + a * n + b] = acc
            if upper:
                dst[d0 + b * n + a] = acc


def matvec(
    w: np.ndarray, a0: int, n: int, x: np.ndarray, x0: int, dst: np.ndarray, d0: int
) -> None:
    """``dst[d0:d0+n] = A x[x0:x0+n]`` for the row-major ``A = w[a0:a0+n*n]``."""
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += w[a0 + i * n + j] * x[x0 + j]
        dst[d0 + i] = acc


def all_finite(x: np.ndarray, start: int, size: int) -> bool:
    """``x[start:start+size]`` has no NaN and no infinity."""
    for i in range(start, start + size):  # noqa: SIM110 (explicit loops compile best in numba)
        if not math.isfinite(x[i]):
            return False
    return True


def cholesky_solve(w: np.ndarray, a0: int, b0: int, n: int, dst: np.ndarray, d0: int) -> int:
    """Solve ``A x = b`` for SPD ``A = w[a0:a0+n*n]`` (row-major) and ``b = w[b0:b0+n]``.

    Factors ``A = L L^T`` in place (lower triangle), then substitutes forward and back into
    ``dst[d0:d0+n]``. Returns ``OK``, ``NONFINITE_MATRIX``, ``NONFINITE_RHS`` or ``k > 0``
    when the k-th leading minor is not positive definite (LAPACK's ``potrf`` convention).
    """
    if not all_finite(w, a0, n * n):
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
    return cholesky_substitute(w, a0, b0, n, dst, d0)


def cholesky_substitute(w: np.ndarray, a0: int, b0: int, n: int, dst: np.ndarray, d0: int) -> int:
    """Solve ``L L^T x = b`` for the factor ``L`` that :func:`cholesky_solve` left at
    ``w[a0:a0+n*n]`` (lower triangle) and ``b = w[b0:b0+n]``, into ``dst[d0:d0+n]``.
    Returns ``OK`` or ``NONFINITE_RHS``."""
    if not all_finite(w, b0, n):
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
