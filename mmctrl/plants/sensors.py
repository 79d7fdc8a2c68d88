"""The measurement model: what a controller reads of the true state.

docs/model.md section 8.2 states the model; this docstring is the same, in code terms.

The plant integrates ``coords`` (x, y, theta of P0, then one angle per joint in model
order, the wheel angles included: docs/model.md section 2.1) and ``eta``. At control tick
``j`` the sensors turn the true ``(coords, eta)`` into a reading ``(coords_m, eta_m)``;
controllers see only readings, metrics stay on the true state. SI units: m, rad, m/s,
rad/s, s. In this order:

1. **Encoder quantisation** with ``N`` counts per revolution (separately for the two
   wheels and for the arm joints; none when not set): an angle ``q`` reads as
   ``Q(q) = delta * floor(q / delta + 1/2)``, the nearest multiple of ``delta = 2 pi / N``
   (so ``|Q(q) - q| <= delta / 2``). The reading's wheel angles are ``Q(theta_R)``,
   ``Q(theta_L)``; its arm angles ``Q(q_a)`` (a prismatic arm joint's coordinate gets the
   same step, in m: a linear encoder's resolution is not modelled separately).
2. **Gaussian noise**, standard deviations ``sigma``, from the sensors' own
   :class:`numpy.random.Generator` (``seed``): ``x, y, theta`` of P0 get
   ``sigma_pose = (s_x, s_y, s_theta)``, each arm angle ``sigma_arms`` (after
   quantisation), each entry of eta ``sigma_eta``. Every tick draws ``3 + n_arm + n``
   standard normals in that order, whatever the sigmas (so changing one sigma leaves
   the other entries' draws alone); wheel angles get no noise.
3. **Velocities from encoders**: with wheel counts set, ``(v, omega)`` come from the
   differenced wheel readings through the rolling constraints,
   ``r s_k (Q(theta_k)_j - Q(theta_k)_{j-1}) / dt = v - y_k omega`` (``y_R = -b``,
   ``y_L = +b``: ``v = r (s_R d_R + s_L d_L) / (2 dt)``,
   ``omega = r (s_R d_R - s_L d_L) / (2 b dt)``); with arm counts set, each arm rate is
   ``(Q(q_a)_j - Q(q_a)_{j-1}) / dt``. Otherwise the true eta. The first reading has no
   predecessor: its encoder rates are 0. ``sigma_eta`` noise is added after.
4. **Latency** of ``k`` control periods (a FIFO of readings): the controller gets the
   reading of tick ``j - k``, and the first reading for ``j < k``.

A differenced encoder rate is the mean rate over the last period to within
``delta / dt`` (arms), ``r delta / dt`` (v) and ``r delta / (b dt)`` (omega).

The arithmetic is in plain loops on flat float64 arrays (:func:`sensor_step`, in
:data:`KERNELS`) that numba compiles unchanged and CPython runs as its own bit-identical
reference (CONTRIBUTING.md, "Fast paths"); the normal draws are made in numpy, outside the
kernel, in blocks of :data:`BLOCK` ticks into a block the kernel reads (the same stream as
one tick at a time).
:class:`Sensors` holds the configuration, the generator and the state.

In the simulation loop: :func:`mmctrl.sim.simulate.simulate` (``sensors=``) gives controllers
the reading of the true state that :meth:`Sensors.measure` gives, made by
:func:`sensor_tick` (the same step, the wheel angles read from the coordinates and the
reading's Pinocchio configuration made, and the tick's normals read from the block, in one
kernel call on the two buffers of :class:`Sensors`, ``w`` (float64, laid out by
:data:`FLOATS`) and ``ip`` (int64, :data:`INTS`), of which the other arrays are views);
an identity model is skipped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._ranges import NON_NEGATIVE, Range
from ..errors import ParameterError
from ..kernels.layout import Segments
from .actuators import check_latency, float_vectors

__all__ = ["BLOCK", "KERNELS", "Sensors", "quantise", "sensor_step", "sensor_tick"]

#: the plain-Python kernels of this module (compiled as a family by numba)
KERNELS = ("sensor_step", "sensor_tick", "quantise")

#: ticks of normal draws made at once
BLOCK = 256

#: the float buffer ``w`` of :class:`Sensors` (and :func:`sensor_tick`): configuration
#: (``sigma``, ``delta``, ``enc``), state (``prev``, ``fifo``, the wheel-angle scratch) and
#: the block of pre-drawn normals (``block`` ticks of ``width = 3 + n_arm + n``)
FLOATS = Segments(
    ("sigma", "width"),
    ("delta", 2),
    ("enc", 5),
    ("prev", "2 + n_arm"),
    ("fifo", "latency * (nv + n)"),
    ("wheels", 2),
    ("block", "block * width"),
)
#: the int buffer ``ip``: the header (:data:`HEADER`), the index segments of the
#: configuration, then the counters (``started``, ``head``, ``next``: the block's next row)
INTS = Segments(
    ("header", "header"),
    ("arm_index", "n_arm"),
    ("wheel_index", 2),
    ("lin_q", "n_lin"),
    ("lin_v", "n_lin"),
    ("ang_q", "n_ang"),
    ("ang_v", "n_ang"),
    ("started", 1),
    ("head", 1),
    ("next", 1),
)
#: ``ip``'s header: sizes, then the offsets of the segments the kernel reads
SIZES = ("n_arm", "n_lin", "n_ang", "latency", "block")
OFFSETS = (
    *("sigma", "delta", "enc", "prev", "fifo", "wheels", "block_at"),
    *("arm_index", "wheel_index", "lin_q", "lin_v", "ang_q", "ang_v"),
    *("started", "head", "next"),
)
HEADER = SIZES + OFFSETS
(H_NA, H_NL, H_NT, H_LATENCY, H_BLOCKS, H_SIGMA, H_DELTA, H_ENC) = range(8)
(H_PREV, H_FIFO, H_WHEELS, H_BLOCK, H_ARM_INDEX, H_WHEEL_INDEX, H_LIN_Q) = range(8, 15)
(H_LIN_V, H_ANG_Q, H_ANG_V) = range(15, 18)
(H_STARTED, H_HEAD, H_NEXT) = range(18, len(HEADER))

#: encoder counts per revolution (a 32-bit encoder at most)
COUNTS_RANGE = Range(1, 2**32, integer=True)
SEED_RANGE = Range(0, None, integer=True)


# ------------------------------------------------------------------------------ kernels


def quantise(q: float, delta: float) -> float:
    """``delta * floor(q / delta + 1/2)``: the nearest multiple of ``delta`` (``delta = 0``:
    ``q`` itself; a non-finite ``q`` passes through)."""
    if delta == 0.0 or not math.isfinite(q):
        return q
    return delta * math.floor(q / delta + 0.5)


def sensor_step(
    coords: np.ndarray,
    eta: np.ndarray,
    wheels: np.ndarray,
    z: np.ndarray,
    sigma: np.ndarray,
    arm_index: np.ndarray,
    wheel_index: np.ndarray,
    delta: np.ndarray,
    enc: np.ndarray,
    prev: np.ndarray,
    started: np.ndarray,
    fifo: np.ndarray,
    head: np.ndarray,
    out_coords: np.ndarray,
    out_eta: np.ndarray,
) -> None:
    """One reading (steps 1-4 of the module docstring), in place.

    Inputs: the true ``coords`` (nv) and ``eta`` (n), the true wheel angles ``wheels``
    (2: right, left), ``z`` (3 + n_arm + n) standard normals. Configuration: ``sigma``
    (3 + n_arm + n, the standard deviations in ``z``'s order), ``arm_index`` (n_arm, int64:
    the arm angles' entries of ``coords`` in eta order), ``wheel_index`` (2, int64: the
    wheel angles' entries, -1: not in ``coords``), ``delta`` (2: the wheel and arm count
    steps 2 pi / N, 0: no encoder), ``enc`` (5: ``c_vR, c_vL, c_wR, c_wL, 1/dt`` with
    ``v = c_vR d_R + c_vL d_L``, ``omega = c_wR d_R + c_wL d_L``). State: ``prev``
    (2 + n_arm, the last quantised wheel and arm angles), ``started`` (1, int64: 0 before
    the first reading), ``fifo`` (k (nv + n), readings, oldest at ``head[0]``), ``head``
    (1, int64). Output: ``out_coords`` (nv), ``out_eta`` (n), the delayed reading.
    """
    nv = coords.shape[0]
    n = eta.shape[0]
    na = arm_index.shape[0]
    width = nv + n
    k = fifo.shape[0] // width
    first = started[0] == 0
    dw = delta[0]
    da = delta[1]
    # the reading of this tick, built in out_coords / out_eta
    for i in range(nv):
        out_coords[i] = coords[i]
    for i in range(3):
        out_coords[i] = coords[i] + sigma[i] * z[i]
    qr = quantise(wheels[0], dw)
    ql = quantise(wheels[1], dw)
    if wheel_index[0] >= 0:
        out_coords[wheel_index[0]] = qr
    if wheel_index[1] >= 0:
        out_coords[wheel_index[1]] = ql
    for i in range(n):
        out_eta[i] = eta[i]
    if dw != 0.0:
        d_r = 0.0
        d_l = 0.0
        if not first:
            d_r = qr - prev[0]
            d_l = ql - prev[1]
        out_eta[0] = enc[0] * d_r + enc[1] * d_l
        out_eta[1] = enc[2] * d_r + enc[3] * d_l
    prev[0] = qr
    prev[1] = ql
    for a in range(na):
        qa = quantise(coords[arm_index[a]], da)
        if da != 0.0:
            rate = 0.0
            if not first:
                rate = (qa - prev[2 + a]) * enc[4]
            out_eta[2 + a] = rate
        prev[2 + a] = qa
        out_coords[arm_index[a]] = qa + sigma[3 + a] * z[3 + a]
    for i in range(n):
        out_eta[i] = out_eta[i] + sigma[3 + na + i] * z[3 + na + i]
    started[0] = 1
    if k == 0:
        return
    if first:
        for slot in range(k):
            for i in range(nv):
                fifo[slot * width + i] = out_coords[i]
            for i in range(n):
                fifo[slot * width + nv + i] = out_eta[i]
    base = head[0] * width
    for i in range(nv):
        x = fifo[base + i]
        fifo[base + i] = out_coords[i]
        out_coords[i] = x
    for i in range(n):
        x = fifo[base + nv + i]
        fifo[base + nv + i] = out_eta[i]
        out_eta[i] = x
    nxt = head[0] + 1
    if nxt == k:
        nxt = 0
    head[0] = nxt


def sensor_tick(
    coords: np.ndarray,
    eta: np.ndarray,
    ip: np.ndarray,
    w: np.ndarray,
    reading: np.ndarray,
) -> int:
    """A tick of the simulation loop: :func:`sensor_step` on the packed buffers of
    :class:`Sensors`, the tick's normals taken from the pre-drawn block, then the
    reading's Pinocchio configuration. Returns 1 when the block is used up (the caller
    then draws the next one, :meth:`Sensors.refill`), else 0.

    ``coords``, ``eta``: the true state as in :func:`sensor_step`; ``ip`` (int64) and
    ``w`` (float64): the buffers laid out by :data:`INTS` and :data:`FLOATS` (``ip``'s
    header, :data:`HEADER`, holds the sizes and every segment's offset); ``reading``
    (nv + n + nq): the reading's coords, eta and configuration. The wheel angles are read
    from ``coords`` at ``wheel_index`` into the ``wheels`` scratch. The configuration:
    ``q[lin_q] = coords_m[lin_v]`` (x, y and the one-coordinate joints), and the
    ``(cos, sin)`` of ``coords_m[ang_v]`` at ``ang_q``, ``ang_q + 1`` (theta and the
    continuous joints), as :meth:`mmctrl.model.robot.Robot.configuration` computes it (the same
    libm calls)."""
    nv = coords.shape[0]
    n = eta.shape[0]
    na = ip[H_NA]
    nl = ip[H_NL]
    nt = ip[H_NT]
    width = 3 + na + n
    wi = ip[H_WHEEL_INDEX]
    wheels = w[ip[H_WHEELS] : ip[H_WHEELS] + 2]
    wheels[0] = coords[ip[wi]]
    wheels[1] = coords[ip[wi + 1]]
    nxt = ip[ip[H_NEXT]]
    z0 = ip[H_BLOCK] + nxt * width
    sigma0 = ip[H_SIGMA]
    delta0 = ip[H_DELTA]
    enc0 = ip[H_ENC]
    prev0 = ip[H_PREV]
    fifo0 = ip[H_FIFO]
    out_coords = reading[:nv]
    out_eta = reading[nv : nv + n]
    out_q = reading[nv + n :]
    sensor_step(
        coords,
        eta,
        wheels,
        w[z0 : z0 + width],
        w[sigma0 : sigma0 + width],
        ip[ip[H_ARM_INDEX] : ip[H_ARM_INDEX] + na],
        ip[wi : wi + 2],
        w[delta0 : delta0 + 2],
        w[enc0 : enc0 + 5],
        w[prev0 : prev0 + 2 + na],
        ip[ip[H_STARTED] : ip[H_STARTED] + 1],
        w[fifo0 : fifo0 + ip[H_LATENCY] * (nv + n)],
        ip[ip[H_HEAD] : ip[H_HEAD] + 1],
        out_coords,
        out_eta,
    )
    lq = ip[H_LIN_Q]
    lv = ip[H_LIN_V]
    for i in range(nl):
        out_q[ip[lq + i]] = out_coords[ip[lv + i]]
    aq = ip[H_ANG_Q]
    av = ip[H_ANG_V]
    for i in range(nt):
        angle = out_coords[ip[av + i]]
        iq = ip[aq + i]
        out_q[iq] = math.cos(angle)
        out_q[iq + 1] = math.sin(angle)
    nxt += 1
    ip[ip[H_NEXT]] = nxt
    if nxt == ip[H_BLOCKS]:
        return 1
    return 0


# ------------------------------------------------------------------------ configuration


def _sigmas(value: Any, size: int, what: str) -> list[float]:
    if value is None:
        return [0.0] * size
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        values: list[Any] = [value] * size
    else:
        values = list(value)
        if len(values) != size:
            raise ParameterError(f"noise {what} must have {size} entries, got {values}")
    for x in values:
        problem = NON_NEGATIVE.problem(x)
        if problem is not None:
            raise ParameterError(f"noise {what} {problem}")
    return [float(x) for x in values]


def _counts(value: Any, what: str) -> float:
    """The count step 2 pi / N of ``value`` counts per revolution (None: 0, no encoder)."""
    if value is None:
        return 0.0
    problem = COUNTS_RANGE.problem(value)
    if problem is not None:
        raise ParameterError(f"encoder_counts {what} {problem}")
    return 2.0 * math.pi / int(value)


#: the arrays of :meth:`Sensors.kernel_args`, as a fixed-size tuple (so that
#: ``*kernel_args()`` type-checks as 9 arguments of :func:`sensor_step`)
KernelArgs = tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
]


class Sensors:
    """The sensors of a robot (module docstring): configuration, generator, state.

    ``nv``, ``n``: sizes of coords and eta; ``arm_index``: the arm angles' entries of
    coords in eta order (``robot.arm_coordinate_indices()``); ``wheel_index``: the wheel
    angles' entries (right, left; None: the reading keeps coords' own); ``radius``,
    ``y_offsets`` (right, left) and ``axis_signs`` the wheels' r [m], y_k [m] and s_k;
    ``dt`` the control period [s]. ``noise_pose`` (3), ``noise_arms`` (a number or one per
    arm joint), ``noise_eta`` (a number or n): standard deviations; ``counts_wheels``,
    ``counts_arms``: encoder counts per revolution (None: no encoder); ``latency``:
    control periods; ``seed``: the generator's seed; ``q_layout``: ``(lin_q, lin_v, ang_q,
    ang_v)``, where a reading's Pinocchio configuration takes its entries (:func:`sensor_tick`;
    None: not known). Use :meth:`for_robot` to fill the robot's values in.
    """

    def __init__(
        self,
        nv: int,
        n: int,
        arm_index: Sequence[int],
        dt: float,
        *,
        wheel_index: Sequence[int] | None = None,
        radius: float = 1.0,
        y_offsets: Sequence[float] = (-1.0, 1.0),
        axis_signs: Sequence[float] = (1.0, 1.0),
        noise_pose: Sequence[float] | None = None,
        noise_arms: Any = None,
        noise_eta: Any = None,
        counts_wheels: int | None = None,
        counts_arms: int | None = None,
        latency: int = 0,
        seed: int = 0,
        q_layout: Sequence[Sequence[int]] | None = None,
    ) -> None:
        self.nv, self.n = int(nv), int(n)
        # (lin_q, lin_v, ang_q, ang_v) of :func:`sensor_tick` (empty: not known)
        self.q_layout = tuple(np.array(a, dtype=np.int64) for a in (q_layout or ((), (), (), ())))
        for a in self.q_layout:
            a.setflags(write=False)
        self.arm_index = np.array(arm_index, dtype=np.int64)
        self.n_arm = na = self.arm_index.size
        if na != self.n - 2:
            raise ParameterError(f"{na} arm joints for eta of size {self.n} (2 + arm joints)")
        problem = Range(0.0, None, open_low=True).problem(dt)
        if problem is not None:
            raise ParameterError(f"dt {problem}")
        self.dt = float(dt)
        problem = SEED_RANGE.problem(seed)
        if problem is not None:
            raise ParameterError(f"seed {problem}")
        self.latency, self.seed = check_latency(latency), int(seed)
        self.wheel_index = np.array(
            [-1, -1] if wheel_index is None else list(wheel_index), dtype=np.int64
        )
        sigma = (
            _sigmas(noise_pose, 3, "pose")
            + _sigmas(noise_arms, na, "arms")
            + _sigmas(noise_eta, self.n, "eta")
        )
        self.sigma = np.array(sigma)
        self.delta = np.array([_counts(counts_wheels, "wheels"), _counts(counts_arms, "arms")])
        (y_r, y_l), (s_r, s_l), r = y_offsets, axis_signs, float(radius)
        if y_l == y_r:
            raise ParameterError("the wheels' lateral offsets must differ")
        # r s_k d_k / dt = v - y_k omega for k = R, L, solved for v and omega
        c_wr = r * s_r / ((y_l - y_r) * self.dt)
        c_wl = -r * s_l / ((y_l - y_r) * self.dt)
        c_vr = r * s_r / self.dt + y_r * c_wr
        c_vl = y_r * c_wl
        self.enc = np.array([c_vr, c_vl, c_wr, c_wl, 1.0 / self.dt])
        self.width = w = 3 + na + self.n  # normal draws per tick
        # the arrays of sensor_step as views of two packed buffers laid out by FLOATS and
        # INTS (sensor_tick takes those: fewer arguments to pass per tick); the
        # configuration's views read-only
        lin_q, lin_v, ang_q, ang_v = self.q_layout
        dims = {"width": w, "n_arm": na, "latency": self.latency, "nv": self.nv, "n": self.n}
        dims.update(block=BLOCK, header=len(HEADER), n_lin=lin_q.size, n_ang=ang_q.size)
        fl, it = FLOATS.slices(dims), INTS.slices(dims)
        self.w = np.zeros(FLOATS.size(dims))
        self.ip = np.zeros(INTS.size(dims), dtype=np.int64)
        values = dict(sigma=self.sigma, delta=self.delta, enc=self.enc)
        values.update(arm_index=self.arm_index, wheel_index=self.wheel_index)
        values.update(zip(("lin_q", "lin_v", "ang_q", "ang_v"), self.q_layout))
        for name, value in values.items():
            (self.w if name in fl else self.ip)[fl.get(name, it.get(name))] = value
        starts = {name: sl.start for name, sl in {**fl, **it}.items()}
        starts["block_at"] = fl["block"].start
        self.ip[: len(HEADER)] = [dims[h] for h in SIZES] + [starts[h] for h in OFFSETS]
        self.config = self.w[: fl["prev"].start]
        self.index = self.ip[: it["started"].start]
        self.sigma, self.delta, self.enc = (self.w[fl[x]] for x in ("sigma", "delta", "enc"))
        self.arm_index, self.wheel_index = self.ip[it["arm_index"]], self.ip[it["wheel_index"]]
        self.q_layout = tuple(self.ip[it[x]] for x in ("lin_q", "lin_v", "ang_q", "ang_v"))
        for f in (self.config, self.sigma, self.delta, self.enc):
            f.setflags(write=False)
        for i in (self.index, self.arm_index, self.wheel_index, *self.q_layout):
            i.setflags(write=False)
        # state: prev (2 + n_arm), fifo (k (nv + n)), the wheel-angle scratch (2), the
        # block of normals; started, head and the block's next row
        self.state = self.w[fl["prev"].start : fl["block"].start]
        self.prev, self.fifo = self.w[fl["prev"]], self.w[fl["fifo"]]
        self._block = self.w[fl["block"]].reshape(BLOCK, w)
        self.counters = self.ip[it["started"].start :]
        self.started, self.head, self._next = (self.ip[it[x]] for x in ("started", "head", "next"))
        self.reset()

    @classmethod
    def for_robot(cls, robot: Any, dt: float, **kwargs: Any) -> Sensors:
        """The sensors of ``robot`` (its sizes, arm and wheel entries, r, y_k, s_k)."""
        right, left = robot.right_wheel, robot.left_wheel
        iq_c, iv_c, iq_l, iv_l = robot.joint_index_pairs  # the layout of robot.configuration
        layout = ([0, 1, *iq_l], [0, 1, *iv_l], [2, *iq_c], [2, *iv_c])
        return cls(
            robot.nv,
            robot.n,
            robot.arm_coordinate_indices().tolist(),
            dt,
            wheel_index=(right.v_index, left.v_index),
            radius=robot.radius,
            y_offsets=(right.y_offset, left.y_offset),
            axis_signs=(right.axis_sign, left.axis_sign),
            q_layout=kwargs.pop("q_layout", layout),
            **kwargs,
        )

    @property
    def is_identity(self) -> bool:
        """Whether a reading is the true state (no noise, encoder or latency)."""
        return self.latency == 0 and not any(self.sigma.tolist()) and not any(self.delta.tolist())

    def reset(self) -> None:
        """Back to the start: a fresh generator of ``seed`` (its first block drawn), no
        reading taken."""
        self.rng = np.random.default_rng(self.seed)
        self.refill()
        self.prev[:] = 0.0
        self.started[0] = 0
        self.fifo[:] = 0.0
        self.head[0] = 0

    def refill(self) -> None:
        """Draw the next :data:`BLOCK` ticks of normals into the block, its first row next
        (:func:`sensor_tick` says when: the block is used up)."""
        self.rng.standard_normal(out=self._block)
        self._next[0] = 0

    def normals(self) -> np.ndarray:
        """The next tick's ``3 + n_arm + n`` standard normals (a copy; drawn :data:`BLOCK`
        ticks at a time: the same stream as one tick at a time)."""
        nxt = int(self._next[0])
        row = self._block[nxt].copy()
        self._next[0] = nxt + 1
        if nxt + 1 == BLOCK:
            self.refill()
        return row

    def kernel_args(self) -> KernelArgs:
        """The configuration and state arguments of :func:`sensor_step` after ``z``, in
        order (``sigma, arm_index, wheel_index, delta, enc, prev, started, fifo, head``)."""
        return (
            self.sigma,
            self.arm_index,
            self.wheel_index,
            self.delta,
            self.enc,
            self.prev,
            self.started,
            self.fifo,
            self.head,
        )

    def measure(
        self,
        coords: np.ndarray,
        eta: np.ndarray,
        wheel_angles: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The reading ``(coords_m, eta_m)`` the controller gets at this tick, from the true
        ``coords`` (nv), ``eta`` (n) and wheel angles (right, left; default: read from
        ``coords`` at ``wheel_index``); advances the state (one tick)."""
        c, e = float_vectors(
            coords,
            self.nv,
            eta,
            self.n,
            f"measure needs coords of size {self.nv} and eta of size {self.n}",
        )
        if wheel_angles is None:
            if self.wheel_index.min() < 0:
                raise ParameterError("measure needs the wheel angles (no wheel_index)")
            wheels = c[self.wheel_index]
        else:
            wheels = np.ascontiguousarray(wheel_angles, dtype=np.float64)
            if wheels.shape != (2,):
                raise ParameterError(f"wheel_angles must be (right, left), got {wheels.shape}")
        out_c, out_e = np.empty(self.nv), np.empty(self.n)
        sensor_step(
            c,
            e,
            wheels,
            self.normals(),
            *self.kernel_args(),
            out_c,
            out_e,
        )
        return out_c, out_e
