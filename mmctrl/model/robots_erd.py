"""Robots of ``example-robot-data``: where their URDF lies and how to reduce them.

The URDF files come with the ``example-robot-data`` package (under its cmeel prefix);
its Python loaders (package ``example-robot-data-loaders``) know where each robot's
files are. We only read paths from the loaders' classes: nothing is loaded here, the
model is built by :func:`mmctrl.load_robot` like any other URDF.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ExampleRobot",
    "example_robot",
    "example_robot_names",
    "wheel_axles",
    "wheeled_example_robot_names",
]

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
    urdf = (model_dir / subpath).resolve()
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


def _rpy_matrix(rpy: Any) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _floats(text: str | None, default: str) -> list[float]:
    return [float(x) for x in (text or default).split()]


def wheel_axles(urdf: Path) -> int:
    """How many axles of driving-wheel candidates a URDF has, read from its XML only.

    A candidate is a ``continuous`` joint on the base (every joint between it and the root
    link fixed or prismatic, e.g. a suspension) whose axis is horizontal in the root link's
    frame (all joints at 0); an axle is a set of two or more candidates on one common axis
    line. Cheap (no Pinocchio model): ``mmctrl list`` uses it to show the wheeled robots.

    ``urdf``: the URDF file.
    """
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    root = etree.parse(str(urdf), parser).getroot()
    joints = root.findall("joint")
    by_child = {j.find("child").get("link"): j for j in joints if j.find("child") is not None}
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def joint_pose(joint: Any) -> tuple[np.ndarray, np.ndarray]:
        parent = joint.find("parent")
        R, t = link_pose(parent.get("link") if parent is not None else "", 0)
        origin = joint.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, "0 0 0")
        rpy = _floats(origin.get("rpy") if origin is not None else None, "0 0 0")
        return R @ _rpy_matrix(rpy), R @ np.array(xyz) + t

    def link_pose(link: str, depth: int) -> tuple[np.ndarray, np.ndarray]:
        if link not in poses:
            joint = by_child.get(link)
            poses[link] = (
                (np.eye(3), np.zeros(3)) if joint is None or depth > 200 else joint_pose(joint)
            )
        return poses[link]

    def on_base(joint: Any) -> bool:
        for _ in range(200):
            parent = joint.find("parent")
            joint = by_child.get(parent.get("link") if parent is not None else "")
            if joint is None:
                return True
            if joint.get("type") not in ("fixed", "prismatic"):
                return False
        return False

    lines = []
    for joint in joints:
        if joint.get("type") != "continuous" or not on_base(joint):
            continue
        R, t = joint_pose(joint)
        axis_el = joint.find("axis")
        axis = R @ np.array(_floats(axis_el.get("xyz") if axis_el is not None else None, "1 0 0"))
        axis = axis / (np.linalg.norm(axis) or 1.0)
        if abs(axis[2]) < 1e-3:
            lines.append((axis, t))
    axles = 0
    used: set[int] = set()
    for i, (a, p) in enumerate(lines):
        if i in used:
            continue
        group = [
            k
            for k, (b, q) in enumerate(lines)
            if k > i
            and np.linalg.norm(np.cross(a, b)) < 1e-6
            and np.linalg.norm(np.cross(q - p, a)) < 1e-6
        ]
        if group:
            axles += 1
            used.update(group)
    return axles


def wheeled_example_robot_names() -> tuple[list[str], list[str]]:
    """example-robot-data robots with one axle, and those with more (four-wheel drive)."""
    one, more = [], []
    for name in example_robot_names():
        found = example_robot(name)
        if found is None:
            continue
        try:
            axles = wheel_axles(found.urdf)
        except Exception:  # an unreadable file: not listed
            continue
        if axles == 1 or (axles > 1 and "wheels" in KNOWN_DEFAULTS.get(name, {})):
            one.append(name)
        elif axles > 1:
            more.append(name)
    return one, more
