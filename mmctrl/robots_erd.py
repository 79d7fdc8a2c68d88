"""Robots of ``example-robot-data``: where their URDF lies and how to reduce them.

The URDF files come with the ``example-robot-data`` package (under its cmeel prefix);
its Python loaders (package ``example-robot-data-loaders``) know where each robot's
files are. We only read paths from the loaders' classes: nothing is loaded here, the
model is built by :func:`mmctrl.load_robot` like any other URDF.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

__all__ = ["ExampleRobot", "example_robot", "example_robot_names"]

#: Defaults that make ``load_robot(name)`` work without flags: joints to lock
#: (name -> value, matched as regular expressions), wheels, arms.
KNOWN_DEFAULTS: dict[str, dict[str, Any]] = {
    "tiago_dual": {
        "lock_patterns": [
            r"caster_.*",
            r"suspension_.*",
            r"hand_.*",
            r"head_.*",
        ],
        "wheels": ("wheel_right_joint", "wheel_left_joint"),
        "arms": {
            "torso": ("torso_lift_joint",),
            "left": tuple(f"arm_left_{i}_joint" for i in range(1, 8)),
            "right": tuple(f"arm_right_{i}_joint" for i in range(1, 8)),
        },
    },
    "tiago": {
        "lock_patterns": [r"caster_.*", r"suspension_.*", r"hand_.*", r"head_.*", r"gripper_.*"],
        "wheels": ("wheel_right_joint", "wheel_left_joint"),
        "arms": {
            "torso": ("torso_lift_joint",),
            "arm": tuple(f"arm_{i}_joint" for i in range(1, 8)),
        },
    },
    "tiago_no_hand": {
        "lock_patterns": [r"caster_.*", r"suspension_.*", r"head_.*"],
        "wheels": ("wheel_right_joint", "wheel_left_joint"),
        "arms": {
            "torso": ("torso_lift_joint",),
            "arm": tuple(f"arm_{i}_joint" for i in range(1, 8)),
        },
    },
}


@dataclasses.dataclass(frozen=True)
class ExampleRobot:
    name: str
    urdf: Path
    package_dirs: tuple[str, ...]
    joint_names: tuple[str, ...]  # the movable joints

    def defaults(self) -> dict[str, Any]:
        import re

        known = KNOWN_DEFAULTS.get(self.name, {})
        lock = {
            j: 0.0
            for j in self.joint_names
            if any(re.fullmatch(p, j) for p in known.get("lock_patterns", ()))
        }
        out: dict[str, Any] = {
            "lock": lock,
            "package_dirs": self.package_dirs,
            "repair_inertia": True,  # several ship indefinite or point-mass inertias
        }
        for key in ("wheels", "arms"):
            if key in known:
                out[key] = known[key]
        return out


def _loaders() -> dict[str, Any]:
    try:
        from example_robot_data.robots_loader import ROBOTS
    except ImportError:  # the loaders package is optional at import time
        return {}
    return dict(ROBOTS)


def example_robot_names() -> list[str]:
    return sorted(_loaders())


def example_robot(name: str) -> ExampleRobot | None:
    """Locate an example-robot-data robot's URDF, or None if the name is unknown."""
    loader_cls = _loaders().get(name)
    if loader_cls is None:
        return None
    from example_robot_data.robots_loader import getModelPath

    if not getattr(loader_cls, "urdf_filename", ""):
        return None  # described by another format (e.g. SDF): not loadable as a URDF
    subpath = Path(loader_cls.path) / loader_cls.urdf_subpath / loader_cls.urdf_filename
    model_dir = Path(getModelPath(str(subpath)))
    urdf = model_dir / subpath
    if not urdf.is_file():
        return None
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    joints = tuple(
        j.get("name", "")
        for j in etree.parse(str(urdf), parser).getroot().iter("joint")
        if j.get("type") not in ("fixed", None)
    )
    return ExampleRobot(
        name=name,
        urdf=urdf,
        package_dirs=(str(model_dir.parent.parent), str(model_dir.parent), str(model_dir)),
        joint_names=joints,
    )
