"""The true plant: a perturbed copy of the nominal model with an event schedule.

Controllers are designed on the nominal model (``robot.model``). The plant simulated
against them is a *separate* copy that changes at given times (docs/model.md section 3):

* inertial steps on named links: added mass ``dm`` [kg] at the link's mass centre and
  added rotational inertia ``dI`` [kg m^2] on all three principal moments (so the body
  stays physically valid);
* viscous friction ``Fbar = f * eta`` (element-wise, reduced coordinates) and a constant
  disturbance ``taubar_d`` (reduced coordinates), from the event time on.

Events accumulate: a second event adds to the first. The nominal model is never touched.
Reduced forward dynamics:

    Mbar(q) etadot = Bbar tau - (Cbar eta + Gbar) - Fbar(eta) - taubar_d
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ._ranges import ANY, NON_NEGATIVE
from .dynamics import ReducedDynamics, _is_vec, _make_pack, _solve_error, stepper_kernels
from .errors import DimensionError, ParameterError
from .robot import Robot

__all__ = ["TruePlant", "UncertaintyEvent"]


#: what each event value may be (the scenario keys take the same ranges)
_EVENT_RANGES = {
    "link_mass": ANY,  # and the link's mass stays >= 0 (checked against the robot)
    "link_inertia": NON_NEGATIVE,  # added on the principal moments: never below the link's
    "friction": NON_NEGATIVE,
    "disturbance": ANY,
}


def _frozen_mapping(values: Mapping[str, float] | None, what: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, value in (values or {}).items():
        problem = _EVENT_RANGES[what].problem(value)
        if problem is not None:
            raise ParameterError(f"{what}[{name!r}] {problem}")
        out[str(name)] = float(value)
    return out


@dataclasses.dataclass(frozen=True)
class UncertaintyEvent:
    """A change of the true plant at ``time`` [s].

    ``link_mass``: link name -> added mass [kg]; ``link_inertia``: link name -> added
    rotational inertia [kg m^2] (on each principal moment); ``friction``: viscous
    coefficients per reduced coordinate (length n); ``disturbance``: constant
    generalized force per reduced coordinate (length n).
    """

    time: float
    link_mass: Mapping[str, float] = dataclasses.field(default_factory=dict)
    link_inertia: Mapping[str, float] = dataclasses.field(default_factory=dict)
    friction: Sequence[float] | None = None
    disturbance: Sequence[float] | None = None

    def __post_init__(self) -> None:
        if NON_NEGATIVE.problem(self.time) is not None:
            raise ParameterError(f"event time {NON_NEGATIVE.problem(self.time)}")
        object.__setattr__(self, "link_mass", _frozen_mapping(self.link_mass, "link_mass"))
        object.__setattr__(self, "link_inertia", _frozen_mapping(self.link_inertia, "link_inertia"))
        for name in ("friction", "disturbance"):
            value = getattr(self, name)
            if value is not None:
                arr = np.array(value, dtype=float).ravel()
                bad = [x for x in arr.tolist() if _EVENT_RANGES[name].problem(x) is not None]
                if bad:
                    problem = _EVENT_RANGES[name].problem(bad[0])
                    raise ParameterError(f"event {name} entries {problem} (in {arr.tolist()})")
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)


class TruePlant:
    """The simulated robot: its own Pinocchio model, perturbed by events over time.

    ``fast`` is handed to its :class:`~mmctrl.dynamics.ReducedDynamics` and selects the
    path of the integration (:attr:`path`):

    * ``"fast"`` (``fast=None`` or ``True`` with numba installed): RK4 in place, the
      reduced model, Cholesky solve and stage updates in kernels compiled from
      :mod:`mmctrl._stepper`, around ``crba`` and ``nonLinearEffects``;
    * ``"reference"`` (``fast=False``, ``MMCTRL_PURE_PYTHON=1`` or no numba): the same
      functions run by CPython, bit for bit the same states;
    * ``"numpy"``: the generic RK4 of :func:`mmctrl.simulate.rk4_step` over
      :meth:`derivatives` (numpy and SciPy formulas on the reference path), for subclasses
      that override :meth:`acceleration` or :meth:`derivatives`, or dynamics that are not
      a stock :class:`~mmctrl.dynamics.ReducedDynamics`. The specification the other two
      are tested against.

    A plant owns preallocated work buffers: it is not thread-safe, use one per thread.
    """

    def __init__(
        self,
        robot: Robot,
        events: Sequence[UncertaintyEvent] = (),
        *,
        fast: bool | None = None,
    ) -> None:
        self.robot = robot
        self.events = tuple(sorted(events, key=lambda e: e.time))
        for event in self.events:
            self._validate(event)
        self._fast_request = fast
        self._pack: Any = None  # scratch of derivatives() on the fast path
        self._rk4: _Stepper | None = None  # scratch of simulate.rk4_step
        self.reset()

    # ---------------------------------------------------------------- events
    def _validate(self, event: UncertaintyEvent) -> None:
        model = self.robot.model
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        for table in (event.link_mass, event.link_inertia):
            for link in table:
                if not model.existFrame(link, pin.FrameType.BODY):
                    raise ParameterError(
                        f"event at t={event.time:g} s names link {link!r}, which is not in "
                        f"{self.robot.name}; links: {', '.join(links)}"
                    )
        for link, dm in event.link_mass.items():
            mass = self.robot.link_inertials.get(link, (0.0, None))[0]
            if mass + dm < 0:
                raise ParameterError(
                    f"event at t={event.time:g} s: link {link!r} mass {mass:g} kg + {dm:g} kg < 0"
                )
        n = self.robot.n
        for name in ("friction", "disturbance"):
            value = getattr(event, name)
            if value is not None and len(value) != n:
                raise DimensionError(
                    f"event at t={event.time:g} s: {name} has {len(value)} entries, the "
                    f"reduced dimension of {self.robot.name} is {n} "
                    f"({', '.join(self.robot.eta_names)})"
                )

    def reset(self) -> None:
        """Back to the nominal parameters, no event applied."""
        self.model = pin.Model(self.robot.model)  # a deep copy
        self.dynamics = ReducedDynamics(self.robot, self.model, fast=self._fast_request)
        if self.dynamics.fast and self._pack is None:
            self._pack = _make_pack(
                self.dynamics._kern, self.robot, self.dynamics.S, self.dynamics.Bbar
            )
        self.friction = np.zeros(self.robot.n)
        self.disturbance = np.zeros(self.robot.n)
        self._applied = 0

    def next_event_time(self) -> float:
        if self._applied < len(self.events):
            return self.events[self._applied].time
        return float("inf")

    def advance_to(self, t: float) -> list[UncertaintyEvent]:
        """Apply every event due at or before ``t``; return those applied now."""
        applied = []
        while self._applied < len(self.events) and self.events[self._applied].time <= t + 1e-12:
            event = self.events[self._applied]
            self._apply(event)
            applied.append(event)
            self._applied += 1
        return applied

    def _apply(self, event: UncertaintyEvent) -> None:
        model = self.model
        for link in set(event.link_mass) | set(event.link_inertia):
            frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
            dm = event.link_mass.get(link, 0.0)
            dI = event.link_inertia.get(link, 0.0)
            com = self.robot.link_inertials.get(link, (0.0, np.zeros(3)))[1]
            added = frame.placement.act(pin.Inertia(dm, com, dI * np.eye(3)))
            model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + added
        if event.friction is not None:
            self.friction = self.friction + event.friction
        if event.disturbance is not None:
            self.disturbance = self.disturbance + event.disturbance

    # -------------------------------------------------------------- dynamics
    def acceleration(self, q: np.ndarray, eta: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``etadot`` of the true plant at ``(q, eta)`` under input ``tau``."""
        dyn = self.dynamics
        if getattr(dyn, "_fused", False):
            n, friction, disturbance = dyn._n, self.friction, self.disturbance
            if (
                _is_vec(eta, n)
                and _is_vec(tau, n)
                and _is_vec(friction, n)
                and _is_vec(disturbance, n)
            ):
                return dyn._forward(q, eta, tau, friction, disturbance)  # type: ignore[no-any-return]
        from scipy.linalg import cho_factor, cho_solve  # the numpy path only (0.15 s to import)

        Mbar, h = dyn.mass_and_bias(q, eta)
        rhs = dyn.Bbar @ tau - h - self.friction * eta - self.disturbance
        return np.asarray(cho_solve(cho_factor(Mbar), rhs))

    def derivatives(
        self, coords: np.ndarray, eta: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(coords_dot, etadot)``; ``coords_dot = (v cos th, v sin th, omega, S eta ...)``."""
        pack = self._pack
        if (
            pack is not None
            and getattr(self.dynamics, "fast", False)
            and _is_vec(coords, pack.nv)
            and _is_vec(eta, pack.n)
        ):
            self.dynamics._kern.prepare(coords, eta, pack.ip, pack.w)  # q, S eta, coords_dot
            coords_dot = pack.coords_dot.copy()
            stock = type(self).acceleration is TruePlant.acceleration
            return coords_dot, self.acceleration(pack.q if stock else pack.q.copy(), eta, tau)
        q = self.robot.configuration(coords)
        coords_dot = self.dynamics.S @ eta
        coords_dot[0] = eta[0] * np.cos(coords[2])
        coords_dot[1] = eta[0] * np.sin(coords[2])
        return coords_dot, self.acceleration(q, eta, tau)

    @property
    def path(self) -> str:
        """``"fast"``, ``"reference"`` or ``"numpy"``: how RK4 steps run (see the class)."""
        if not self._steps_in_place():
            return "numpy"
        return "fast" if self.dynamics.fast else "reference"

    def _steps_in_place(self) -> bool:
        return bool(
            isinstance(self.dynamics, ReducedDynamics)
            and getattr(self.dynamics, "_stock", False)
            and type(self).acceleration is TruePlant.acceleration
            and type(self).derivatives is TruePlant.derivatives
        )

    def _stepper(self, shared: bool = False) -> _Stepper | None:
        """An in-place RK4 integrator (fast or reference path), ``None`` on the numpy path.

        ``shared``: the plant's own stepper (used by ``rk4_step``); otherwise a new one
        with its own buffers (the simulator holds views into them).
        """
        if not self._steps_in_place():
            return None
        if not shared:
            return _Stepper(self)
        if self._rk4 is None or self._rk4.fast is not self.dynamics.fast:
            self._rk4 = _Stepper(self)
        return self._rk4

    def energy(self, coords: np.ndarray, eta: np.ndarray) -> float:
        """Kinetic plus potential energy [J] of the true plant."""
        q = self.robot.configuration(coords)
        return self.dynamics.kinetic_energy(q, eta) + self.dynamics.potential_energy(q)


class _Stepper:
    """Classical RK4 of a :class:`TruePlant` in place on a work pack (fast or reference path).

    The state lives in :attr:`coords` and :attr:`eta` (views into the pack): set it with
    :meth:`load`, advance it with :meth:`step`. Per stage: ``crba``, ``nonLinearEffects``
    and one kernel that reduces, solves, accumulates the stage and prepares the next
    stage's ``q`` and ``v`` (the last stage prepares the next step's first, so that
    :attr:`q` is always the configuration of the current state). The plant's current
    model, data, friction and disturbance are read at every step, so events and
    :meth:`TruePlant.reset` apply. The kernels are compiled when the plant's dynamics are
    on their fast path, else the same functions run by CPython. Not thread-safe.
    """

    def __init__(self, plant: TruePlant) -> None:
        dyn = plant.dynamics
        self.plant = plant
        #: whether the kernels are compiled
        self.fast: bool = dyn.fast
        self.kern: Any = dyn._kern if dyn.fast else stepper_kernels(False)
        self.pack = _make_pack(self.kern, plant.robot, dyn.S, dyn.Bbar)
        self.coords: np.ndarray = self.pack.coords
        self.eta: np.ndarray = self.pack.eta
        #: Pinocchio configuration of the current state (read-only view)
        self.q: np.ndarray = self.pack.q
        self._n = plant.robot.n
        self.set_bounds(float("inf"), float("inf"))

    def set_bounds(self, position: float, velocity: float) -> None:
        """Bounds for :meth:`step`'s status: ``|x|, |y| <= position``, ``|eta| <= velocity``."""
        self.pack.bounds[0] = position
        self.pack.bounds[1] = velocity

    def load(self, coords: np.ndarray, eta: np.ndarray) -> None:
        """Set the state (copied) and prepare the first stage at it."""
        pack = self.pack
        pack.coords[:] = coords
        pack.eta[:] = eta
        self.kern.prepare(pack.coords, pack.eta, pack.ip, pack.w)

    def step(self, tau: np.ndarray, h: float, substeps: int = 1) -> int:
        """``substeps`` RK4 steps of length ``h`` with ``tau`` (float64, size n) held.

        Returns the kernels' status of the final state (``OK``, ``STATE_NONFINITE`` or
        ``STATE_BEYOND_BOUNDS`` against :meth:`set_bounds`); raises what ``cho_factor``
        would for a singular or non-finite reduced model.
        """
        plant = self.plant
        dyn = plant.dynamics
        model, data = dyn.model, dyn.data
        n, friction, disturbance = self._n, plant.friction, plant.disturbance
        if not (_is_vec(friction, n) and _is_vec(disturbance, n)):  # e.g. a scalar set by hand
            friction = np.ascontiguousarray(
                np.broadcast_to(np.asarray(friction, dtype=float), (n,))
            )
            disturbance = np.ascontiguousarray(
                np.broadcast_to(np.asarray(disturbance, dtype=float), (n,))
            )
        kern, pack = self.kern, self.pack
        ip, w, q, v = pack.ip, pack.w, pack.q, pack.v
        crba, nle, first, stage = pin.crba, pin.nonLinearEffects, kern.rk4_first, kern.rk4_stage
        status = 0
        for _ in range(substeps):
            # a status of -1, -2 or k > 0 is what cho_factor/cho_solve raise; -3, -4 (the
            # final state's checks) only come from stage 3
            status = first(
                h, tau, friction, disturbance, crba(model, data, q), nle(model, data, q, v), ip, w
            )
            if status:
                raise _solve_error(status)
            if status := stage(1, crba(model, data, q), nle(model, data, q, v), ip, w):
                raise _solve_error(status)
            if status := stage(2, crba(model, data, q), nle(model, data, q, v), ip, w):
                raise _solve_error(status)
            status = stage(3, crba(model, data, q), nle(model, data, q, v), ip, w)
            if status != 0 and status > -3:
                raise _solve_error(status)
        return status
