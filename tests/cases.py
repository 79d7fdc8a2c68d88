"""The paper's two simulation cases (docs/model.md section 6), built with the public API.

Fixture module for the controller tests; the scenario files will replace it. Each
function returns a :class:`Case` whose fields are (robot, plant, reference, coords0,
eta0, duration); ``uncertain=False`` gives the nominal plant (no event).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from mmctrl.controllers import TrackingController, make_controller
from mmctrl.dynamics import ReducedDynamics
from mmctrl.log import SimulationLog
from mmctrl.plant import TruePlant, UncertaintyEvent
from mmctrl.reference import ArmSinusoids, Circle, Line, Reference
from mmctrl.robot import Robot, load_robot
from mmctrl.simulate import simulate


@functools.cache
def robot(name: str) -> Robot:
    """A bundled robot, loaded once per test session (never modified)."""
    return load_robot(name, visuals=False)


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


def case_a(duration: float = 20.0, uncertain: bool = True) -> Case:
    """Case A: dual-arm robot on the circle, large initial error, changes at 0.5 s."""
    rob = robot("dual-arm")
    n_arm = len(rob.arm_joints)  # eta order: left arm then right arm, (sin t, cos t) each
    arms = ArmSinusoids(
        offset=np.zeros(n_arm),
        amplitude=np.ones(n_arm),
        frequency=np.ones(n_arm),
        phase=np.tile([0.0, math.pi / 2], n_arm // 2),
    )
    reference = Reference(Circle(center=(2.0, 2.0), radius=2.0, speed=2.0), arms)
    coords0 = rob.coordinates((-5.5, -4.5, math.radians(20.0)), {j: -1.0 for j in rob.arm_joints})
    events = []
    if uncertain:
        events.append(
            UncertaintyEvent(
                time=0.5,
                link_mass={"base_link": 50.0, "right_arm_link2": 20.0, "left_arm_link2": 20.0},
                link_inertia={"base_link": 15.0, "right_arm_link2": 10.0, "left_arm_link2": 10.0},
                friction=[4.0] * rob.n,
                disturbance=[-5.0, 10.0, 10.0, 10.0, 10.0, 10.0],
            )
        )
    return Case(rob, TruePlant(rob, events), reference, coords0, np.zeros(rob.n), duration)


def case_b(duration: float = 10.0, uncertain: bool = True) -> Case:
    """Case B: base only on the 45 deg line, small initial error, changes at 1 s."""
    rob = robot("diff-drive-base")
    reference = Reference(
        Line(start=(1.0, 2.0), heading=math.radians(45.0), speed=0.5), ArmSinusoids.zeros(0)
    )
    coords0 = rob.coordinates((2.0, 1.0, math.radians(26.56)))
    events = []
    if uncertain:
        events.append(
            UncertaintyEvent(
                time=1.0,
                link_mass={"base_link": 30.0},
                link_inertia={"base_link": 30.0},
                friction=[10.0, 20.0],
                disturbance=[-25.0, 50.0],
            )
        )
    return Case(rob, TruePlant(rob, events), reference, coords0, np.zeros(rob.n), duration)


__all__ = ["Case", "case_a", "case_b", "robot"]
