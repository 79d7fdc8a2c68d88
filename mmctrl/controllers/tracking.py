"""The common frame of the torque-level tracking controllers (backstepping step 2).

Every controller of :mod:`mmctrl.controllers` is a :class:`TrackingController`: it owns
a :class:`~mmctrl.controllers.kinematic.KinematicLaw` (the velocity command ``V_cd`` of
eq. 13 and its analytic derivative), sees only the nominal model ``self.nominal``, and
turns ``V_cd`` into a torque in :meth:`TrackingController._control`.

Internal states (integrals, adaptive weights) advance once per control tick with
**explicit (forward) Euler**: at the tick ``t_k`` the states move by
``(t_k - t_{k-1}) * f_{k-1}``, where ``f_{k-1}`` is the rate computed at the previous
tick from the signals of that tick; the output at ``t_k`` is then computed from the
updated states, and the new rate ``f_k`` is stored for the next tick. The first call
after :meth:`reset` does not update anything. Calling with a time earlier than the
previous call raises ParameterError (call :meth:`reset` to restart a run).

Three implementations of a tick, one formula (``path``, :mod:`mmctrl.kernels.family`):

* ``"compiled"`` (the default when numba imports): the built-in controllers run their
  whole tick (integration, kinematic law, torque law, adaptation rates, logged signals) in
  one or two numba kernels compiled from :mod:`mmctrl.kernels.ticks`, on preallocated
  buffers, with the reduced terms formed from as few Pinocchio calls as the law needs
  (HSMNN, SMNN, NN: ``crba``; CTC: one ``rnea``; BSC: ``crba``, Coriolis matrix and
  gravity);
* ``"interpreted"`` (the default without numba or with ``MMCTRL_PURE_PYTHON=1``): the
  same functions run by CPython, bit for bit the same numbers as ``"compiled"`` (see
  :mod:`mmctrl.kernels.ticks.common` for why this matters and how it holds). On both
  paths the tick also comes packed (:meth:`TrackingController.packed`, a
  :class:`~.base.PackedTick`): the simulator's fused loop hands it flat arrays (the
  measured state, a reference-table row) and an output row to fill, and ``compute`` is
  the same tick plus argument checks and the signal dictionary;
* ``"numpy"``: the plain numpy formulas of :meth:`TrackingController._control`, the
  readable specification, which the tests check the other two against. A controller
  without a tick (:attr:`TrackingController.has_tick` false: any new
  :class:`TrackingController` until it declares one, or a subclass that changes the law
  in ``_control``, ``_integrate`` or ``_reset_states``) has only this path, and it is its
  default.

Asking for a path that cannot run raises :class:`~mmctrl.kernels.family.PathUnavailable`:
``"compiled"`` without numba, a kernel path for a controller without a tick or for a
nominal model that is not a :class:`~mmctrl.model.dynamics.ReducedDynamics` of the robot.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np

from ..errors import DimensionError, ParameterError, shown
from ..kernels import ticks
from ..kernels.family import Family, PathUnavailable, default_path, resolve_path
from ..kernels.layout import (
    BASE_WIDTH,
    Layout,
    Segment,
    Segments,
    arm_columns,
    reference_width,
    view,
)
from ..kernels.sparse import CP, NNZ, NV, RW, SV, N, csc_columns
from ..kernels.ticks import common as tick
from ..kernels.ticks.common import Spec
from ..model.dynamics import ReducedDynamics
from ..signals.reference import ReferenceSample
from ._params import Params, choice, flag, gain, gain_vector, nested, number
from .base import Controller, ControlOutput, Measurement, PackedTick
from .command import command_limits, filter_start, filter_step
from .kinematic import (
    KINEMATIC_LAWS,
    KanayamaGains,
    KinematicLaw,
    KinematicOutput,
    TsaiGains,
    alpha_bound_error,
)
from .saturation import coerce_limits, effort_vector, reachable

__all__ = [
    "FULL_EFFORT_ERROR",
    "TrackingController",
    "TrackingParams",
    "block_mask",
    "effort_cap",
    "frobenius",
    "is_case_a",
    "neutral_inertia",
    "torque_gains",
    "velocity_error_energy",
]

TP = TypeVar("TP", bound="TrackingParams")
#: a float64 vector (the ticks' flat arguments)
Vec = np.ndarray

_F64 = np.dtype(np.float64)


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrackingParams(Params):
    """Kinematic-level parameters shared by every controller.

    ``kinematic``: the base law, ``"kanayama"`` or ``"tsai"`` (eq. 9). ``None`` picks the
    docs/model.md section 6 default for the robot: Tsai for a robot with arms (Case A), Kanayama for
    a base-only robot (Case B). ``kinematic_gains``: a :class:`KanayamaGains` /
    :class:`TsaiGains` or a plain mapping of their fields; ``None`` gives the law's
    defaults (Case B: k1 = 10, k2 = 16, k3 = 8; Case A: k1 = 2, k2 = 4, delta = 2,
    alpha = 0.05). ``K_arm``: eq. (10) gain K_i [1/s], a scalar or one per arm joint
    (eta order).

    The command filter (:mod:`~mmctrl.controllers.command`, commands within reach):
    ``command_filter`` (default false here, true in a scenario) shapes ``V_cd`` and
    ``V_cd_dot`` by a second-order filter of natural frequency ``command_filter_wn``
    [rad/s] whose speed and acceleration limits follow from the actuators' nominal
    ``velocity_limit`` [rad/s or m/s] and ``effort_limit`` [N m or N] (per actuator,
    ``robot.tau_names``; None: unlimited; a scenario fills both from its actuator table),
    the acceleration box asking at most ``command_filter_fraction`` of each effort; the
    arm joints' rates get speed limits only with ``command_filter_joint_speed``.
    """

    kinematic: str | None = choice(None, KINEMATIC_LAWS, optional=True)
    kinematic_gains: KanayamaGains | TsaiGains | None = nested(None)
    K_arm: float | tuple[float, ...] = gain(5.0)
    command_filter: bool = flag(False)
    command_filter_wn: float = number(30.0, high=1e4)
    command_filter_fraction: float = number(0.8, high=1.0)
    command_filter_joint_speed: bool = flag(False)
    effort_limit: tuple[float | None, ...] | None = nested(None)
    velocity_limit: tuple[float | None, ...] | None = nested(None)

    def _coerce_effort_limit(self, value: Any) -> tuple[float | None, ...] | None:
        return coerce_limits(type(self).__name__, "effort_limit", value)

    def _coerce_velocity_limit(self, value: Any) -> tuple[float | None, ...] | None:
        return coerce_limits(type(self).__name__, "velocity_limit", value)

    def _coerce_kinematic_gains(self, value: Any) -> KanayamaGains | TsaiGains | None:
        owner = type(self).__name__
        if value is None or isinstance(value, (KanayamaGains, TsaiGains)):
            return value
        if not isinstance(value, Mapping):
            raise ParameterError(
                f"{owner}.kinematic_gains must be KanayamaGains, TsaiGains or a mapping of "
                f"their fields, got {shown(value)}"
            )
        law = self.kinematic
        if law is None:
            keys = set(value)
            if "k3" in keys and not keys & {"delta", "alpha"}:
                law = "kanayama"
            elif keys & {"delta", "alpha"} and "k3" not in keys:
                law = "tsai"
            else:
                raise ParameterError(
                    f"{owner}.kinematic_gains {dict(value)!r}: set kinematic = 'kanayama' "
                    "(k1, k2, k3) or 'tsai' (k1, k2, delta, alpha) to say which law they are for"
                )
        cls = KanayamaGains if law == "kanayama" else TsaiGains
        return cls.from_mapping(value)

    def _check(self) -> None:
        gains = self.kinematic_gains
        if gains is not None and self.kinematic is not None:
            expected = KanayamaGains if self.kinematic == "kanayama" else TsaiGains
            if not isinstance(gains, expected):
                raise ParameterError(
                    f"{type(self).__name__}: kinematic = {self.kinematic!r} needs "
                    f"{expected.__name__} gains, got {type(gains).__name__}"
                )

    def robot_defaults(self, nominal: ReducedDynamics) -> dict[str, Any]:
        """Values for the ``None`` fields on the robot of ``nominal`` (extend in subclasses)."""
        has_arms = bool(nominal.robot.arm_joints)
        law = self.kinematic
        if law is None and self.kinematic_gains is not None:
            law = "kanayama" if isinstance(self.kinematic_gains, KanayamaGains) else "tsai"
        if law is None:
            law = "tsai" if has_arms else "kanayama"
        return {
            "kinematic": law,
            "kinematic_gains": KanayamaGains() if law == "kanayama" else TsaiGains(),
        }

    def resolved(self: TP, nominal: ReducedDynamics) -> TP:
        """A copy whose ``None`` fields hold the robot-dependent defaults."""
        defaults = self.robot_defaults(nominal)
        changes = {k: v for k, v in defaults.items() if getattr(self, k) is None}
        return dataclasses.replace(self, **changes) if changes else self


def is_case_a(nominal: ReducedDynamics) -> bool:
    """Whether the robot of ``nominal`` (its reduced model) carries arms: the defaults then
    follow Case A, else Case B."""
    return bool(nominal.robot.arm_joints)


#: [m/s, rad/s] the velocity error at which a default gain in torque units alone asks for
#: the whole of a coordinate's effort (ours; :func:`torque_gains`)
FULL_EFFORT_ERROR = 1.0


def torque_gains(
    nominal: ReducedDynamics,
    rate: float,
    effort_limit: Sequence[float | None] | None,
    scale: float = 1.0,
) -> np.ndarray:
    """A default gain in torque units resolved per reduced coordinate [N s/m, N m s/rad]:
    ``K_i = min(rate Mbar_ii, g_i / (scale e_full))``.

    ``rate`` [1/s] times the diagonal of the nominal ``Mbar`` at the neutral configuration
    (:func:`neutral_inertia`: the same bandwidth on robots of any mass), capped so that a
    velocity error ``e_full`` (:data:`FULL_EFFORT_ERROR`, 1 m/s or rad/s) times ``scale``
    (what else multiplies the gain, e.g. NN's ``Z_M``) asks no more of coordinate i than
    ``g_i = (|Bbar| E)_i``, the generalized force its actuators' effort limits
    ``effort_limit`` (``E``, per actuator of ``nominal.robot``; None: unlimited) can give.
    Without limits ``g`` is infinite and ``K_i = rate Mbar_ii`` exactly.
    """
    inertia = rate * neutral_inertia(nominal)
    return np.asarray(np.minimum(inertia, effort_cap(nominal, effort_limit, scale)))


def effort_cap(
    nominal: ReducedDynamics, effort_limit: Sequence[float | None] | None, scale: float = 1.0
) -> np.ndarray:
    """The largest gain per reduced coordinate whose velocity error :data:`FULL_EFFORT_ERROR`
    times ``scale`` asks no more than ``g_i = (|Bbar| E)_i`` (:func:`torque_gains`);
    infinite without limits. ``nominal``: the nominal reduced model; ``effort_limit``: one
    effort limit per actuator (None entries or None: unlimited)."""
    effort = effort_vector(
        None if effort_limit is None else tuple(effort_limit),
        nominal.n,
        f"actuator of {nominal.robot.name}",
    )
    return np.asarray(reachable(nominal.Bbar, effort) / (scale * FULL_EFFORT_ERROR))


def neutral_inertia(nominal: ReducedDynamics) -> np.ndarray:
    """Diagonal of the nominal ``Mbar`` at the neutral configuration [kg, kg m^2].

    Scales the defaults of gains that multiply a velocity error into a generalized
    force (BSC's and NN's K4), so that a default means the same bandwidth [1/s] on
    robots of any mass.
    """
    robot = nominal.robot
    return np.diag(nominal.mass(robot.configuration(robot.neutral_coordinates()))).copy()


def block_mask(subsystems: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    """``(n, n)`` mask: 1 inside each subsystem's diagonal block, 0 between subsystems."""
    mask = np.zeros((n, n))
    for idx in subsystems.values():
        mask[np.ix_(idx, idx)] = 1.0
    mask.setflags(write=False)
    return mask


def frobenius(a: np.ndarray) -> float:
    """Frobenius norm of the array ``a`` (cheaper than ``np.linalg.norm`` on small arrays)."""
    return math.sqrt(float(np.vdot(a, a)))


def velocity_error_energy(e_s: np.ndarray, Mbar: np.ndarray, mask: np.ndarray) -> float:
    """``sum_j e_j^T Mbar_jj e_j / 2`` over the subsystems (the e_v, z_j2 terms of V_b, eq. 32).

    ``e_s`` (n): the velocity error ``V_cd - eta``; ``Mbar`` (n, n): the reduced inertia;
    ``mask`` is :func:`block_mask` of the subsystems.
    """
    return 0.5 * float(e_s @ (Mbar * mask) @ e_s)


class TrackingController(Controller, abc.ABC):
    """A controller made of a kinematic law and a torque law on the nominal model.

    Subclasses declare ``name``, ``params`` (the params class) and, with a tick, ``tick``
    (its :class:`~mmctrl.kernels.ticks.common.Spec`) as class keywords
    (``class CTC(TrackingController, name="ctc", params=CTCParams, tick=ctc_tick.SPEC)``),
    may check sizes in :meth:`_setup`, clear their states in :meth:`_reset_states`, advance
    them in :meth:`_integrate` (forward Euler, see the module docstring) and compute the
    torque in :meth:`_control`.

    ``path``: ``"compiled"``, ``"interpreted"`` or ``"numpy"`` (see the module docstring);
    ``None`` picks the default (``"numpy"`` for a controller without a tick). The
    attribute :attr:`path` tells which implementation is in use.
    """

    params_class: ClassVar[type[TrackingParams]] = TrackingParams
    #: the tick's declaration (:class:`~mmctrl.kernels.ticks.common.Spec`: its entry points,
    #: parameters, states, scratch, output extras and scalars); :meth:`_build_buffers` lays
    #: out its segments, on the numpy path too (where they hold the states)
    tick: ClassVar[Spec] = Spec()
    #: whether the controller has a tick (:meth:`_run_tick` calling ``tick``'s first entry
    #: point on the buffers); a subclass that changes the law sets it False
    has_tick: ClassVar[bool] = False
    #: the kernel family :meth:`_run_tick` calls into (``self._ticks``); a controller with a
    #: tick of its own declares a :class:`~mmctrl.kernels.family.Family` of
    #: :data:`mmctrl.kernels.ticks.MODULES` and its module (CONTRIBUTING.md)
    tick_family: ClassVar[Family] = ticks.FAMILY
    #: the order of the controller's own logged signals (``None``: the order of ``out``)
    signal_order: ClassVar[Sequence[str] | None] = None

    def __init_subclass__(
        cls,
        *,
        name: str | None = None,
        params: type[TrackingParams] | None = None,
        tick: Spec | None = None,
        **kwargs: Any,
    ) -> None:
        """A subclass declares in its class keywords its ``name``, its ``params`` class and
        its ``tick`` (a :class:`~mmctrl.kernels.ticks.common.Spec`, which sets
        :attr:`has_tick`); what it does not give it inherits."""
        super().__init_subclass__(**kwargs)
        if name is not None:
            cls.name = name
        if params is not None:
            cls.params_class = params
        if tick is not None:
            cls.tick = tick
            cls.has_tick = True

    def __init__(
        self,
        nominal: ReducedDynamics,
        params: TrackingParams | None = None,
        *,
        path: str | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__(nominal)
        cls = self.params_class
        if params is None:
            params = cls.from_mapping(overrides)
        else:
            if not isinstance(params, cls):
                raise ParameterError(
                    f"{type(self).__name__} takes {cls.__name__}, got {type(params).__name__}"
                )
            if overrides:
                params = cls.from_mapping({**_fields(params), **overrides})
        self.params = params.resolved(nominal)
        gains = self.params.kinematic_gains
        assert self.params.kinematic is not None and gains is not None
        self.kinematics = KinematicLaw(self.robot, self.params.kinematic, gains, self.params.K_arm)
        self.n = self.robot.n
        self.subsystems = nominal.subsystems
        self.block_mask = block_mask(self.subsystems, self.n)
        self.Bbar_inv = np.linalg.inv(nominal.Bbar)
        self._t_prev: float | None = None
        self._lyapunov: float | None = None
        #: the command filter's speed and acceleration limits per reduced coordinate
        #: (:func:`~mmctrl.controllers.command.command_limits`); None without the filter
        self.command_limits: tuple[np.ndarray, np.ndarray] | None = None
        if self.params.command_filter:
            p = self.params
            self.command_limits = command_limits(
                nominal,
                p.effort_limit,
                p.velocity_limit,
                p.command_filter_fraction,
                p.command_filter_joint_speed,
            )
        self._setup()
        #: ``"compiled"``, ``"interpreted"`` or ``"numpy"`` (see the module docstring)
        self.path: str = self._resolve_path(path)
        # the namespace of the tick functions and the entry point _run_tick calls (the first
        # of the tick's declaration); None on the numpy path
        self._ticks: Any = None
        self._entry: Any = None
        if self.path != "numpy":
            self._ticks = self.tick_family.kernels(self.path)
            self._entry = getattr(self._ticks, self.tick.entries[0])
        self._build_buffers()
        self.reset()

    # ------------------------------------------------------------ to override
    def _setup(self) -> None:
        """Check robot-dependent sizes and build constant arrays."""

    def _reset_states(self) -> None:
        """Set the internal states to their initial values."""

    def _integrate(self, dt: float) -> None:
        """Advance the internal states by one forward-Euler step of ``dt`` seconds."""

    @abc.abstractmethod
    def _control(
        self, dt: float | None, state: Measurement, ref: ReferenceSample, kin: KinematicOutput
    ) -> tuple[np.ndarray, dict[str, np.ndarray | float], float]:
        """``(tau, extra signals, lyapunov)``; store the state rates for the next tick."""

    def _layout(self, lay: Layout) -> None:
        """Add the controller's own entries to the tick buffers (its gains, options, sizes).

        Called once at construction (also on the numpy path, where the buffers hold the
        states); the common entries are already in ``lay``, and the segments :attr:`tick`
        declares (parameters, states, scratch, the output vector) follow.
        """

    def _dims(self) -> dict[str, int]:
        """The dimensions the sizes of :attr:`tick`'s segments use besides ``n`` and
        ``n_arm`` (e.g. ``hidden``)."""
        return {}

    # ------------------------------------------------------------ the interface
    def reset(self) -> None:
        self._t_prev = None
        self._lyapunov = None
        self._last_out: np.ndarray | None = None  # the last tick's output (tick paths)
        self._reset_states()

    def lyapunov(self) -> float | None:
        out = self._last_out
        if out is not None:
            return float(out[self._f0 + tick.F_LYAP])
        return self._lyapunov

    def _vector(self, name: str, size: int, what: str) -> np.ndarray:
        """Parameter ``name`` (scalar or per coordinate) as ``size`` entries (DimensionError)."""
        return gain_vector(type(self.params).__name__, name, getattr(self.params, name), size, what)

    @property
    def eta_description(self) -> str:
        return f"reduced coordinate of {self.robot.name} ({', '.join(self.robot.eta_names)})"

    @property
    def arm_description(self) -> str:
        return f"arm joint of {self.robot.name} ({', '.join(self.robot.arm_joints)})"

    def compute(self, t: float, state: Measurement, ref: ReferenceSample) -> ControlOutput:
        if self._ticks is not None:
            return self._compute_tick(t, state, ref)
        eta = np.asarray(state.eta, dtype=float)
        if eta.shape != (self.n,) or np.asarray(state.coords).shape != (self.robot.nv,):
            raise self._shape_error(eta, state)
        dt = None
        if self._t_prev is not None:
            dt = float(t) - self._t_prev
            if dt < 0:
                raise self._time_error(t)
            self._integrate(dt)
        self._t_prev = float(t)
        kin = self.kinematics(state.coords, eta, ref)
        raw = kin.V_cd
        if self.command_limits is not None:
            kin = self._filtered(kin, dt, eta)
        tau, extra, lyap = self._control(dt, state, ref, kin)
        self._lyapunov = float(lyap)
        signals: dict[str, np.ndarray | float] = {
            "e": kin.e,
            "z1": kin.z1,
            "e_s": kin.e_s,
            "V_cd": kin.V_cd,
            "V_cd_dot": kin.V_cd_dot,
        }
        if self.command_limits is not None:
            signals["V_raw"] = raw
        signals.update({"V_kin": kin.lyapunov, "lyapunov": self._lyapunov, **extra})
        return ControlOutput(np.asarray(tau, dtype=float), signals)

    def _filtered(self, kin: KinematicOutput, dt: float | None, eta: np.ndarray) -> KinematicOutput:
        """``kin`` through the command filter (numpy path): its state advances by ``dt``
        (None: the first tick, the filter starts at the measured ``eta``), then ``x1`` and
        ``x2`` replace ``V_cd`` and ``V_cd_dot`` and ``e_s = x1 - eta``."""
        assert self.command_limits is not None
        M, R = self.command_limits
        x1, x2 = self._filter_state
        if dt is None:
            x1[:], x2[:] = filter_start(eta, M)
        else:
            x1[:], x2[:] = filter_step(x1, x2, kin.V_cd, M, R, self.params.command_filter_wn, dt)
        return dataclasses.replace(kin, V_cd=x1.copy(), V_cd_dot=x2.copy(), e_s=x1 - eta)

    # ------------------------------------------------------- the tick paths' glue
    def _shape_error(self, eta: np.ndarray, state: Measurement) -> DimensionError:
        return DimensionError(
            f"{self.name} on {self.robot.name}: measured eta has shape {eta.shape} and "
            f"coords {np.asarray(state.coords).shape}, expected ({self.n},) and "
            f"({self.robot.nv},)"
        )

    def _time_error(self, t: float) -> ParameterError:
        return ParameterError(
            f"{self.name}: time went back from {self._t_prev:g} s to {t:g} s; "
            "call reset() before a new run"
        )

    def _resolve_path(self, path: str | None) -> str:
        """The requested path, checked (:class:`PathUnavailable` when it cannot run)."""
        cls = type(self)
        if path is None:
            path = default_path() if cls.has_tick else "numpy"
        path = resolve_path(path, cls.__name__)
        if path == "numpy":
            return path
        if not cls.has_tick:
            raise PathUnavailable(
                f"{cls.__name__} has no tick (has_tick is False): only path='numpy' runs it"
            )
        nominal, robot = self.nominal, self.robot
        if not (
            isinstance(nominal, ReducedDynamics)
            and nominal.model.nq == robot.nq
            and nominal.model.nv == robot.nv
        ):
            raise PathUnavailable(
                f"{cls.__name__}: the {path} path needs a ReducedDynamics on {robot.name}'s "
                "model; ask for path='numpy'"
            )
        return path

    def _build_buffers(self) -> None:
        """The tick buffers ``ip``, ``w`` and the layout of the output vector."""
        robot, n = self.robot, self.n
        narm = len(robot.arm_joints)
        spec = self.tick
        lay = Layout((*tick.TICK, *spec.header))
        lay.set(N, n)
        lay.set(NV, robot.nv)
        lay.set(tick.NARM, narm)
        lay.ints(tick.I_ARM, robot.arm_coordinate_indices())
        colptr, rows, vals = csc_columns(np.asarray(self.nominal.S))
        lay.set(NNZ, len(rows))
        lay.ints(CP, colptr)
        lay.ints(RW, rows)
        lay.floats(SV, vals)
        blocks = list(self.subsystems.values())  # base first
        pointers = np.cumsum([0] + [len(b) for b in blocks]).tolist()
        lay.set(tick.NSUB, len(blocks))
        lay.ints(tick.I_SUB, pointers + [int(i) for b in blocks for i in b])
        sid = np.zeros(n, dtype=int)
        for k, b in enumerate(blocks):
            sid[b] = k
        lay.ints(tick.I_SID, sid)
        gains = self.kinematics.gains
        if isinstance(gains, TsaiGains):
            lay.set(tick.LAW, tick.TSAI)
            lay.floats(tick.W_GAIN, [gains.k1, gains.k2, gains.delta, gains.alpha])
        else:
            lay.set(tick.LAW, tick.KANAYAMA)
            lay.floats(tick.W_GAIN, [gains.k1, gains.k2, gains.k3, 0.0])
        lay.floats(tick.W_KARM, self.kinematics.K_arm)
        lay.floats(tick.W_BINV, self.Bbar_inv)
        lay.floats(tick.W_MBAR, n * n)
        limits = self.command_limits
        lay.set(tick.CMDF, int(limits is not None))
        dims = {"n": n, "n_arm": narm, "n_cf": n if limits is not None else 0, **self._dims()}
        if limits is not None:  # the command filter: x1, x2 (zeros), M, R, omega_n
            wn = self.params.command_filter_wn
            lay.floats(tick.W_CF, np.concatenate([np.zeros(2 * n), *limits, [wn]]))
            lay.offsets(tick.COMMAND_FILTER_SLOTS, tick.COMMAND_FILTER.offsets(dims))
        self._layout(lay)
        #: the slices of the declared states within ``W_X`` (for the Python views)
        self._states = spec.lay_out(lay, self.params, dims)
        self._build_out(lay, dims)
        self._ip, self._w = lay.build()
        if limits is not None:  # views of the filter's state (the numpy path's too)
            cf = tick.COMMAND_FILTER.slices(dims)
            self._filter_state = tuple(
                self._view(tick.W_CF, cf[name].start, n) for name in ("x1", "x2")
            )
        nominal = self.nominal
        self._model, self._data = nominal.model, nominal.data
        self._eta_shape, self._coords_shape, self._arm_shape = (n,), (robot.nv,), (narm,)

    def _build_out(self, lay: Layout, dims: Mapping[str, int]) -> None:
        """The output vector from its declaration: header offsets, size, signal slots."""
        spec = self.tick
        common, extras, scalars = tick.OUT, spec.extras, spec.scalars
        floats = Segments(*(Segment(name, 1, True) for name in scalars))
        out = common + extras + floats
        offsets = out.offsets(dims)
        assert offsets["tau"] == 0  # the ticks write the torque at out[0]
        lay.offsets(tick.OUT_SLOTS, offsets)
        lay.offsets(spec.out_slots, offsets)
        lay.set(tick.O_F, offsets[scalars[0]])
        self._out_size = out.size(dims)
        self._f0 = offsets[scalars[0]]
        signals = out.signals(dims)
        own = [name for name in (*extras.names, *scalars) if name not in tick.SCALARS]
        order = list(self.signal_order) if self.signal_order is not None else own
        if sorted(order) != sorted(own):
            raise ValueError(f"{type(self).__name__}.signal_order must name {own}")
        names = (*common.names[1:], *tick.SCALARS, *order)
        if self.command_limits is None:  # V_raw (n_cf = 0) is no signal without the filter
            names = tuple(name for name in names if name != "V_raw")
        self._slots = [(name, *signals[name]) for name in names]

    def _view(self, slot: int, start: int, size: int) -> np.ndarray:
        """A view of ``size`` entries of ``w`` at ``start`` within the segment of ``slot``."""
        return view(self._ip, self._w, slot, start, size)

    def _measured(self, state: Measurement) -> tuple[np.ndarray, np.ndarray]:
        """``(coords, eta)`` as float64 vectors; DimensionError as :meth:`compute`."""
        eta = np.asarray(state.eta, dtype=float)
        coords = np.asarray(state.coords, dtype=float)
        if eta.shape != (self.n,) or coords.shape != (self.robot.nv,):
            raise self._shape_error(eta, state)
        return coords, eta

    def _ref_row(self, ref: ReferenceSample) -> np.ndarray:
        """``ref`` as a reference-table row (numpy broadcasting rules for its arrays)."""
        size = self._arm_shape[0]
        base = ref.base
        row = np.empty(reference_width(size))
        row[:3] = _vec(base.pose, 3)
        row[3:BASE_WIDTH] = (base.v, base.omega, base.v_dot, base.omega_dot)
        q_d, dq_d, ddq_d = arm_columns(size)
        row[q_d] = _vec(ref.q_d, size)
        row[dq_d] = _vec(ref.dq_d, size)
        row[ddq_d] = _vec(ref.ddq_d, size)
        # read-only like the simulator's table rows: one compiled signature for both callers
        row.setflags(write=False)
        return row

    def _compute_tick(self, t: float, state: Measurement, ref: ReferenceSample) -> ControlOutput:
        """:meth:`compute` on the kernel paths: checks, then :meth:`_packed_tick`."""
        coords, eta = state.coords, state.eta
        if not (
            type(eta) is np.ndarray
            and type(coords) is np.ndarray
            and eta.dtype is _F64
            and coords.dtype is _F64
            and eta.shape == self._eta_shape
            and coords.shape == self._coords_shape
        ):
            coords, eta = self._measured(state)
        out = np.empty(self._out_size)
        self._packed_tick(float(t), coords, eta, state.q, self._ref_row(ref), out)
        return ControlOutput(out[: self.n], self._signals_of(out))

    def _packed_tick(self, t: float, coords: Vec, eta: Vec, q: Vec, ref: Vec, out: Vec) -> None:
        """One tick into ``out`` (the :class:`~.base.PackedTick` contract): clock, then the
        controller's :meth:`_run_tick`."""
        t_prev = self._t_prev
        if t_prev is None:
            dt = -1.0
        else:
            dt = t - t_prev
            if dt < 0:
                raise self._time_error(t)
        self._t_prev = t
        self._run_tick(dt, coords, eta, q, ref, out)
        self._last_out = out

    def _run_tick(self, dt: float, coords: Vec, eta: Vec, q: Vec, ref: Vec, out: Vec) -> None:
        """The controller's kernels for one tick (``dt = -1`` on the first after a reset):
        torque and signals into ``out``; raises the numpy path's exceptions.

        Calls the first entry point of :attr:`tick` as ``entry(ip, w, dt, coords, eta, ref,
        *inputs, out)`` with the ``inputs`` of :meth:`_tick_inputs` and checks its status; a
        controller whose law takes a second kernel calls it after this one. CTC and SMNN
        (HSMNN) write this body out in their own ``_run_tick`` (it runs once per control
        step: a ``super()`` call and a :meth:`_tick_inputs` call are a measurable part of it).
        """
        status = self._entry(
            self._ip, self._w, dt, coords, eta, ref, *self._tick_inputs(eta, q), out
        )
        if status:  # not OK: the numpy path's exception (the check is not called per tick)
            self._check_status(status, out)

    def _tick_inputs(self, eta: Vec, q: Vec) -> tuple[Vec, ...]:
        """The arguments of the tick's entry point between ``ref`` and ``out``: what it
        needs from Pinocchio at ``q`` (and ``eta``, the measured state) or buffers it
        writes; none by default."""
        return ()

    def packed(self) -> PackedTick | None:
        """The tick for the simulator's fused loop; ``None`` on the numpy path (a subclass
        that overrides :meth:`compute` overrides this too, to return ``None``)."""
        if self._ticks is None:
            return None  # the numpy path: the simulator calls compute()
        return PackedTick(self._packed_tick, self._out_size, tuple(self._slots))

    def _signals_of(self, out: np.ndarray) -> dict[str, np.ndarray | float]:
        """The logged signals of a tick's output vector (arrays are views of ``out``)."""
        return {
            name: float(out[start]) if scalar else out[start:stop]
            for name, start, stop, scalar in self._slots
        }

    def _check_status(self, status: int, out: np.ndarray) -> None:
        """Raise the numpy path's exception for a tick's status (nothing for ``OK``, 0)."""
        if status == tick.OK:
            return
        if status == tick.ALPHA_BOUND:
            gains = self.kinematics.gains
            assert isinstance(gains, TsaiGains)
            raise alpha_bound_error(float(out[int(self._ip[tick.O_E])]), gains.alpha)
        if status == tick.SINGULAR:
            raise np.linalg.LinAlgError("Singular matrix")
        raise RuntimeError(f"{self.name}: tick failed with status {status}")  # pragma: no cover


def _vec(x: Any, size: int) -> np.ndarray:
    """``x`` as a float64 vector of ``size`` entries (numpy broadcasting rules)."""
    if type(x) is np.ndarray and x.dtype is _F64 and x.shape == (size,):
        return x
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (size,)))


def _fields(params: Params) -> dict[str, Any]:
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
