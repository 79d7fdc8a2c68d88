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
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

import numpy as np

from ..dynamics import ReducedDynamics
from ..errors import DimensionError, ParameterError
from ..reference import ReferenceSample
from ._params import Params, choice, gain, gain_vector, nested
from .base import Controller, ControlOutput, Measurement
from .kinematic import KINEMATIC_LAWS, KanayamaGains, KinematicLaw, KinematicOutput, TsaiGains

__all__ = [
    "TrackingController",
    "TrackingParams",
    "block_mask",
    "frobenius",
    "is_case_a",
    "neutral_inertia",
    "velocity_error_energy",
]

TP = TypeVar("TP", bound="TrackingParams")


@dataclasses.dataclass(frozen=True, kw_only=True)
class TrackingParams(Params):
    """Kinematic-level parameters shared by every controller.

    ``kinematic``: the base law, ``"kanayama"`` or ``"tsai"`` (eq. 9). ``None`` picks the
    MODEL.md 6 default for the robot: Tsai for a robot with arms (Case A), Kanayama for
    a base-only robot (Case B). ``kinematic_gains``: a :class:`KanayamaGains` /
    :class:`TsaiGains` or a plain mapping of their fields; ``None`` gives the law's
    defaults (Case B: k1 = 10, k2 = 16, k3 = 8; Case A: k1 = 2, k2 = 4, delta = 2,
    alpha = 0.05). ``K_arm``: eq. (10) gain K_i [1/s], a scalar or one per arm joint
    (eta order).
    """

    kinematic: str | None = choice(None, KINEMATIC_LAWS, optional=True)
    kinematic_gains: KanayamaGains | TsaiGains | None = nested(None)
    K_arm: float | tuple[float, ...] = gain(5.0)

    def _coerce_kinematic_gains(self, value: Any) -> KanayamaGains | TsaiGains | None:
        owner = type(self).__name__
        if value is None or isinstance(value, (KanayamaGains, TsaiGains)):
            return value
        if not isinstance(value, Mapping):
            raise ParameterError(
                f"{owner}.kinematic_gains must be KanayamaGains, TsaiGains or a mapping of "
                f"their fields, got {value!r}"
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
    """Whether the robot carries arms: the defaults then follow Case A, else Case B."""
    return bool(nominal.robot.arm_joints)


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
    """Frobenius norm (cheaper than ``np.linalg.norm`` on small arrays)."""
    return math.sqrt(float(np.vdot(a, a)))


def velocity_error_energy(e_s: np.ndarray, Mbar: np.ndarray, mask: np.ndarray) -> float:
    """``sum_j e_j^T Mbar_jj e_j / 2`` over the subsystems (the e_v, z_j2 terms of V_b, eq. 32).

    ``mask`` is :func:`block_mask` of the subsystems.
    """
    return 0.5 * float(e_s @ (Mbar * mask) @ e_s)


class TrackingController(Controller, abc.ABC):
    """A controller made of a kinematic law and a torque law on the nominal model.

    Subclasses set ``name`` and ``params_class``, may check sizes in :meth:`_setup`,
    clear their states in :meth:`_reset_states`, advance them in :meth:`_integrate`
    (forward Euler, see the module docstring) and compute the torque in
    :meth:`_control`.
    """

    params_class: ClassVar[type[TrackingParams]] = TrackingParams

    def __init__(
        self, nominal: ReducedDynamics, params: TrackingParams | None = None, **overrides: Any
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
        self._setup()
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

    # ------------------------------------------------------------ the interface
    def reset(self) -> None:
        self._t_prev = None
        self._lyapunov = None
        self._reset_states()

    def lyapunov(self) -> float | None:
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
        eta = np.asarray(state.eta, dtype=float)
        if eta.shape != (self.n,) or np.asarray(state.coords).shape != (self.robot.nv,):
            raise DimensionError(
                f"{self.name} on {self.robot.name}: measured eta has shape {eta.shape} and "
                f"coords {np.asarray(state.coords).shape}, expected ({self.n},) and "
                f"({self.robot.nv},)"
            )
        dt = None
        if self._t_prev is not None:
            dt = float(t) - self._t_prev
            if dt < 0:
                raise ParameterError(
                    f"{self.name}: time went back from {self._t_prev:g} s to {t:g} s; "
                    "call reset() before a new run"
                )
            self._integrate(dt)
        self._t_prev = float(t)
        kin = self.kinematics(state.coords, eta, ref)
        tau, extra, lyap = self._control(dt, state, ref, kin)
        self._lyapunov = float(lyap)
        signals: dict[str, np.ndarray | float] = {
            "e": kin.e,
            "z1": kin.z1,
            "e_s": kin.e_s,
            "V_cd": kin.V_cd,
            "V_cd_dot": kin.V_cd_dot,
            "V_kin": kin.lyapunov,
            "lyapunov": self._lyapunov,
            **extra,
        }
        return ControlOutput(np.asarray(tau, dtype=float), signals)


def _fields(params: Params) -> dict[str, Any]:
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
