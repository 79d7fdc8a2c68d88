r"""What every controller tick shares (kinematics, block energies, a block solve), the
layout of the ticks' buffers, and the rules that keep compiled and interpreted equal.

The modules of :mod:`mmctrl.kernels.ticks` (one per law family) are the *single source* of
the controllers' per-tick arithmetic on their compiled and interpreted paths; they import
neither numba nor Pinocchio. The same functions run two ways:

* ``"compiled"``: :data:`mmctrl.kernels.ticks.FAMILY` compiles them with numba (``njit``,
  ``error_model="numpy"``, no ``fastmath``: LLVM may neither reassociate nor contract
  ``a * b + c`` into a fused multiply-add; see :mod:`mmctrl.kernels.family`);
* ``"interpreted"``: CPython runs them as written (on Python lists copied from and back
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
documented range produces, raises ZeroDivisionError on the interpreted path.

Data layout (:data:`TICK`, declared as in :mod:`mmctrl.kernels.layout`): ``ip`` (int64)
holds sizes, options and index maps, its first entries named by the slots below (``W_*``
entries are offsets into ``w``); ``w`` (float64) holds gains, constant matrices, the
controller's states and their rates, and scratch. :class:`~mmctrl.kernels.layout.Layout`
builds both. Every tick writes the torque and
all logged signals into one fresh vector ``out``, declared as :data:`OUT` (offsets in the
header at :data:`OUT_SLOTS`), the tick's extra arrays (offsets in its own header slots,
:class:`Spec`), then the scalars (:data:`SCALARS` and the tick's own, from ``ip[O_F]``):

    tau (n) | e (3) | z1 (n_arm) | e_s (n) | V_cd (n) | V_cd_dot (n) | V_raw (n_cf) | extras
    | V_kin, lyapunov, ...

(``n_cf`` is ``n`` with the command filter, 0 without: :func:`command_filter`.)

The Python side computes every offset from these declarations
(:class:`~mmctrl.kernels.layout.Segments`, one :class:`Spec` per tick module) and names the
logged signals from them. The tick modules read these slots through this module
(``from . import common as tick``, ``ip[tick.W_GV]``): numba resolves a module's attributes
at compile time and emits them as constants, as it does globals (the same machine code),
while the functions they call are imported by name, so that the family binds each to its
compiled copy (:meth:`mmctrl.kernels.family.Family.compiled`).
Functions return a status (:data:`OK`, :data:`ALPHA_BOUND`, :data:`SINGULAR`) that the
Python side turns into the numpy path's exceptions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..layout import BASE_WIDTH, Layout, Segments
from ..sparse import OK, SPARSE, N, cholesky_solve, matvec

#: a float64 (or int64) vector: the kernels' flat arguments
Vec = np.ndarray
#: a number of the base laws' shared formulas: a float in the ticks, a float or a numpy
#: array in :mod:`mmctrl.controllers.kinematic`
Num = Any

__all__ = [
    "ALPHA_BOUND",
    "CF_ZETA",
    "CMDF",
    "COMMAND_FILTER",
    "COMMAND_FILTER_SLOTS",
    "C_ACCEL",
    "C_SPEED",
    "C_WN",
    "C_X1",
    "C_X2",
    "velocity_task",
    "CROSS_TERM",
    "F_LYAP",
    "F_VKIN",
    "FLAGS",
    "INTERACTION",
    "I_ARM",
    "I_SID",
    "I_SUB",
    "KANAYAMA",
    "KINEMATIC_FF",
    "LAW",
    "MODEL_FF",
    "N",
    "NARM",
    "NHID",
    "NSUB",
    "NX",
    "Num",
    "OK",
    "OUT",
    "OUT_SLOTS",
    "O_E",
    "O_ES",
    "O_F",
    "O_VC",
    "O_VD",
    "O_VR",
    "O_Z1",
    "RATES",
    "SAMPLED_LAYER",
    "SAT",
    "SCALARS",
    "SERIES_LIMIT",
    "SGN",
    "SINGULAR",
    "SWITCH",
    "Spec",
    "TANH",
    "TICK",
    "TSAI",
    "TWO_PI",
    "Vec",
    "W_BINV",
    "W_CBAR",
    "W_CF",
    "W_DX",
    "W_GAIN",
    "W_GV",
    "W_KARM",
    "W_MBAR",
    "W_PAR",
    "W_TMP",
    "W_X",
    "ANTI_WINDUP",
    "block_energy",
    "command_filter",
    "coupling",
    "kanayama_turn",
    "kinematics",
    "project_ball",
    "saturate_command",
    "saturation_deficit",
    "sinc_and_derivative",
    "solve_block",
    "speed_command",
    "sum_squares",
    "tsai_numerator",
    "wrap",
]

# ------------------------------------------------------------------------ status codes
ALPHA_BOUND = 1  # Tsai's law: 1 + alpha e1 <= 0 (or not finite)
SINGULAR = 2  # BSC: a diagonal block of Mbar is singular

# ------------------------------------------------------ the declared layout of a tick
#: header slots: the sparse ones, sizes and options, offsets into ip (I_*), into w (W_*)
#: and into ``out`` (O_F: the scalars)
TICK = (
    *SPARSE,
    *("NARM", "LAW", "NSUB", "NHID", "NX", "SWITCH", "FLAGS", "RATES"),
    *("I_ARM", "I_SUB", "I_SID"),
    *("W_GAIN", "W_KARM", "W_BINV", "W_MBAR", "W_CBAR", "W_PAR", "W_GV", "W_X", "W_DX", "W_TMP"),
    "O_F",
    *("O_E", "O_Z1", "O_ES", "O_VC", "O_VD"),
    *("O_VR", "CMDF", "W_CF", "C_X1", "C_X2", "C_SPEED", "C_ACCEL", "C_WN"),
)
# the slot numbers, in the order of TICK (tests/test_kernels.py checks the two agree)
NARM, LAW, NSUB, NHID, NX, SWITCH, FLAGS, RATES = range(6, 14)
I_ARM, I_SUB, I_SID = range(14, 17)
W_GAIN, W_KARM, W_BINV, W_MBAR, W_CBAR, W_PAR, W_GV, W_X, W_DX, W_TMP = range(17, 27)
O_F = 27
O_E, O_Z1, O_ES, O_VC, O_VD = range(28, 33)
# the command filter (command_filter): raw V_cd in out, on/off, its segment in w and the
# offsets of its parts within it (COMMAND_FILTER)
O_VR, CMDF, W_CF = range(33, 36)
C_X1, C_X2, C_SPEED, C_ACCEL, C_WN = range(36, 41)

#: the segments of ``out`` every tick writes first (the controller's extras follow, then
#: :data:`SCALARS`); :data:`OUT_SLOTS` names the header entries of their offsets
OUT = Segments(
    ("tau", "n"),
    ("e", 3),
    ("z1", "n_arm"),
    ("e_s", "n"),
    ("V_cd", "n"),
    ("V_cd_dot", "n"),
    ("V_raw", "n_cf"),
)
OUT_SLOTS = {"e": O_E, "z1": O_Z1, "e_s": O_ES, "V_cd": O_VC, "V_cd_dot": O_VD, "V_raw": O_VR}
#: the command filter's segment at ``W_CF`` (:func:`command_filter`): its state ``x1``,
#: ``x2``, the speed and acceleration limits ``M``, ``R`` and ``omega_n``; the header slots
#: of their offsets within it
COMMAND_FILTER = Segments(("x1", "n"), ("x2", "n"), ("speed", "n"), ("accel", "n"), ("wn", 1))
COMMAND_FILTER_SLOTS = {"x1": C_X1, "x2": C_X2, "speed": C_SPEED, "accel": C_ACCEL, "wn": C_WN}
#: the command filter's damping ratio zeta (critically damped: no overshoot of a step)
CF_ZETA = 1.0
#: the scalars every tick writes at ``ip[O_F]``, in this order (a tick adds its own after)
SCALARS = ("V_kin", "lyapunov")
F_VKIN, F_LYAP = range(len(SCALARS))


class Spec:
    """A tick module's declaration, written once: its entry points and its own segments.

    ``entries``: the names of the module's entry points in its family (the first is the one
    :meth:`~mmctrl.controllers.tracking.TrackingController._run_tick` calls);
    ``parameters``: the params fields copied, in this order, into the ``W_PAR`` segment;
    ``extras``: the tick's output arrays after :data:`OUT` (sizes in ``n``, ``n_arm``);
    ``scalars``: its output scalars, :data:`SCALARS` first; ``states``: its states at
    ``W_X`` (their rates at ``W_DX``, the same layout); ``scratch``: its scratch at
    ``W_TMP``. Sizes are expressions in the dimensions handed to :meth:`lay_out`.

    The tick's own header slots follow :data:`TICK`: one per extra, per state and per
    scratch segment, in this order, each holding that segment's offset (in ``out``, within
    ``W_X`` and ``W_DX``, within ``W_TMP``). :attr:`header` names them; :attr:`out_slots`,
    :attr:`state_slots` and :attr:`scratch_slots` map each segment to its slot number, and
    the tick module binds its constants to their values (``X_W, X_V = SPEC.state_slots.values()``).
    """

    def __init__(
        self,
        *entries: str,
        parameters: Sequence[str] = (),
        extras: Segments | None = None,
        scalars: Sequence[str] = SCALARS,
        states: Segments | None = None,
        scratch: Segments | None = None,
    ) -> None:
        if tuple(scalars[: len(SCALARS)]) != SCALARS:
            raise ValueError(f"the scalars of {entries} must start with {SCALARS}")
        self.entries = entries
        self.parameters = tuple(parameters)
        self.extras = extras if extras is not None else Segments()
        self.scalars = tuple(scalars)
        self.states = states if states is not None else Segments()
        self.scratch = scratch if scratch is not None else Segments()
        own = {"out": self.extras.names, "x": self.states.names, "tmp": self.scratch.names}
        #: the own header slots' names, after TICK
        self.header = tuple(f"{kind}:{name}" for kind, names in own.items() for name in names)
        at = iter(range(len(TICK), len(TICK) + len(self.header)))
        self.out_slots, self.state_slots, self.scratch_slots = (
            {name: next(at) for name in names} for names in own.values()
        )

    def lay_out(self, lay: Layout, params: Any, dims: Mapping[str, int]) -> dict[str, slice]:
        """Reserve the declared segments in ``lay`` and set the own header slots.

        ``W_PAR``: the :attr:`parameters` fields of ``params``; ``W_X`` and ``W_DX``: the
        states and their rates (zeros); ``W_TMP``: the scratch. ``dims``: the dimensions
        of the sizes. Returns the states' slices within ``W_X`` (for the Python views).
        """
        if self.parameters:
            lay.floats(W_PAR, [getattr(params, name) for name in self.parameters])
        if self.states.names:
            size = self.states.size(dims)
            lay.floats(W_X, size)
            lay.floats(W_DX, size)
            lay.offsets(self.state_slots, self.states.offsets(dims))
        if self.scratch.names:
            lay.segments(W_TMP, self.scratch, dims, self.scratch_slots)
        return self.states.slices(dims)


KANAYAMA, TSAI = 0, 1  # LAW
SGN, TANH, SAT = 0, 1, 2  # SWITCH
SAMPLED_LAYER, KINEMATIC_FF, MODEL_FF = 1, 2, 4  # FLAGS bits of SMNN
ANTI_WINDUP = 8  # FLAGS bit of NN and SMNN: saturation-aware adaptation (controllers.saturation)
CROSS_TERM, INTERACTION = 1, 2  # FLAGS bits of BSC

TWO_PI = 2.0 * math.pi
SERIES_LIMIT = 1e-2  # below it the sinc derivative is a series (also kinematic.tsai_phi's)


# ----------------------------------------------------------------------------- helpers
def wrap(angle: float) -> float:
    """``pi - mod(pi - angle, 2 pi)``; ``%`` has numpy's ``mod`` semantics (divisor's sign)."""
    return math.pi - (math.pi - angle) % TWO_PI


# The base laws' formulas, written once as plain arithmetic: the ticks call them on floats,
# :mod:`mmctrl.controllers.kinematic` on floats or numpy arrays (the same operations in the
# same order, so the numpy path's numbers do not change either).
def speed_command(
    vr: Num, vr_dot: Num, k1: Num, e1: Num, de1: Num, s3: Num, c3: Num, de3: Num
) -> tuple[Num, Num]:
    """``v_c = v_r cos e3 + k1 e1`` (both base laws) and its time derivative.

    ``vr``, ``vr_dot``: the reference speed and its rate; ``k1``: the gain; ``e1``,
    ``de1``, ``de3``: the error and its rates; ``s3``, ``c3``: ``sin e3``, ``cos e3``.
    """
    return vr * c3 + k1 * e1, vr_dot * c3 - vr * s3 * de3 + k1 * de1


def kanayama_turn(
    wr: Num,
    wr_dot: Num,
    vr: Num,
    vr_dot: Num,
    k2: Num,
    k3: Num,
    e2: Num,
    de2: Num,
    s3: Num,
    c3: Num,
    de3: Num,
) -> tuple[Num, Num]:
    """Kanayama's ``omega_c = omega_r + k2 v_r e2 + k3 v_r sin e3`` and its time derivative.

    ``wr``, ``wr_dot``, ``vr``, ``vr_dot``: the reference's turn rate and speed and their
    rates; ``k2``, ``k3``: the gains; ``e2``, ``de2``, ``de3``: the errors and rates;
    ``s3``, ``c3``: ``sin e3``, ``cos e3``.
    """
    w_c = wr + k2 * vr * e2 + k3 * vr * s3
    w_c_dot = wr_dot + k2 * (vr_dot * e2 + vr * de2) + k3 * (vr_dot * s3 + vr * c3 * de3)
    return w_c, w_c_dot


def tsai_numerator(
    wr: Num,
    wr_dot: Num,
    vr: Num,
    vr_dot: Num,
    k2: Num,
    delta: Num,
    alpha: Num,
    e2: Num,
    eb: Num,
    de2: Num,
    de3: Num,
    s3: Num,
    c3: Num,
    phi: Num,
    dphi: Num,
) -> tuple[Num, Num]:
    """The numerator of Tsai's ``omega_c`` (eq. 9 corrected) and its time derivative.

    ``omega_r + alpha v_r sin e3 + k2 delta ebar3 + delta v_r e2 phi``; ``omega_c`` is it
    over ``1 + alpha e1``. ``wr``, ``wr_dot``, ``vr``, ``vr_dot``: the reference's turn rate
    and speed and their rates; ``k2``, ``delta``, ``alpha``: the gains; ``e2``, ``de2``,
    ``de3``: the error and its rates; ``eb``: ``ebar3 = e3 + alpha e2``; ``s3``, ``c3``:
    ``sin e3``, ``cos e3``; ``phi``, ``dphi``: ``tsai_phi`` and its time derivative.
    """
    deb = de3 + alpha * de2
    num = wr + alpha * vr * s3 + k2 * delta * eb + delta * vr * e2 * phi
    num_dot = (
        wr_dot
        + alpha * (vr_dot * s3 + vr * c3 * de3)
        + k2 * delta * deb
        + delta * (vr_dot * e2 * phi + vr * de2 * phi + vr * e2 * dphi)
    )
    return num, num_dot


def sinc_and_derivative(x: float) -> tuple[float, float]:
    """``sin(x)/x`` and its derivative, a Taylor series below :data:`SERIES_LIMIT` (``x``)."""
    x2 = x * x
    if math.fabs(x) < SERIES_LIMIT:
        return 1.0 - x2 / 6.0 + x2 * x2 / 120.0, x * (-1.0 / 3.0 + x2 * (1.0 / 30.0 - x2 / 840.0))
    return math.sin(x) / x, (x * math.cos(x) - math.sin(x)) / x2


def saturate_command(out: Vec, n: int, w: Vec, lim: int, dtau: int) -> bool:
    """``out[:n] <- sat_E(out[:n])`` with the limits ``E = w[lim:lim+n]``, the deficit
    ``sat_E(tau) - tau`` into ``w[dtau:dtau+n]``; whether any entry was clipped (a NaN
    passes, unclipped). :func:`mmctrl.controllers.saturation.saturate` in loops."""
    clipped = False
    for i in range(n):
        t = out[i]
        E = w[lim + i]
        s = t
        if t > E:
            s = E
            clipped = True
        elif t < -E:
            s = -E
            clipped = True
        w[dtau + i] = s - t
        out[i] = s
    return clipped


def saturation_deficit(w: Vec, mb: int, bb: int, dtau: int, n: int, work: int, du: int) -> int:
    """``w[du:du+n] = Mbar^-1 Bbar Delta tau`` (``Mbar`` at ``w[mb]``, ``Bbar`` at ``w[bb]``,
    row-major, ``Delta tau`` at ``w[dtau]``) by a Cholesky solve on a copy in
    ``w[work:work+n*n+n]``; :data:`SINGULAR` if ``Mbar`` is not positive definite."""
    rhs = work + n * n
    matvec(w, bb, n, w, dtau, w, rhs)
    for i in range(n * n):
        w[work + i] = w[mb + i]
    if cholesky_solve(w, work, rhs, n, w, du) != OK:
        return SINGULAR
    return OK


def project_ball(w: Vec, start: int, size: int, bound: float) -> None:
    """``w[start:start+size] *= min(1, bound / |.|)``: onto the Euclidean ball of radius
    ``bound`` (only the norm is read inside it)."""
    norm = math.sqrt(sum_squares(w, start, size))
    if norm > bound:
        f = bound / norm
        for i in range(start, start + size):
            w[i] = w[i] * f


def block_energy(ip: Vec, w: Vec, m0: int, x: Vec, x0: int) -> float:
    """``sum_j x_j^T Mbar_jj x_j / 2`` over the subsystems (:func:`velocity_error_energy`).

    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer; ``m0``: the offset in ``w`` of the row-major ``Mbar`` (n x n);
    ``x``, ``x0``: the vector and the offset of its n entries.
    """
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


def sum_squares(w: Vec, start: int, size: int) -> float:
    """``w[start]^2 + ... + w[start+size-1]^2``, summed left to right (``size`` entries)."""
    acc = 0.0
    for i in range(start, start + size):
        acc += w[i] * w[i]
    return acc


def kinematics(ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, out: Vec) -> int:
    """The kinematic step (eqs. 8-10, 13): e, z1, e_s, V_cd, V_cd_dot and V_kin into ``out``,
    through the command filter when it is on (:func:`command_filter`, ``dt`` [s] since the
    previous tick, negative on the first).

    ``ref``: the reference row (:meth:`mmctrl.signals.reference.Reference.table`: x, y, th, v,
    omega, v_dot, omega_dot, then q_d, dq_d, ddq_d).

    :class:`~mmctrl.controllers.kinematic.KinematicLaw` term by term (``kanayama_law``,
    ``tsai_law`` with ``tsai_phi``, ``arm_law`` and their Lyapunov functions). Returns
    :data:`ALPHA_BOUND` (with ``e`` written) when Tsai's ``1 + alpha e1 > 0`` fails.
    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer (gains at ``W_GAIN``); ``coords`` (nv), ``eta`` (n): the measured state.
    """
    n, narm = ip[N], ip[NARM]
    oe, oz, oes, ovc, ovd = ip[O_E], ip[O_Z1], ip[O_ES], ip[O_VC], ip[O_VD]
    vr, wr, vr_dot, wr_dot = ref[3], ref[4], ref[5], ref[6]
    th = coords[2]
    dx = ref[0] - coords[0]
    dy = ref[1] - coords[1]
    c = math.cos(th)
    s = math.sin(th)
    e1 = c * dx + s * dy
    e2 = -s * dx + c * dy
    e3 = wrap(ref[2] - th)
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
    v_c, v_c_dot = speed_command(vr, vr_dot, k1, e1, de1, s3, c3, de3)
    if ip[LAW] == TSAI:
        delta = w[g + 2]
        eb = e3 + alpha * e2
        # tsai_phi: sinc(a/2) cos(b/2) with a = e3 + alpha e2, b = e3 - alpha e2
        b = e3 - alpha * e2
        sa, dsa = sinc_and_derivative(0.5 * eb)
        cb = math.cos(0.5 * b)
        sb = math.sin(0.5 * b)
        phi = sa * cb
        dphi_da = 0.5 * dsa * cb
        dphi_db = -0.5 * sa * sb
        dphi = alpha * (dphi_da - dphi_db) * de2 + (dphi_da + dphi_db) * de3
        num, num_dot = tsai_numerator(
            wr, wr_dot, vr, vr_dot, k2, delta, alpha, e2, eb, de2, de3, s3, c3, phi, dphi
        )
        w_c = num / denom
        w_c_dot = (num_dot - w_c * alpha * de1) / denom
        v_base = 0.5 * (e1 * e1 + e2 * e2) + eb * eb / (2.0 * delta)
    else:
        w_c, w_c_dot = kanayama_turn(wr, wr_dot, vr, vr_dot, k2, w[g + 2], e2, de2, s3, c3, de3)
        v_base = 0.5 * (e1 * e1 + e2 * e2) + (1.0 - c3) / k2
    out[ovc] = v_c
    out[ovc + 1] = w_c
    out[ovd] = v_c_dot
    out[ovd + 1] = w_c_dot
    ia, ka = ip[I_ARM], ip[W_KARM]
    v_arm = 0.0
    oq, odq, oddq = (
        BASE_WIDTH,
        BASE_WIDTH + narm,
        BASE_WIDTH + 2 * narm,
    )  # q_d, dq_d, ddq_d in the reference row
    for j in range(narm):
        z = coords[ip[ia + j]] - ref[oq + j]
        K = w[ka + j]
        out[oz + j] = z
        out[ovc + 2 + j] = -K * z + ref[odq + j]
        out[ovd + 2 + j] = -K * (eta[2 + j] - ref[odq + j]) + ref[oddq + j]
        v_arm += z * z
    out[ip[O_F] + F_VKIN] = v_base + 0.5 * v_arm
    if ip[CMDF] != 0:
        command_filter(ip, w, dt, eta, out)
    for i in range(n):
        out[oes + i] = out[ovc + i] - eta[i]
    return OK


def command_filter(ip: Vec, w: Vec, dt: float, eta: Vec, out: Vec) -> None:
    """The command filter (:mod:`mmctrl.controllers.command`): one step of ``dt`` seconds
    (``dt < 0``: the first tick, the filter starts at ``x1 = S_M(eta)``, ``x2 = 0``) with the
    raw ``V_cd`` of ``out`` as input, copied to ``V_raw``; ``x1`` and ``x2`` then replace
    ``V_cd`` and ``V_cd_dot`` in ``out`` (the caller forms ``e_s = x1 - eta``).

    ``ip``, ``w``: the tick's :data:`TICK` header and buffer (the filter's segment at
    ``W_CF``, :data:`COMMAND_FILTER`); ``eta`` (n): the measured state; ``out``: the tick's
    output vector after the kinematic law.
    """
    n, ovc, ovd, ovr = ip[N], ip[O_VC], ip[O_VD], ip[O_VR]
    c0 = ip[W_CF]
    x1, x2, sp, ac = c0 + ip[C_X1], c0 + ip[C_X2], c0 + ip[C_SPEED], c0 + ip[C_ACCEL]
    wn = w[c0 + ip[C_WN]]
    k = 2.0 * CF_ZETA * wn
    g = wn / (2.0 * CF_ZETA)
    for i in range(n):
        M = w[sp + i]
        R = w[ac + i]
        raw = out[ovc + i]
        out[ovr + i] = raw
        if dt < 0.0:
            s = eta[i]
            if s > M:
                s = M
            elif s < -M:
                s = -M
            w[x1 + i] = s
            w[x2 + i] = 0.0
        else:
            u = raw
            if u > M:
                u = M
            elif u < -M:
                u = -M
            r = g * (u - w[x1 + i])
            if r > R:
                r = R
            elif r < -R:
                r = -R
            v2 = (w[x2 + i] + dt * k * r) / (1.0 + dt * k)
            w[x2 + i] = v2
            w[x1 + i] = w[x1 + i] + dt * v2
        out[ovc + i] = w[x1 + i]
        out[ovd + i] = w[x2 + i]


def velocity_task(
    ip: Vec, w: Vec, dt: float, coords: Vec, eta: Vec, ref: Vec, out: Vec, u: int
) -> int:
    """:func:`kinematics`, then the task accelerations ``u = Vdot_cd + K4 e_s`` (K4 at
    ``W_GV``) into ``w[u:u+n]`` and the lyapunov scalar ``e_s^T e_s / 2`` (CTC's and the
    QP's). ``ip``, ``w``, ``dt``, ``coords``, ``eta``, ``ref``, ``out`` as :func:`kinematics`.
    Returns its status."""
    status = kinematics(ip, w, dt, coords, eta, ref, out)
    if status != OK:
        return status
    n, oes, ovd, gv = ip[N], ip[O_ES], ip[O_VD], ip[W_GV]
    ss = 0.0
    for i in range(n):
        es = out[oes + i]
        w[u + i] = out[ovd + i] + w[gv + i] * es
        ss += es * es
    out[ip[O_F] + F_LYAP] = 0.5 * ss
    return OK


def coupling(ip: Vec, w: Vec, out: Vec, d0: int) -> None:
    """The base law's backstepping cross term c(e) (``kanayama_coupling``, ``tsai_coupling``).

    ``ip``, ``w``: the tick's :data:`~.common.TICK` header and index maps, and its
    float64 buffer; reads ``e`` from ``out`` (after :func:`kinematics`) and writes
    c (2) at ``w[d0:d0+2]``.
    """
    g, oe = ip[W_GAIN], ip[O_E]
    e1, e2, e3 = out[oe], out[oe + 1], out[oe + 2]
    w[d0] = e1
    if ip[LAW] == TSAI:
        alpha = w[g + 3]
        w[d0 + 1] = (1.0 + alpha * e1) * (e3 + alpha * e2) / w[g + 2]
    else:
        w[d0 + 1] = math.sin(e3) / w[g + 1]


def solve_block(w: Vec, m0: int, n: int, ip: Vec, p0: int, m: int, rhs: int, work: int) -> int:
    """Solve ``Mbar[idx, idx] x = w[rhs:rhs+m]`` in place, ``idx = ip[p0:p0+m]``.

    Gaussian elimination with partial pivoting (LAPACK ``gesv``'s algorithm) on a copy in
    ``w[work:work+m*m]``; returns :data:`SINGULAR` on an exactly zero pivot. ``Mbar`` is
    row-major (n x n) at ``w[m0:]``.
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
