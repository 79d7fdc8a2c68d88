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

    Mbar(q) etadot = Bbar tau - (Cbar eta + Gbar) - Fbar(eta) - taubar_d + taubar_stop

``taubar_stop`` (``joint_ranges="urdf"``, the default) keeps every arm joint with a finite
URDF range inside it: a stiff, damped, one-sided stop on the joint's own coordinate,
``-(k d + c qdot)`` at a depth ``d`` beyond the bound while that pushes back, with ``k``
and ``c`` chosen from the joint's effective inertia and the plant step
(:func:`mmctrl.kernels.plant.stop_gains`, docs/plants.md, Joint ranges); zero inside the range,
so a run that stays inside is bit for bit a run without stops. ``joint_ranges="none"`` is
the paper's plant (no stops).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pinocchio as pin

from .._ranges import ANY, NON_NEGATIVE
from ..errors import DimensionError, ParameterError
from ..kernels.family import direct, resolve_path
from ..kernels.plant import OK, STATE_BEYOND_BOUNDS, STATE_NONFINITE, STATE_TIPPED, stop_gains
from ..model.dynamics import (
    ReducedDynamics,
    is_vector,
    joint_stops,
    make_pack,
    plant_kernel_set,
    solve_error,
)
from ..model.robot import Robot

if TYPE_CHECKING:
    from ..signals.log import SimulationLog

__all__ = [
    "OK",
    "STATE_BEYOND_BOUNDS",
    "STATE_NONFINITE",
    "STATE_TIPPED",
    "DEFAULT_STEP",
    "JOINT_RANGES",
    "EventSchedule",
    "Plant",
    "RK4Stepper",
    "Recorder",
    "TruePlant",
    "UncertaintyEvent",
    "added_inertia",
    "check_event",
    "python_recorder",
    "rk4_step",
]

#: ``joint_ranges`` of a plant: ``"urdf"`` keeps the arm joints within their URDF ranges,
#: ``"none"`` has no stops (the paper's plant)
JOINT_RANGES = ("urdf", "none")
#: the plant step [s] the stops are tuned to before the first step sets it (``TruePlant.step``)
DEFAULT_STEP = 1e-3

INF = float("inf")

#: ``record(k, tau) -> bool`` of one run (:meth:`Plant.recorder`)
Recorder = Callable[[int, np.ndarray], bool]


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


def check_event(robot: Robot, event: UncertaintyEvent) -> None:
    """Refuse an ``event`` that does not fit ``robot``: an unknown link, a link mass made
    negative, friction or disturbance of the wrong size (one-line errors)."""
    model = robot.model
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    for table in (event.link_mass, event.link_inertia):
        for link in table:
            if not model.existFrame(link, pin.FrameType.BODY):
                raise ParameterError(
                    f"event at t={event.time:g} s names link {link!r}, which is not in "
                    f"{robot.name}; links: {', '.join(links)}"
                )
    for link, dm in event.link_mass.items():
        mass = robot.link_inertials.get(link, (0.0, None))[0]
        if mass + dm < 0:
            raise ParameterError(
                f"event at t={event.time:g} s: link {link!r} mass {mass:g} kg + {dm:g} kg < 0"
            )
    n = robot.n
    for name in ("friction", "disturbance"):
        value = getattr(event, name)
        if value is not None and len(value) != n:
            raise DimensionError(
                f"event at t={event.time:g} s: {name} has {len(value)} entries, the "
                f"reduced dimension of {robot.name} is {n} ({', '.join(robot.eta_names)})"
            )


def added_inertia(robot: Robot, event: UncertaintyEvent, link: str) -> tuple[int, pin.Inertia]:
    """What ``event`` adds to ``link`` of ``robot``: ``(joint, inertia)``, the Pinocchio
    joint that carries the link and the added spatial inertia in that joint's frame (mass
    ``dm`` at the link's URDF mass centre, ``dI`` on its three principal moments)."""
    model = robot.model
    frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
    dm = event.link_mass.get(link, 0.0)
    dI = event.link_inertia.get(link, 0.0)
    com = robot.link_inertials.get(link, (0.0, np.zeros(3)))[1]
    return int(frame.parentJoint), frame.placement.act(pin.Inertia(dm, com, dI * np.eye(3)))


def python_recorder(
    log: SimulationLog, coords: np.ndarray, eta: np.ndarray, torque_bound: float
) -> Recorder:
    """``record(k, tau)`` in plain Python: row ``k`` of ``log.coords``, ``log.eta`` and
    ``log.tau`` from the state views ``coords``, ``eta`` and ``tau``; whether every torque
    entry is finite and within ``torque_bound``."""

    def record(k: int, tau: np.ndarray) -> bool:
        log.coords[k] = coords
        log.eta[k] = eta
        log.tau[k] = tau
        largest = float(np.abs(tau).max()) if tau.size else 0.0  # NaN when one entry is
        return math.isfinite(largest) and largest <= torque_bound

    return record


class EventSchedule:
    """The event schedule of a plant (:meth:`Plant.next_event_time`, :meth:`Plant.advance_to`):
    ``events`` sorted by time, applied in order through the plant's ``apply_event``; the
    plant's ``reset`` sets ``_applied`` back to 0."""

    events: tuple[UncertaintyEvent, ...] = ()
    _applied = 0

    def apply_event(self, event: UncertaintyEvent) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def next_event_time(self) -> float:
        """The time [s] of the next event not yet applied (``inf`` when none is left)."""
        if self._applied < len(self.events):
            return self.events[self._applied].time
        return float("inf")

    def advance_to(self, t: float) -> list[UncertaintyEvent]:
        """Apply every event due at or before ``t`` [s]; return those applied now."""
        applied = []
        while self._applied < len(self.events) and self.events[self._applied].time <= t + 1e-12:
            event = self.events[self._applied]
            self.apply_event(event)
            applied.append(event)
            self._applied += 1
        return applied


class Plant(Protocol):
    """What :func:`mmctrl.sim.simulate.simulate` needs of a plant (docs/plants.md).

    One control period is :meth:`advance` with the torque held (the plant's own substeps
    inside, set with :meth:`configure`); the state is read through :meth:`state` and
    :meth:`configuration`, views that :meth:`reset` and :meth:`advance` update in place
    (the simulator reads them once). :meth:`recorder` returns the run's ``record(k, tau)``,
    which writes row ``k`` of the log's state and torque and checks the torque (a plant
    may do it in a compiled kernel). Events
    (:class:`UncertaintyEvent`) come from the plant's own schedule (:meth:`next_event_time`,
    :meth:`advance_to`) or one at a time (:meth:`apply_event`). :meth:`validity` returns
    the physical-validity signals of the last period (the reduced model has none; a contact
    simulator reports e.g. penetration depth).
    """

    robot: Robot

    def configure(self, *, substeps: int, bounds: tuple[float, float]) -> None: ...

    def reset(self, coords0: np.ndarray | None = None, eta0: np.ndarray | None = None) -> None: ...

    def advance(self, tau: np.ndarray, dt: float) -> int: ...

    def state(self) -> tuple[np.ndarray, np.ndarray]: ...

    def configuration(self) -> np.ndarray: ...

    def recorder(self, log: SimulationLog, torque_bound: float) -> Recorder: ...

    def next_event_time(self) -> float: ...

    def advance_to(self, t: float) -> list[UncertaintyEvent]: ...

    def apply_event(self, event: UncertaintyEvent) -> None: ...

    def validity(self) -> dict[str, float]: ...

    def joint_speeds(self) -> np.ndarray | None: ...


class TruePlant(EventSchedule):
    """The simulated robot: its own Pinocchio model, perturbed by events over time.

    It implements :class:`Plant`. ``path`` (:mod:`mmctrl.kernels.family`; also handed to
    its :class:`~mmctrl.model.dynamics.ReducedDynamics`) selects how RK4 steps run:

    * ``"compiled"`` (the default when numba imports): RK4 in place, the reduced model,
      Cholesky solve and stage updates in numba kernels compiled from
      :mod:`mmctrl.kernels.plant`, around ``crba`` and ``nonLinearEffects``;
    * ``"interpreted"`` (the default without numba or with ``MMCTRL_PURE_PYTHON=1``): the
      same kernels run by CPython, bit for bit the same states;
    * ``"numpy"``: the generic RK4 of :func:`rk4_step` over :meth:`derivatives` (numpy and
      SciPy formulas): the specification the other two are tested against, and the path
      for a subclass that overrides :meth:`acceleration` or :meth:`derivatives`.

    ``"compiled"`` without numba raises :class:`~mmctrl.kernels.family.PathUnavailable`.

    ``joint_ranges`` (:data:`JOINT_RANGES`): ``"urdf"`` (the default) keeps each arm joint
    within its URDF range by a stiff, damped stop (the module docstring); ``"none"`` has
    none (the paper's plant).

    A plant owns preallocated work buffers: it is not thread-safe, use one per thread.
    """

    def __init__(
        self,
        robot: Robot,
        events: Sequence[UncertaintyEvent] = (),
        *,
        joint_ranges: str = "urdf",
        path: str | None = None,
    ) -> None:
        self.robot = robot
        #: ``"compiled"``, ``"interpreted"`` or ``"numpy"`` (see the class)
        self.path: str = resolve_path(path, "TruePlant")
        if joint_ranges not in JOINT_RANGES:
            raise ParameterError(
                f"joint_ranges must be one of {', '.join(JOINT_RANGES)}, got {joint_ranges!r}"
            )
        #: ``"urdf"`` or ``"none"`` (see the class)
        self.joint_ranges = joint_ranges
        #: the stops, ``(a, iq, lower, upper)`` each (:func:`mmctrl.model.dynamics.joint_stops`)
        self.stops = joint_stops(robot) if joint_ranges == "urdf" else ()
        #: the plant step [s] the stops' stiffness and damping are chosen for: each step
        #: sets it (:data:`DEFAULT_STEP` before the first), :meth:`acceleration` reads it
        self.step = DEFAULT_STEP
        self.events = tuple(sorted(events, key=lambda e: e.time))
        for event in self.events:
            self._validate(event)
        self._pack: Any = None  # scratch of derivatives() on the kernel paths
        self._rk4: RK4Stepper | None = None  # scratch of rk4_step
        self._run: RK4Stepper | None = None  # the state of reset()/advance()
        self._coords = np.zeros(robot.nv)  # the state on the numpy path
        self._eta = np.zeros(robot.n)
        self._q = np.zeros(robot.nq)
        self._substeps = 1
        self._bounds = (INF, INF)
        #: one control period (:meth:`Plant.advance`): bound by :meth:`reset` to the
        #: implementation of the path (the kernels' on the compiled and interpreted paths),
        #: so the simulator's loop calls it directly
        self.advance: Callable[[np.ndarray, float], int] = self._advance_numpy
        self.reset()

    # ---------------------------------------------------------------- events
    def _validate(self, event: UncertaintyEvent) -> None:
        check_event(self.robot, event)

    def configure(self, *, substeps: int = 1, bounds: tuple[float, float] = (INF, INF)) -> None:
        """What :meth:`advance` does: ``substeps`` RK4 steps per period, and the ``bounds``
        of its status (``|x|, |y| <= position``, ``|eta| <= velocity``)."""
        self._substeps = substeps
        self._bounds = (float(bounds[0]), float(bounds[1]))
        if self._run is not None:
            self._run.set_bounds(*self._bounds)
            self._run.substeps = substeps

    def reset(self, coords0: np.ndarray | None = None, eta0: np.ndarray | None = None) -> None:
        """Back to the nominal parameters, no event applied; with ``coords0`` (and ``eta0``,
        zero by default) also the state of :meth:`advance`."""
        self.model = pin.Model(self.robot.model)  # a deep copy
        self.dynamics = ReducedDynamics(self.robot, self.model, path=self.path)
        if self.dynamics.path != "numpy" and self._pack is None:
            self._pack = make_pack(self.robot, self.dynamics.S, self.dynamics.Bbar)
        self.friction = np.zeros(self.robot.n)
        self.disturbance = np.zeros(self.robot.n)
        self._applied = 0
        if coords0 is None:
            return
        eta = np.zeros(self.robot.n) if eta0 is None else eta0
        if self.path == "numpy":
            self._coords[:] = coords0
            self._eta[:] = eta
            self.robot.configuration(self._coords, out=self._q)
            self.advance = self._advance_numpy
            return
        run = self._run = self._run or RK4Stepper(self)
        run.set_bounds(*self._bounds)
        run.substeps = self._substeps
        run.load(np.asarray(coords0, dtype=float), np.asarray(eta, dtype=float))
        self.advance = run.advance

    # ------------------------------------------------------ the Plant protocol
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(coords, eta)`` of the current state: views that :meth:`advance` updates."""
        run = self._run
        if run is not None and self.path != "numpy":
            return run.coords, run.eta
        return self._coords, self._eta

    def configuration(self) -> np.ndarray:
        """The Pinocchio configuration of the current state: a view that :meth:`advance`
        updates (read-only for the caller)."""
        run = self._run
        if run is not None and self.path != "numpy":
            return run.q
        return self._q

    def _advance_numpy(self, tau: np.ndarray, dt: float) -> int:
        """:attr:`advance` on the numpy path: ``substeps`` steps of :func:`rk4_step`."""
        substeps = self._substeps
        h = dt / substeps
        self.step = h
        coords, eta = self._coords, self._eta
        for _ in range(substeps):
            coords, eta = rk4_step(self, coords, eta, tau, h)
        self._coords[:] = coords
        self._eta[:] = eta
        self.robot.configuration(self._coords, out=self._q)
        if not (np.all(np.isfinite(coords)) and np.all(np.isfinite(eta))):
            return STATE_NONFINITE
        position, velocity = self._bounds
        if np.max(np.abs(coords[:2])) > position or np.max(np.abs(eta)) > velocity:
            return STATE_BEYOND_BOUNDS
        return OK

    def recorder(self, log: SimulationLog, torque_bound: float) -> Recorder:
        """``record(k, tau)`` for this run: row ``k`` of ``log.coords``, ``log.eta``,
        ``log.tau`` from the state and ``tau``; whether every torque entry is finite and
        within ``torque_bound``. One kernel call on the compiled and interpreted paths."""
        run = self._run
        if run is not None and self.path != "numpy":
            return run.recorder(log, torque_bound)
        return python_recorder(log, self._coords, self._eta, torque_bound)

    def validity(self) -> dict[str, float]:
        """Physical-validity signals: none for the reduced model (it is valid by construction)."""
        return {}

    def joint_speeds(self) -> None:
        """None: the wheels roll without slipping, so the actuated joints' velocities are
        the rolling constraint's rates of ``eta`` (:func:`mmctrl.plants.actuators.joint_rates`)."""
        return None

    def apply_event(self, event: UncertaintyEvent) -> None:
        """Apply one event now (its time is not checked; :meth:`advance_to` keeps the
        schedule)."""
        self._validate(event)
        model = self.model
        for link in set(event.link_mass) | set(event.link_inertia):
            joint, added = added_inertia(self.robot, event, link)
            model.inertias[joint] = model.inertias[joint] + added
        if event.friction is not None:
            self.friction = self.friction + event.friction
        if event.disturbance is not None:
            self.disturbance = self.disturbance + event.disturbance

    # -------------------------------------------------------------- dynamics
    def acceleration(self, q: np.ndarray, eta: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``etadot`` of the true plant at ``(q, eta)`` under input ``tau`` (with the stops of
        the joints beyond a bound, tuned to :attr:`step`)."""
        dyn = self.dynamics
        if dyn.path != "numpy":
            n, friction, disturbance = dyn.n, self.friction, self.disturbance
            if (
                is_vector(eta, n)
                and is_vector(tau, n)
                and is_vector(friction, n)
                and is_vector(disturbance, n)
            ):
                etadot = dyn.forward(q, eta, tau, friction, disturbance)
                if self._touching(q):
                    etadot = etadot + self._stop_acceleration(dyn.mass(q), q, eta)
                return etadot
        from scipy.linalg import cho_factor, cho_solve  # the numpy path only (0.15 s to import)

        Mbar, h = dyn.mass_and_bias(q, eta)
        rhs = dyn.Bbar @ tau - h - self.friction * eta - self.disturbance
        etadot = np.asarray(cho_solve(cho_factor(Mbar), rhs))
        if self._touching(q):
            etadot = etadot + self._stop_acceleration(Mbar, q, eta)
        return etadot

    def _touching(self, q: np.ndarray) -> bool:
        """Some joint of :attr:`stops` beyond a bound at ``q``."""
        return any(not lower <= q[iq] <= upper for _, iq, lower, upper in self.stops)

    def _stop_acceleration(self, Mbar: np.ndarray, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """``Mbar^-1 taubar_stop`` at ``(q, eta)`` (the numpy formulas of
        :func:`mmctrl.kernels.plant.stop_gains` and its stage): each joint beyond a bound gets
        ``-(k d + c eta_a)`` (upper) or ``k d - c eta_a`` (lower) while that pushes back, with
        ``k, c`` of its effective inertia ``1 / (Mbar^-1)_aa`` and :attr:`step`."""
        from scipy.linalg import cho_factor, cho_solve

        factor = cho_factor(Mbar)
        force = np.zeros(self.robot.n)
        for a, iq, lower, upper in self.stops:
            x = float(q[iq])
            if lower <= x <= upper:
                continue
            unit = np.zeros(self.robot.n)
            unit[a] = 1.0
            k, c = stop_gains(1.0 / float(cho_solve(factor, unit)[a]), self.step)
            if x > upper:
                force[a] -= max(0.0, k * (x - upper) + c * float(eta[a]))
            else:
                force[a] += max(0.0, k * (lower - x) - c * float(eta[a]))
        return np.asarray(cho_solve(factor, force))

    def derivatives(
        self, coords: np.ndarray, eta: np.ndarray, tau: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(coords_dot, etadot)``; ``coords_dot = (v cos th, v sin th, omega, S eta ...)``."""
        pack = self._pack
        if (
            pack is not None
            and self.dynamics.path != "numpy"
            and is_vector(coords, pack.nv)
            and is_vector(eta, pack.n)
        ):
            self.dynamics.kernels.prepare(coords, eta, pack.ip, pack.w)  # q, S eta, coords_dot
            return pack.coords_dot.copy(), self.acceleration(pack.q.copy(), eta, tau)
        q = self.robot.configuration(coords)
        coords_dot = self.dynamics.S @ eta
        coords_dot[0] = eta[0] * np.cos(coords[2])
        coords_dot[1] = eta[0] * np.sin(coords[2])
        return coords_dot, self.acceleration(q, eta, tau)

    def shared_stepper(self) -> RK4Stepper | None:
        """The plant's in-place RK4 integrator for :func:`rk4_step` (``None`` on the numpy
        path); its buffers are its own, apart from the state of :meth:`advance`."""
        if self.path == "numpy":
            return None
        if self._rk4 is None:
            self._rk4 = RK4Stepper(self)
        return self._rk4

    def energy(self, coords: np.ndarray, eta: np.ndarray) -> float:
        """Kinetic plus potential energy [J] of the true plant."""
        q = self.robot.configuration(coords)
        return self.dynamics.kinetic_energy(q, eta) + self.dynamics.potential_energy(q)


class RK4Stepper:
    """Classical RK4 of a :class:`TruePlant` in place on a work pack (compiled or interpreted path).

    The state lives in :attr:`coords` and :attr:`eta` (views into the pack): set it with
    :meth:`load`, advance it with :meth:`advance`. Per stage: ``crba``, ``nonLinearEffects``
    and one kernel that reduces, solves, accumulates the stage and prepares the next
    stage's ``q`` and ``v`` (the last stage prepares the next step's first, so that
    :attr:`q` is always the configuration of the current state). The plant's current
    model, data, friction and disturbance are read at every step, so events and
    :meth:`TruePlant.reset` apply. The kernels are compiled when the plant's dynamics are
    on the compiled path, else the same functions run by CPython. Not thread-safe.
    """

    def __init__(self, plant: TruePlant) -> None:
        dyn = plant.dynamics
        self.plant = plant
        self.kern: Any = plant_kernel_set(plant.path)
        self.pack = make_pack(plant.robot, dyn.S, dyn.Bbar, plant.stops)
        self.coords: np.ndarray = self.pack.coords
        self.eta: np.ndarray = self.pack.eta
        #: Pinocchio configuration of the current state (read-only view)
        self.q: np.ndarray = self.pack.q
        self._n = plant.robot.n
        #: RK4 steps per :meth:`advance`
        self.substeps = 1
        self._stage: Any = self.kern.rk4_stage
        self.set_bounds(float("inf"), float("inf"))

    def set_bounds(self, position: float, velocity: float) -> None:
        """Bounds for :meth:`advance`'s status: ``|x|, |y| <= position``, ``|eta| <= velocity``."""
        self.pack.bounds[0] = position
        self.pack.bounds[1] = velocity

    def load(self, coords: np.ndarray, eta: np.ndarray) -> None:
        """Set the state (copied) and prepare the first stage at it."""
        pack = self.pack
        pack.coords[:] = coords
        pack.eta[:] = eta
        self.kern.prepare(pack.coords, pack.eta, pack.ip, pack.w)
        # the stages' arguments are the pack's buffers and Pinocchio's results, whose types
        # are fixed: their compiled entry point, without the dispatcher (0.1 us a call)
        dyn = self.plant.dynamics
        model, data, q = dyn.model, dyn.data, pack.q
        self._stage = direct(
            self.kern.rk4_stage,
            1,
            pin.crba(model, data, q),
            pin.nonLinearEffects(model, data, q, pack.v),
            pack.ip,
            pack.w,
        )

    def advance(self, tau: np.ndarray, dt: float) -> int:
        """:attr:`substeps` RK4 steps of length ``dt / substeps`` with ``tau`` (float64,
        size n) held.

        Returns the kernels' status of the final state (``OK``, ``STATE_NONFINITE`` or
        ``STATE_BEYOND_BOUNDS`` against :meth:`set_bounds`); raises what ``cho_factor``
        would for a singular or non-finite reduced model.
        """
        plant, substeps = self.plant, self.substeps
        h = dt / substeps
        plant.step = h
        dyn = plant.dynamics
        model, data = dyn.model, dyn.data
        n, friction, disturbance = self._n, plant.friction, plant.disturbance
        if not (is_vector(friction, n) and is_vector(disturbance, n)):  # e.g. a scalar set by hand
            friction = np.ascontiguousarray(
                np.broadcast_to(np.asarray(friction, dtype=float), (n,))
            )
            disturbance = np.ascontiguousarray(
                np.broadcast_to(np.asarray(disturbance, dtype=float), (n,))
            )
        kern, pack = self.kern, self.pack
        ip, w, q, v = pack.ip, pack.w, pack.q, pack.v
        crba, nle, first, stage = pin.crba, pin.nonLinearEffects, kern.rk4_first, self._stage
        status = 0
        for _ in range(substeps):
            # a status of -1, -2 or k > 0 is what cho_factor/cho_solve raise; -3, -4 (the
            # final state's checks) only come from stage 3
            status = first(
                h, tau, friction, disturbance, crba(model, data, q), nle(model, data, q, v), ip, w
            )
            if status:
                raise solve_error(status)
            if status := stage(1, crba(model, data, q), nle(model, data, q, v), ip, w):
                raise solve_error(status)
            if status := stage(2, crba(model, data, q), nle(model, data, q, v), ip, w):
                raise solve_error(status)
            status = stage(3, crba(model, data, q), nle(model, data, q, v), ip, w)
            if status != 0 and status > -3:
                raise solve_error(status)
        return status

    def recorder(self, log: SimulationLog, bound: float) -> Recorder:
        """``record(k, tau)``: row ``k`` of the log's state and torque in one kernel call;
        whether ``tau`` is finite and within ``bound``."""
        pack = self.pack
        return functools.partial(  # type: ignore[no-any-return]
            self.kern.record, pack.ip, pack.w, log.coords, log.eta, log.tau, float(bound)
        )


def rk4_step(
    plant: TruePlant, coords: np.ndarray, eta: np.ndarray, tau: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray]:
    """One classical RK4 step of length ``h`` [s] with ``tau`` held constant.

    From the state ``coords`` (nv) and ``eta`` (n); returns the new ``(coords, eta)``.

    On a :class:`TruePlant` on a kernel path (:attr:`TruePlant.path`), the four stages run
    in place in the kernels of :mod:`mmctrl.kernels.plant` (compiled, or run by CPython);
    any other plant (or input that is not a float64 vector) goes through
    ``plant.derivatives`` (the numpy formulas).
    """
    stepper = None
    if isinstance(plant, TruePlant):
        plant.step = float(h)  # what the stops are tuned to
        stepper = plant.shared_stepper()
    if stepper is not None:
        robot = plant.robot
        if is_vector(coords, robot.nv) and is_vector(eta, robot.n) and is_vector(tau, robot.n):
            stepper.load(coords, eta)
            stepper.advance(tau, float(h))  # substeps = 1
            return stepper.coords.copy(), stepper.eta.copy()
    f = plant.derivatives
    c1, e1 = f(coords, eta, tau)
    c2, e2 = f(coords + 0.5 * h * c1, eta + 0.5 * h * e1, tau)
    c3, e3 = f(coords + 0.5 * h * c2, eta + 0.5 * h * e2, tau)
    c4, e4 = f(coords + h * c3, eta + h * e3, tau)
    return (
        coords + (h / 6.0) * (c1 + 2.0 * c2 + 2.0 * c3 + c4),
        eta + (h / 6.0) * (e1 + 2.0 * e2 + 2.0 * e3 + e4),
    )
