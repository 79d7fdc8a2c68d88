r"""One control tick of each built-in controller, as plain Python on flat buffers.

This module is the *single source* of the controllers' per-tick arithmetic on their fast
and reference paths; it imports neither numba nor Pinocchio. The same functions run two
ways:

* **fast path**: :func:`mmctrl._kernels.compile_family` compiles them with numba (``njit``,
  ``error_model="numpy"``, no ``fastmath``: LLVM may neither reassociate nor contract
  ``a * b + c`` into a fused multiply-add);
* **reference path** (``fast=False``, ``MMCTRL_PURE_PYTHON=1`` or numba not installed):
  CPython runs them as written (:class:`Interpreted`, on Python lists copied from and back
  to the same buffers), with :mod:`math` for ``exp``, ``tanh``, ``sin``, ``cos`` and
  ``sqrt``: the C library's functions, which the compiled code calls too.

Both paths therefore perform the same IEEE-754 double operations in the same order and
return bit-identical results (``tests/test_closed_loop_fast.py`` runs both in closed loop
and compares every logged number exactly). That matters: with its hidden-layer adaptation
(eqs. 30-31) HSMNN amplifies a last-bit difference of its inputs about twofold per tick
during the large-error transient of Case A (ticks 100-170), so two implementations that
differ by one rounding end with metrics about 1e-5 apart. The plain numpy formulas (each
controller's ``_control`` and :mod:`~mmctrl.controllers.kinematic`) stay the readable
specification and the trusted reference of the maths; the tests check these functions
against them on random states (to 1e-12) and in closed loop where the loop does not
amplify rounding. They cannot be bit-identical to any compiled code: numpy's SIMD ``exp``
and ``tanh`` differ from the C library's in the last bit for some arguments, and BLAS sums
matrix products in an order of its own.

Rules the code below keeps so that both executions agree: explicit loops, no reductions by
numpy or BLAS, no ``min``/``max`` built-ins on values that may be NaN (numba and CPython
disagree on NaN there; comparisons are written out), no ``math.hypot`` (CPython has its own
algorithm), sums accumulated left to right, ``%`` only on floats (numpy's and Python's
``mod`` agree). Where the paths may still differ: for a non-finite measured state CPython's
``math.sin`` raises ValueError where compiled code returns NaN (the simulator never hands a
controller such a state), and a division by an exact zero, which no parameter in its
documented range produces, raises ZeroDivisionError on the reference path.

Data layout (as in :mod:`mmctrl._kernels`): ``ip`` (int64) holds sizes, options and index
maps, its first :data:`HEADER` entries named by the constants below (``W_*`` entries are
offsets into ``w``); ``w`` (float64) holds gains, constant matrices, the controller's states
and their rates, and scratch. :class:`Layout` builds both. Every tick writes the torque and
all logged signals into one fresh vector ``out``:

    tau (n) | e (3) | z1 (n_arm) | e_s (n) | V_cd (n) | V_cd_dot (n) | extras | V_kin, lyapunov, ...

(extras and the trailing scalars per controller: see each tick). Functions return a status
(:data:`OK`, :data:`ALPHA_BOUND`, :data:`SINGULAR`) that the Python side turns into the
numpy path's exceptions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._stepper import interpreted

__all__ = [
    "ALPHA_BOUND",
    "HEADER",
    "KERNELS",
    "OK",
    "SINGULAR",
    "Interpreted",
    "Layout",
    "bsc_kinematics",
    "bsc_torque",
    "ctc_accel",
    "ctc_torque",
    "nn_tick",
    "smnn_tick",
]

# ------------------------------------------------------------------------ status codes
OK = 0
ALPHA_BOUND = 1  # Tsai's law: 1 + alpha e1 <= 0 (or not finite)
SINGULAR = 2  # BSC: a diagonal block of Mbar is singular

# --------------------------------------------------------------------- header of ``ip``
N, NV, NARM, LAW, NNZ, NSUB, NHID, NX, SWITCH, FLAGS, RATES = range(11)
I_ARM, I_CP, I_RW, I_SUB, I_SID = 11, 12, 13, 14, 15  # offsets into ip
W_SV, W_GAIN, W_KARM, W_BINV, W_MBAR, W_CBAR = 16, 17, 18, 19, 20, 21  # offsets into w
W_PAR, W_GV, W_X, W_DX, W_TMP = 22, 23, 24, 25, 26
O_X, O_F = 27, 28  # offsets into ``out``: the controller's arrays, then the scalars
HEADER = 29

KANAYAMA, TSAI = 0, 1  # LAW
SGN, TANH, SAT = 0, 1, 2  # SWITCH
SAMPLED_LAYER, KINEMATIC_FF, MODEL_FF = 1, 2, 4  # FLAGS bits of SMNN
CROSS_TERM, INTERACTION = 1, 2  # FLAGS bits of BSC

TWO_PI = 2.0 * math.pi
SERIES_LIMIT = 1e-2  # as kinematic._SERIES_LIMIT: below it the sinc derivative is a series


class Layout:
    """Builds ``ip`` and ``w`` of one controller: named integer maps and float segments.

    ``ints(slot, values)`` appends values to ``ip`` and stores their offset in
    ``ip[slot]``; ``floats(slot, values_or_size)`` reserves a segment of ``w`` (zeros, or
    the given values) and stores its offset in ``ip[slot]``; ``set(slot, value)`` sets a
    header entry. :meth:`build` returns ``(ip, w)``.
    """

    def __init__(self) -> None:
        self.header = np.zeros(HEADER, dtype=np.int64)
        self._ints: list[int] = []
        self._floats: list[np.ndarray] = []
        self._size = 0

    def set(self, slot: int, value: int) -> None:
        self.header[slot] = int(value)

    def ints(self, slot: int, values: Sequence[int] | np.ndarray) -> None:
        self.header[slot] = HEADER + len(self._ints)
        self._ints.extend(int(v) for v in values)

    def floats(self, slot: int, values: int | Sequence[float] | np.ndarray) -> None:
        data = np.zeros(values) if isinstance(values, int) else np.asarray(values, dtype=float)
        self.header[slot] = self._size
        self._floats.append(data.ravel())
        self._size += data.size

    def build(self) -> tuple[np.ndarray, np.ndarray]:
        ip = np.concatenate([self.header, np.array(self._ints, dtype=np.int64)])
        w = np.concatenate([np.zeros(0), *self._floats])
        return ip, w


# ----------------------------------------------------------------------------- helpers
def _wrap(angle: float) -> float:
    """``pi - mod(pi - angle, 2 pi)``; ``%`` has numpy's ``mod`` semantics (divisor's sign)."""
    return math.pi - (math.pi - angle) % TWO_PI


def _lift(src: np.ndarray, s0: int, ip: np.ndarray, w: np.ndarray, dst: np.ndarray) -> None:
    """``dst = S src[s0:s0+n]`` (``dst`` has nv entries)."""
    cp, rw, sv = ip[I_CP], ip[I_RW], ip[W_SV]
    for i in range(ip[NV]):
        dst[i] = 0.0
    for a in range(ip[N]):
        x = src[s0 + a]
        for p in range(ip[cp + a], ip[cp + a + 1]):
            dst[ip[rw + p]] += w[sv + p] * x


def _project(src: np.ndarray, ip: np.ndarray, w: np.ndarray, d0: int) -> None:
    """``w[d0:d0+n] = S^T src``."""
    cp, rw, sv = ip[I_CP], ip[I_RW], ip[W_SV]
    for a in range(ip[N]):
        acc = 0.0
        for p in range(ip[cp + a], ip[cp + a + 1]):
            acc += w[sv + p] * src[ip[rw + p]]
        w[d0 + a] = acc


def _reduce(M: np.ndarray, upper: bool, ip: np.ndarray, w: np.ndarray, d0: int) -> None:
    """``w[d0:d0+n*n] = S^T M S`` (row-major); ``upper``: M symmetric, read above the diagonal.

    With ``upper`` the result is exactly symmetric (crba fills the upper triangle only).
    """
    n, cp, rw, sv = ip[N], ip[I_CP], ip[I_RW], ip[W_SV]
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
            w[d0 + a * n + b] = acc
            if upper:
                w[d0 + b * n + a] = acc


def _matvec(
    w: np.ndarray, a0: int, n: int, x: np.ndarray, x0: int, dst: np.ndarray, d0: int
) -> None:
    """``dst[d0:d0+n] = A x[x0:x0+n]`` for the row-major ``A = w[a0:a0+n*n]``."""
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += w[a0 + i * n + j] * x[x0 + j]
        dst[d0 + i] = acc


def _block_energy(ip: np.ndarray, w: np.ndarray, m0: int, x: np.ndarray, x0: int) -> float:
    """``sum_j x_j^T Mbar_jj x_j / 2`` over the subsystems (:func:`velocity_error_energy`)."""
    n, sub = ip[N], ip[I_SUB]
    acc = 0.0
    for s in range(ip[NSUB]):
        for p in range(ip[sub + s], ip[sub + s + 1]):
            a = ip[sub + ip[NSUB] + 1 + p]
            row = 0.0
            for r in range(ip[sub + s], ip[sub + s + 1]):
                b = ip[sub + ip[NSUB] + 1 + r]
                row += w[m0 + a * n + b] * x[x0 + b]
            acc += x[x0 + a] * row
    return 0.5 * acc


def _sum_squares(w: np.ndarray, start: int, size: int) -> float:
    acc = 0.0
    for i in range(start, start + size):
        acc += w[i] * w[i]
    return acc


def _kinematics(
    ip: np.ndarray,
    w: np.ndarray,
    coords: np.ndarray,
    eta: np.ndarray,
    ref: np.ndarray,
    out: np.ndarray,
) -> int:
    """The kinematic step (eqs. 8-10, 13): e, z1, e_s, V_cd, V_cd_dot and V_kin into ``out``.

    ``ref``: the reference row (:meth:`mmctrl.reference.Reference.table`: x, y, th, v,
    omega, v_dot, omega_dot, then q_d, dq_d, ddq_d).

    :class:`~mmctrl.controllers.kinematic.KinematicLaw` term by term (``kanayama_law``,
    ``tsai_law`` with ``tsai_phi``, ``arm_law`` and their Lyapunov functions). Returns
    :data:`ALPHA_BOUND` (with ``e`` written) when Tsai's ``1 + alpha e1 > 0`` fails.
    """
    n, narm = ip[N], ip[NARM]
    oe = n
    oz = oe + 3
    oes = oz + narm
    ovc = oes + n
    ovd = ovc + n
    vr, wr, vr_dot, wr_dot = ref[3], ref[4], ref[5], ref[6]
    th = coords[2]
    dx = ref[0] - coords[0]
    dy = ref[1] - coords[1]
    c = math.cos(th)
    s = math.sin(th)
    e1 = c * dx + s * dy
    e2 = -s * dx + c * dy
    e3 = _wrap(ref[2] - th)
    out[oe] = e1
    out[oe + 1] = e2
    out[oe + 2] = e3
    g = ip[W_GAIN]
    k1, k2 = w[g], w[g + 1]
    v, om = eta[0], eta[1]
    alpha = 0.0
    denom = 1.0
    if ip[LAW] == TSAI:
        alpha = w[g + 3]
        denom = 1.0 + alpha * e1
        if not (denom > 0.0 and math.isfinite(denom)):
            return ALPHA_BOUND
    s3 = math.sin(e3)
    c3 = math.cos(e3)
    de1 = om * e2 - v + vr * c3
    de2 = -om * e1 + vr * s3
    de3 = wr - om
    v_c = vr * c3 + k1 * e1
    v_c_dot = vr_dot * c3 - vr * s3 * de3 + k1 * de1
    if ip[LAW] == TSAI:
        delta = w[g + 2]
        eb = e3 + alpha * e2
        deb = de3 + alpha * de2
        # tsai_phi: sinc(a/2) cos(b/2) with a = e3 + alpha e2, b = e3 - alpha e2
        b = e3 - alpha * e2
        x = 0.5 * eb
        x2 = x * x
        if math.fabs(x) < SERIES_LIMIT:
            sa = 1.0 - x2 / 6.0 + x2 * x2 / 120.0
            dsa = x * (-1.0 / 3.0 + x2 * (1.0 / 30.0 - x2 / 840.0))
        else:
            sa = math.sin(x) / x
            dsa = (x * math.cos(x) - math.sin(x)) / x2
        cb = math.cos(0.5 * b)
        sb = math.sin(0.5 * b)
        phi = sa * cb
        dphi_da = 0.5 * dsa * cb
        dphi_db = -0.5 * sa * sb
        dphi = alpha * (dphi_da - dphi_db) * de2 + (dphi_da + dphi_db) * de3
        num = wr + alpha * vr * s3 + k2 * delta * eb + delta * vr * e2 * phi
        num_dot = (
            wr_dot
            + alpha * (vr_dot * s3 + vr * c3 * de3)
            + k2 * delta * deb
            + delta * (vr_dot * e2 * phi + vr * de2 * phi + vr * e2 * dphi)
        )
        w_c = num / denom
        w_c_dot = (num_dot - w_c * alpha * de1) / denom
        v_base = 0.5 * (e1 * e1 + e2 * e2) + eb * eb / (2.0 * delta)
    else:
        k3 = w[g + 2]
        w_c = wr + k2 * vr * e2 + k3 * vr * s3
        w_c_dot = wr_dot + k2 * (vr_dot * e2 + vr * de2) + k3 * (vr_dot * s3 + vr * c3 * de3)
        v_base = 0.5 * (e1 * e1 + e2 * e2) + (1.0 - c3) / k2
    out[ovc] = v_c
    out[ovc + 1] = w_c
    out[ovd] = v_c_dot
    out[ovd + 1] = w_c_dot
    ia, ka = ip[I_ARM], ip[W_KARM]
    v_arm = 0.0
    oq, odq, oddq = 7, 7 + narm, 7 + 2 * narm  # q_d, dq_d, ddq_d in the reference row
    for j in range(narm):
        z = coords[ip[ia + j]] - ref[oq + j]
        K = w[ka + j]
        out[oz + j] = z
        out[ovc + 2 + j] = -K * z + ref[odq + j]
        out[ovd + 2 + j] = -K * (eta[2 + j] - ref[odq + j]) + ref[oddq + j]
        v_arm += z * z
    for i in range(n):
        out[oes + i] = out[ovc + i] - eta[i]
    out[ip[O_F]] = v_base + 0.5 * v_arm
    return OK


def _coupling(ip: np.ndarray, w: np.ndarray, out: np.ndarray, d0: int) -> None:
    """The base law's backstepping cross term c(e) (``kanayama_coupling``, ``tsai_coupling``)."""
    g, oe = ip[W_GAIN], ip[N]
    e1, e2, e3 = out[oe], out[oe + 1], out[oe + 2]
    w[d0] = e1
    if ip[LAW] == TSAI:
        alpha = w[g + 3]
        w[d0 + 1] = (1.0 + alpha * e1) * (e3 + alpha * e2) / w[g + 2]
    else:
        w[d0 + 1] = math.sin(e3) / w[g + 1]


def _solve_block(
    w: np.ndarray, m0: int, n: int, ip: np.ndarray, p0: int, m: int, rhs: int, work: int
) -> int:
    """Solve ``Mbar[idx, idx] x = w[rhs:rhs+m]`` in place, ``idx = ip[p0:p0+m]``.

    Gaussian elimination with partial pivoting (LAPACK ``gesv``'s algorithm) on a copy in
    ``w[work:work+m*m]``; returns :data:`SINGULAR` on an exactly zero pivot.
    """
    for r in range(m):
        for c in range(m):
            w[work + r * m + c] = w[m0 + ip[p0 + r] * n + ip[p0 + c]]
    for k in range(m):
        piv = k
        big = math.fabs(w[work + k * m + k])
        for r in range(k + 1, m):
            cand = math.fabs(w[work + r * m + k])
            if cand > big:
                piv = r
                big = cand
        if w[work + piv * m + k] == 0.0:
            return SINGULAR
        if piv != k:
            for c in range(m):
                tmp = w[work + k * m + c]
                w[work + k * m + c] = w[work + piv * m + c]
                w[work + piv * m + c] = tmp
            tmp = w[rhs + k]
            w[rhs + k] = w[rhs + piv]
            w[rhs + piv] = tmp
        d = w[work + k * m + k]
        for r in range(k + 1, m):
            f = w[work + r * m + k] / d
            for c in range(k + 1, m):
                w[work + r * m + c] -= f * w[work + k * m + c]
            w[rhs + r] -= f * w[rhs + k]
    for r in range(m - 1, -1, -1):
        acc = w[rhs + r]
        for c in range(r + 1, m):
            acc -= w[work + r * m + c] * w[rhs + c]
        w[rhs + r] = acc / w[work + r * m + r]
    return OK


# ------------------------------------------------------------------------------- CTC
def ctc_accel(
    ip: np.ndarray,
    w: np.ndarray,
    dt: float,
    coords: np.ndarray,
    eta: np.ndarray,
    ref: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    out: np.ndarray,
) -> int:
    """CTC, part 1: kinematics, ``u = Vdot_cd + K4 e_s``, ``v = S eta`` and ``a = S u``.

    ``dt`` is not used (CTC has no states): the ticks all take the same leading arguments.

    The caller then evaluates ``pin.rnea(q, v, a) = M S u + C S eta + g``, whose projection
    ``S^T`` is ``Mbar u + Cbar eta + Gbar`` (``Sdot = 0``): one Pinocchio call instead of
    crba, nonLinearEffects and a matrix product. ``out`` scalars: V_kin, lyapunov.
    """
    status = _kinematics(ip, w, coords, eta, ref, out)
    if status != OK:
        return status
    n, narm = ip[N], ip[NARM]
    oes = n + 3 + narm
    ovd = oes + 2 * n
    gv, u = ip[W_GV], ip[W_TMP]
    ss = 0.0
    for i in range(n):
        es = out[oes + i]
        w[u + i] = out[ovd + i] + w[gv + i] * es
        ss += es * es
    _lift(eta, 0, ip, w, v)
    _lift(w, u, ip, w, a)
    out[ip[O_F] + 1] = 0.5 * ss
    return OK


def ctc_torque(ip: np.ndarray, w: np.ndarray, tau_joint: np.ndarray, out: np.ndarray) -> int:
    """CTC, part 2: ``tau = Bbar^-1 S^T tau_joint`` into ``out[:n]``."""
    n, t = ip[N], ip[W_TMP] + ip[N]
    _project(tau_joint, ip, w, t)
    _matvec(w, ip[W_BINV], n, w, t, out, 0)
    return OK


# ------------------------------------------------------------------------------- BSC
def bsc_kinematics(
    ip: np.ndarray,
    w: np.ndarray,
    dt: float,
    coords: np.ndarray,
    eta: np.ndarray,
    ref: np.ndarray,
    v: np.ndarray,
    out: np.ndarray,
) -> int:
    """BSC, part 1: kinematics, the cross term c(e) and ``v = S eta`` (for the Coriolis matrix).

    ``dt`` is not used (BSC has no states): the ticks all take the same leading arguments.
    """
    status = _kinematics(ip, w, coords, eta, ref, out)
    if status != OK:
        return status
    _coupling(ip, w, out, ip[W_TMP])
    _lift(eta, 0, ip, w, v)
    return OK


def bsc_torque(
    ip: np.ndarray,
    w: np.ndarray,
    eta: np.ndarray,
    M: np.ndarray,
    C: np.ndarray,
    g: np.ndarray,
    out: np.ndarray,
) -> int:
    """BSC, part 2, eqs. (11)-(12) as block acceleration commands (see :mod:`.bsc`).

    ``M``, ``C``, ``g``: Pinocchio's crba, Coriolis matrix and gravity at ``(q, S eta)``.
    ``out`` scalars: V_kin, lyapunov (``V_b``). Returns :data:`SINGULAR` when a diagonal
    block of ``Mbar`` is singular (where ``np.linalg.solve`` raises).
    """
    n, narm = ip[N], ip[NARM]
    oz = n + 3
    oes = oz + narm
    ovd = oes + 2 * n
    mb, cb = ip[W_MBAR], ip[W_CBAR]
    cpl = ip[W_TMP]
    acc_ = cpl + 2  # commanded accelerations a (n)
    gbar = acc_ + n  # Gbar (n)
    rhs = gbar + n  # block right-hand side (up to n)
    work = rhs + n  # elimination workspace (up to n*n)
    gv = ip[W_GV]  # K4 (2) then K_b (n_arm)
    sub, nsub = ip[I_SUB], ip[NSUB]
    idx0 = sub + nsub + 1
    _reduce(M, True, ip, w, mb)
    _reduce(C, False, ip, w, cb)
    _project(g, ip, w, gbar)
    cross = (ip[FLAGS] & CROSS_TERM) != 0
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
        status = _solve_block(w, mb, n, ip, idx0 + p0, m, rhs, work)
        if status != OK:
            return status
        for r in range(m):
            i = ip[idx0 + p0 + r]
            if s == 0:
                w[acc_ + i] = out[ovd + i] + w[rhs + r]
            else:
                w[acc_ + i] = out[ovd + i] - w[rhs + r]
    lyap = out[ip[O_F]] + _block_energy(ip, w, mb, out, oes)
    if (ip[FLAGS] & INTERACTION) == 0:  # Mbar * mask, Cbar * mask
        sid = ip[I_SID]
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
    _matvec(w, ip[W_BINV], n, w, rhs, out, 0)
    out[ip[O_F] + 1] = lyap
    return OK


# -------------------------------------------------------------------------------- NN
def nn_tick(
    ip: np.ndarray,
    w: np.ndarray,
    dt: float,
    coords: np.ndarray,
    eta: np.ndarray,
    ref: np.ndarray,
    M: np.ndarray,
    out: np.ndarray,
) -> int:
    """The Fierro-Lewis NN tick (see :mod:`.nn`): Euler step of W, V, then the control law.

    ``dt < 0`` on the first tick after a reset (nothing to integrate). States in ``w``:
    ``W`` (hidden x n) then ``V`` (n_x x hidden), row-major; their rates follow at ``W_DX``.
    ``out`` extras: f_hat (n); scalars: V_kin, lyapunov, W_norm, V_norm.
    """
    n, narm, hid, nx = ip[N], ip[NARM], ip[NHID], ip[NX]
    oW, dW = ip[W_X], ip[W_DX]
    oV, dV = oW + hid * n, dW + hid * n
    if dt >= 0.0 and ip[RATES] == 1:
        for i in range(hid * n + nx * hid):
            w[oW + i] = w[oW + i] + dt * w[dW + i]
    status = _kinematics(ip, w, coords, eta, ref, out)
    if status != OK:
        return status
    oes = n + 3 + narm
    ovc = oes + n
    ox, of = ip[O_X], ip[O_F]
    par, gv = ip[W_PAR], ip[W_GV]
    F, G, kappa, K_Z, Z_M = w[par], w[par + 1], w[par + 2], w[par + 3], w[par + 4]
    x = ip[W_TMP]  # x (n_x), h, sig, dsig, W e (hidden each), tau_bar (n)
    h = x + nx
    sg = h + hid
    ds = sg + hid
    we = ds + hid
    tb = we + hid
    for i in range(n):
        w[x + i] = eta[i]
    for i in range(2 * n):  # V_cd then V_cd_dot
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
    W_norm = math.sqrt(_sum_squares(w, oW, hid * n))
    V_norm = math.sqrt(_sum_squares(w, oV, nx * hid))
    Z_norm = math.sqrt(W_norm * W_norm + V_norm * V_norm)
    robust = K_Z * (Z_norm + Z_M)
    ee = 0.0
    for i in range(n):
        e = out[oes + i]
        w[tb + i] = out[ox + i] + w[gv + i] * e + robust * e
        ee += e * e
    _matvec(w, ip[W_BINV], n, w, tb, out, 0)
    ke = kappa * math.sqrt(ee)
    for j in range(hid):
        acc = 0.0
        lead = w[sg + j] - w[ds + j] * w[h + j]
        for i in range(n):
            e = out[oes + i]
            acc += w[oW + j * n + i] * e
            w[dW + j * n + i] = F * (lead * e - ke * w[oW + j * n + i])
        w[we + j] = w[ds + j] * acc
    for i in range(nx):
        xi = w[x + i]
        for j in range(hid):
            w[dV + i * hid + j] = G * (xi * w[we + j] - ke * w[oV + i * hid + j])
    ip[RATES] = 1
    mb = ip[W_MBAR]
    _reduce(M, True, ip, w, mb)
    quad = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += w[mb + i * n + j] * out[oes + j]
        quad += out[oes + i] * row
    out[of + 1] = out[of] + 0.5 * quad
    out[of + 2] = W_norm
    out[of + 3] = V_norm
    return OK


# --------------------------------------------------------------------------- SMNN
def smnn_tick(
    ip: np.ndarray,
    w: np.ndarray,
    dt: float,
    coords: np.ndarray,
    eta: np.ndarray,
    ref: np.ndarray,
    M: np.ndarray,
    bias: np.ndarray,
    out: np.ndarray,
) -> int:
    """The SMNN / HSMNN tick (see :mod:`.smnn`): Euler step of the states, then eq. (21)/(22).

    ``dt < 0`` on the first tick after a reset. States in ``w`` at ``W_X`` (rates at
    ``W_DX``, same layout): the surface integral (n), ``W`` (n x k), ``V`` (k x n), ``m``,
    ``c`` (k each), ``psi``. ``M``: crba at q; ``bias``: the reduced ``Cbar eta + Gbar``
    (read only with ``model_feedforward``). ``out`` extras: S, U_nn, U_s (n each); scalars:
    V_kin, lyapunov, psi, W_norm, V_norm, m_norm, c_min, layer.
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
        c_min = w[par + 6]
        for j in range(k):
            cj = w[oc + j] + dt * w[dI + oc - oI + j]
            if cj < c_min:
                cj = c_min
            w[oc + j] = cj
        w[ops] = w[ops] + dt * w[dI + ops - oI]
    status = _kinematics(ip, w, coords, eta, ref, out)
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
    layer = w[par + 5]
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
    _reduce(M, True, ip, w, mb)
    _matvec(w, mb, n, w, uu, w, gen)
    if (flags & MODEL_FF) != 0:
        for i in range(n):
            w[gen + i] = w[gen + i] + bias[i]
    _matvec(w, ip[W_BINV], n, w, gen, out, 0)
    # rates of eqs. (29)-(31) for the next tick
    eta1, eta2, eta3, eta4, eta5 = w[par], w[par + 1], w[par + 2], w[par + 3], w[par + 4]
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
    out[of + 1] = out[of] + _block_energy(ip, w, mb, out, oes) + 0.5 * ss
    out[of + 2] = psi
    out[of + 3] = math.sqrt(_sum_squares(w, oW, n * k))
    out[of + 4] = math.sqrt(_sum_squares(w, oV, k * n))
    out[of + 5] = math.sqrt(_sum_squares(w, om, k))
    out[of + 6] = c_low
    out[of + 7] = layer
    return OK


class Interpreted:
    """The ticks for the reference path: the functions above, run by CPython on lists.

    :func:`mmctrl._stepper.interpreted` wraps each: 1-D arrays become Python lists, and
    those a tick writes (``ip``, ``w``, ``v``, ``a``, ``out``) are copied back.
    """

    TICKS = ("ctc_accel", "ctc_torque", "bsc_kinematics", "bsc_torque", "nn_tick", "smnn_tick")

    def __init__(self) -> None:
        for name in self.TICKS:
            setattr(self, name, interpreted(globals()[name], ("ip", "w", "v", "a", "out")))


#: the functions :func:`mmctrl._kernels.compile_family` compiles (helpers first)
KERNELS = (
    "_wrap",
    "_lift",
    "_project",
    "_reduce",
    "_matvec",
    "_block_energy",
    "_sum_squares",
    "_kinematics",
    "_coupling",
    "_solve_block",
    "ctc_accel",
    "ctc_torque",
    "bsc_kinematics",
    "bsc_torque",
    "nn_tick",
    "smnn_tick",
)
