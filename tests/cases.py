"""The paper's two simulation cases (docs/model.md section 6), built from the shipped
scenario files (``mmctrl/scenarios/case-a.toml``, ``case-b.toml``): one source for the
cases, so the controller tests run exactly what the scenarios and reports run.

Each function returns a :class:`Case` whose fields are (robot, plant, reference, coords0,
eta0, duration); ``duration`` defaults to the scenario's, ``uncertain=False`` gives the
nominal plant (no event).

:func:`shipped_runs` is the shipped scenarios' full runs, each made once per test session:
the pinned metrics, README's tables, the paper's claims and the full-horizon path checks
read the same runs rather than each running them again.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from mmctrl.controllers import CONTROLLERS, TrackingController, make_controller
from mmctrl.kernels.family import PURE_PYTHON_ENV
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.plants.reduced import TruePlant
from mmctrl.signals.log import SimulationLog
from mmctrl.signals.reference import Reference
from mmctrl.sim.simulate import simulate
from mmctrl.studies import assembly
from mmctrl.studies.assembly import Built
from mmctrl.studies.experiment import RunResult, run_controller
from mmctrl.studies.scenario import Scenario, load_scenario


@functools.cache
def built(scenario: str) -> Built:
    """A shipped scenario's robot, reference, initial state and events, built once per test
    session (never modified)."""
    return assembly.build(load_scenario(scenario))


#: ``(dotted key, value)`` pairs applied to a shipped scenario in order (``with_value``)
Overrides = tuple[tuple[str, Any], ...]


@functools.cache
def _shipped(scenario: str, overrides: Overrides) -> tuple[Scenario, Built]:
    sc = load_scenario(scenario)
    for key, value in overrides:
        sc = sc.with_value(key, value)
    return sc, assembly.build(sc)


@functools.cache
def _shipped_run(scenario: str, overrides: Overrides, name: str) -> RunResult:
    if os.environ.get(PURE_PYTHON_ENV):  # the runs shared are those of the default path
        raise RuntimeError(f"shipped_runs under {PURE_PYTHON_ENV}: run it without")
    sc, built_ = _shipped(scenario, overrides)
    return run_controller(sc, name, built=built_)


def shipped_runs(
    scenario: str, names: Sequence[str] | None = None, overrides: Overrides = ()
) -> dict[str, RunResult]:
    """``run_scenario(load_scenario(scenario), names)`` (every controller of the file by
    default) with ``overrides`` applied first: each controller's run is made once per test
    session (on the default path, compiled when numba imports: never under
    ``MMCTRL_PURE_PYTHON``) and handed out as a deep copy, so a test that changes what it
    got changes nobody else's. As in ``run_scenario`` the controllers share one build."""
    sc, _ = _shipped(scenario, overrides)
    chosen = list(names) if names else sc.controller_names
    return {name: copy.deepcopy(_shipped_run(scenario, overrides, name)) for name in chosen}


def every_controller(scenario: Scenario) -> Scenario:
    """``scenario`` with every registered controller (defaults where the file has none)."""
    for name in CONTROLLERS:
        if name not in scenario.controller_names:
            scenario = scenario.with_value(f"controllers.{name}", {})
    return scenario


def run_built(
    scenario: Scenario, built_: Built, plant: Any, controller: Any, **kwargs: Any
) -> SimulationLog:
    """``controller`` against ``plant`` from ``built_``'s start, over ``scenario``'s horizon
    and period; ``kwargs`` go to :func:`simulate` (``coords0`` replaces the start)."""
    coords0 = kwargs.pop("coords0", None)
    return simulate(
        plant,
        controller,
        built_.reference,
        built_.coords0 if coords0 is None else coords0,
        built_.eta0,
        duration=scenario.duration,
        dt=scenario.dt,
        **kwargs,
    )


@dataclasses.dataclass(frozen=True)
class Case:
    robot: Robot
    plant: TruePlant
    reference: Reference
    coords0: np.ndarray
    eta0: np.ndarray
    duration: float

    @property
    def nominal(self) -> ReducedDynamics:
        return ReducedDynamics(self.robot)

    def controller(self, name: str, **params: Any) -> Any:
        """A controller by name (typed ``Any`` so tests can read its internal states)."""
        return make_controller(name, self.nominal, **params)

    def run(
        self, controller: str | TrackingController, *, dt: float = 1e-3, **params: Any
    ) -> SimulationLog:
        ctrl = self.controller(controller, **params) if isinstance(controller, str) else controller
        return simulate(
            self.plant, ctrl, self.reference, self.coords0, self.eta0, duration=self.duration, dt=dt
        )


def case(scenario: str, duration: float | None = None, uncertain: bool = True) -> Case:
    """The shipped ``scenario`` as a :class:`Case` (its horizon unless ``duration``)."""
    b = built(scenario)
    events = list(b.events) if uncertain else []
    horizon = load_scenario(scenario).duration if duration is None else duration
    ranges = load_scenario(scenario).joint_ranges  # case-a and case-b: "none"
    plant = TruePlant(b.robot, events, joint_ranges=ranges)
    return Case(b.robot, plant, b.reference, b.coords0, b.eta0, horizon)


def case_a(duration: float | None = None, uncertain: bool = True) -> Case:
    """Case A: dual-arm robot on the circle, large initial error, changes at 0.5 s."""
    return case("case-a", duration, uncertain)


def case_b(duration: float | None = None, uncertain: bool = True) -> Case:
    """Case B: base only on the 45 deg line, small initial error, changes at 1 s."""
    return case("case-b", duration, uncertain)


__all__ = [
    "Case",
    "Overrides",
    "built",
    "case",
    "case_a",
    "case_b",
    "every_controller",
    "run_built",
    "shipped_runs",
]
