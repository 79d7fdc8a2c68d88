"""The interface every torque-level controller implements.

A controller sees the *nominal* model only (a :class:`~mmctrl.model.dynamics.ReducedDynamics`
on ``robot.model``), the measured state and the reference; it never touches the plant.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from ..model.dynamics import ReducedDynamics
from ..signals.reference import ReferenceSample

__all__ = ["ControlOutput", "Controller", "Measurement", "PackedTick"]


# Both are built once per control tick: their ``__init__`` is written out (``init=False``)
# and stores into the instance ``__dict__``, about twice as fast as the generated one (one
# ``object.__setattr__`` per field); the rest is the frozen dataclass's own.
@dataclasses.dataclass(frozen=True, init=False)
class Measurement:
    """The measured state at time ``t`` (perfect measurement of the true plant)."""

    t: float  # [s]
    coords: np.ndarray  # (nv,) pose of P0 (x, y, th) then joint coordinates
    q: np.ndarray  # (nq,) the same as a Pinocchio configuration
    eta: np.ndarray  # (n,) reduced velocity (v, omega, arm joint rates)

    def __init__(self, t: float, coords: np.ndarray, q: np.ndarray, eta: np.ndarray) -> None:
        self.__dict__.update(t=t, coords=coords, q=q, eta=eta)  # frozen: no __setattr__


@dataclasses.dataclass(frozen=True, init=False)
class ControlOutput:
    """Torque ``tau`` (n,) = (tau_R, tau_L, arm torques) and signals to log."""

    tau: np.ndarray
    signals: Mapping[str, np.ndarray | float] = dataclasses.field(default_factory=dict)

    def __init__(
        self, tau: np.ndarray, signals: Mapping[str, np.ndarray | float] | None = None
    ) -> None:
        d = self.__dict__
        d["tau"] = tau
        d["signals"] = {} if signals is None else signals


@dataclasses.dataclass(frozen=True)
class PackedTick:
    """A controller's tick on flat arrays, for the simulator's fused loop.

    ``tick(t, coords, eta, q, ref, out)`` does exactly what ``compute(t, Measurement(t,
    coords, q, eta), ReferenceSample.from_row(t, ref))`` does (same states advanced,
    same numbers bit for bit, same exceptions) but writes the torque into ``out[:n]`` and
    every signal into ``out`` (``size`` entries) instead of returning them. ``t`` is a
    float, ``coords`` (nv), ``eta`` (n), ``q`` (nq), ``ref`` (a
    :meth:`~mmctrl.signals.reference.Reference.table` row) and ``out`` float64 C-contiguous
    vectors, valid only during the call (the tick keeps no reference to the inputs).
    ``signals``: ``(name, start, stop, scalar)`` per signal, in ``compute``'s order;
    ``scalar`` ones are logged as a single value ``out[start]``.
    """

    tick: Callable[[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
    size: int
    signals: tuple[tuple[str, int, int, bool], ...]


class Controller(abc.ABC):
    """A torque-level tracking controller on the nominal reduced model."""

    #: short name used by the CLI, scenario files and logs (``ctc``, ``hsmnn``, ...)
    name: str = "controller"

    def __init__(self, nominal: ReducedDynamics) -> None:
        self.nominal = nominal
        self.robot = nominal.robot

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget all internal state (integrators, adaptive weights) before a run."""

    @abc.abstractmethod
    def compute(self, t: float, state: Measurement, ref: ReferenceSample) -> ControlOutput:
        """Torque at time ``t``; may advance internal states by one control period."""

    def lyapunov(self) -> float | None:
        """Value of the Lyapunov function of the controller's proof at the last call."""
        return None

    def packed(self) -> PackedTick | None:
        """The tick in packed form, or ``None`` (the default): the simulator then calls
        :meth:`compute`. Built-in controllers on their compiled and interpreted paths have one
        (and return ``None`` in a subclass that overrides ``compute``, so that it is called)."""
        return None
