"""mmctrl: model-based control of wheeled (nonholonomic) mobile manipulators.

The data flow is one-way: URDF -> :func:`load_robot` -> :class:`ReducedDynamics` ->
controllers -> :class:`TruePlant` -> :func:`run_simulation` -> :class:`SimulationLog` ->
:func:`compute_metrics`, figures, reports and meshcat replays. matplotlib and meshcat are
imported only by the functions that plot or render.

``mmctrl.metrics`` and ``mmctrl.simulate`` are the modules (``import mmctrl.metrics``); their
main functions are :func:`compute_metrics` (``mmctrl.metrics.metrics``) and
:func:`run_simulation` (``mmctrl.simulate.simulate``). For code written when the package
attributes were the functions, calling the modules still works (``mmctrl.simulate(...)``,
``mmctrl.metrics(log)``) with a :class:`DeprecationWarning`.
"""

from __future__ import annotations

import types
import warnings
from typing import Any

from . import old_paths
from .errors import (
    DimensionError,
    MmctrlError,
    ParameterError,
    RobotDescriptionError,
    ScenarioError,
    SimulationDiverged,
    SimulationTipped,
)
from .model.dynamics import ReducedDynamics, ReducedTerms, interaction, invariant_checks
from .model.robot import Robot, load_robot
from .plants.reduced import TruePlant, UncertaintyEvent
from .signals.log import SimulationLog
from .signals.reference import ArmSinusoids, Circle, Lemniscate, Line, Reference
from .sim import metrics, simulate
from .sim.metrics import metrics as compute_metrics
from .sim.simulate import simulate as run_simulation
from .studies.experiment import RunResult, run_controller, run_scenario, write_results
from .studies.scenario import Scenario, load_scenario

__version__ = "0.1.0"


class _CallableModule(types.ModuleType):
    """A module that still answers a call to the function it used to be shadowed by."""

    _function: str

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        function = getattr(self, self._function)
        warnings.warn(
            f"calling the module {self.__name__} is deprecated: use "
            f"{self.__name__}.{self._function} (or mmctrl.{_NEW_NAMES[self.__name__]})",
            DeprecationWarning,
            stacklevel=2,
        )
        return function(*args, **kwargs)


_NEW_NAMES = {"mmctrl.sim.metrics": "compute_metrics", "mmctrl.sim.simulate": "run_simulation"}
for _module, _function in ((metrics, "metrics"), (simulate, "simulate")):
    _module.__class__ = _CallableModule
    _module._function = _function  # type: ignore[attr-defined]
del _module, _function

__all__ = [
    "ArmSinusoids",
    "Circle",
    "DimensionError",
    "Lemniscate",
    "Line",
    "MmctrlError",
    "ParameterError",
    "ReducedDynamics",
    "ReducedTerms",
    "Reference",
    "Robot",
    "RobotDescriptionError",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SimulationDiverged",
    "SimulationLog",
    "SimulationTipped",
    "TruePlant",
    "UncertaintyEvent",
    "interaction",
    "invariant_checks",
    "load_robot",
    "compute_metrics",
    "load_scenario",
    "run_controller",
    "run_scenario",
    "run_simulation",
    "write_results",
]

old_paths.install()  # the old module paths (mmctrl/old_paths.py)
