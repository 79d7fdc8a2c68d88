"""mmctrl: model-based control of wheeled (nonholonomic) mobile manipulators.

The data flow is one-way: URDF -> :func:`load_robot` -> :class:`ReducedDynamics` ->
controllers -> :class:`TruePlant` -> :func:`simulate` -> :class:`SimulationLog` ->
metrics, figures, reports and meshcat replays. matplotlib and meshcat are imported only
by the functions that plot or render.
"""

from __future__ import annotations

from .dynamics import ReducedDynamics, ReducedTerms, interaction, invariant_checks
from .errors import (
    DimensionError,
    MmctrlError,
    ParameterError,
    RobotDescriptionError,
    ScenarioError,
    SimulationDiverged,
)
from .experiment import RunResult, run_controller, run_scenario, write_results
from .log import SimulationLog
from .metrics import metrics
from .plant import TruePlant, UncertaintyEvent
from .reference import ArmSinusoids, Circle, Lemniscate, Line, Reference
from .robot import Robot, load_robot
from .scenario import Scenario, load_scenario
from .simulate import simulate

__version__ = "0.1.0"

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
    "TruePlant",
    "UncertaintyEvent",
    "interaction",
    "invariant_checks",
    "load_robot",
    "load_scenario",
    "metrics",
    "run_controller",
    "run_scenario",
    "simulate",
    "write_results",
]
