"""End-effector references: what a frame of the robot should do in Cartesian space.

This module holds the contract between the end-effector references (built from a
scenario's ``[reference.ee.NAME]`` tables) and their consumers (the ``qp`` controller, the
IK layer that turns them into joint references for the joint-space controllers, the
metrics, figures and replays). A reference is a function of time alone: a path given
``relative_to = "base"`` moves with the platform's *reference* cart (known before the run),
never with the measured base, so it can be evaluated (and tabulated) before a run starts.

Units: m, rad, s; every vector in the world frame.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

__all__ = ["EETarget", "EETask"]


@dataclasses.dataclass(frozen=True)
class EETarget:
    """One end-effector reference at one instant, in the world frame.

    ``rotation`` is ``None`` when the task's orientation is free (position only);
    ``angular_velocity`` and ``angular_acceleration`` are then zeros and unused.
    """

    position: np.ndarray  # (3,) [m]
    velocity: np.ndarray  # (3,) [m/s]
    acceleration: np.ndarray  # (3,) [m/s^2]
    rotation: np.ndarray | None  # (3, 3) world-from-frame rotation, or None (free)
    angular_velocity: np.ndarray  # (3,) [rad/s]
    angular_acceleration: np.ndarray  # (3,) [rad/s^2]


class EETask(Protocol):
    """An end-effector task: a frame of the robot and its reference.

    ``name``: the scenario's task name (``[reference.ee.NAME]``). ``frame``: a frame of the
    robot's Pinocchio model. ``joints``: the names of the joints the task may move (the
    frame's chain minus joints that have a joint reference of their own). ``settle`` [s]:
    the time before the task's errors count in the metrics.
    """

    name: str
    frame: str
    joints: tuple[str, ...]
    settle: float

    def target(self, t: float) -> EETarget:
        """The reference at time ``t`` [s]."""
        ...

    def positions(self, t: np.ndarray) -> np.ndarray:
        """The reference positions at the times ``t`` (shape (k,)): shape (k, 3)."""
        ...
