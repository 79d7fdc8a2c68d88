"""Load a wheeled mobile manipulator from its URDF into Pinocchio.

Conventions (fixed; everything downstream relies on them). SI units throughout.

* Frames: x forward, y left, z up. ``P0`` is the midpoint of the driving-wheel axle,
  projected on the ground. The model's first joint is a Pinocchio planar joint
  (``JointModelPlanar``: ``q = (x, y, cos th, sin th)``, body-frame velocity
  ``(v_x, v_y, omega)``) whose frame *is* P0 on the ground: the URDF root link is
  re-expressed in that frame, so a configuration's ``(x, y, th)`` is the pose of P0.
* Coordinates: ``coords`` is a plain vector of size ``nv``: ``(x, y, th)`` of P0, then one
  angle or displacement per remaining joint in Pinocchio's model order (wheel angles
  included). :meth:`Robot.configuration` turns it into a Pinocchio ``q`` whose cos/sin
  pairs are exactly unit norm.
* Reduced velocity ``eta = (v, omega, arm joint rates in model order)``; input
  ``tau = (tau_right_wheel, tau_left_wheel, arm joint torques in the same order)``, each
  the torque on that URDF joint about its own axis.

Pinocchio does all dynamics; this module only reads the geometry that the constraint
projection needs (wheel radius, half-track, axis directions) and groups the arm joints.

Passive joints. Every joint that is neither a driving wheel nor locked gets an input in
``tau``, and no controller can drive a joint that has no actuator, so:

* passive casters (:func:`find_casters`: a vertical swivel and a caster wheel on the base)
  are locked at 0 by default; ``auto_lock_casters=False`` (``--no-auto-lock-casters``,
  ``[robot] auto_lock_casters = false``) or naming a caster joint in ``lock``, ``arms``
  or ``wheels`` overrides that;
* ``lock`` takes exact names and glob patterns (``caster_*``);
* joints the automatic arm grouping would add beyond the arm chains
  (:func:`extra_arm_joints`: spare wheels, mimic joints, fingers) are listed in a
  :class:`~mmctrl.errors.RobotWarning`; naming the arms locks them instead;
* a base with two or more coaxial wheel pairs (four-wheel, skid-steer drive) is refused:
  the model has one differential pair on a common axle. Choosing one pair with ``wheels``
  and locking the other loads it as an approximation (the locked pair's ground contact is
  ignored, as the casters' is).
"""

from __future__ import annotations

import dataclasses
import difflib
import fnmatch
import functools
import os
import re
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .. import limits
from .._ranges import one_line
from ..errors import RobotDescriptionError, RobotWarning, did_you_mean
from .resources import (
    MESH_LIMIT_HINT,
    AssetRoots,
    asset_roots,
    confined_geometry,
    confined_resolver,
    loader_reason,
    resolve_mesh,
)
from .urdf_check import check_urdf

__all__ = [
    "BUNDLED_ROBOTS",
    "Robot",
    "Wheel",
    "bundled_urdf",
    "extra_arm_joints",
    "find_casters",
    "load_robot",
    "inertia_repair_lines",
    "joint_units",
    "limit_lines",
    "inertia_repair_records",
    "load_robot_spec",
]

#: Bundled robots: name -> (file in ``urdf/``, arms in chain order).
BUNDLED_ROBOTS: dict[str, tuple[str, dict[str, tuple[str, ...]]]] = {
    "dual-arm": (
        "dual_arm_mobile_manipulator.urdf",
        {
            "right": ("right_arm_joint1", "right_arm_joint2"),
            "left": ("left_arm_joint1", "left_arm_joint2"),
        },
    ),
    "diff-drive-base": ("differential_drive_base.urdf", {}),
}

_AXIS_TOL = 1e-6  # [-] tolerance on unit-axis alignment
_POS_TOL = 1e-6  # [m] tolerance on coaxiality of the wheels


def _urdf_dirs() -> list[Path]:
    here = Path(__file__).resolve().parents[1]
    return [
        here.parent / "urdf",  # a source checkout or an editable install
        Path(sys.prefix) / "share" / "mmctrl" / "urdf",  # a regular install
    ]


def bundled_urdf(name: str) -> Path:
    """Path of a bundled robot's URDF (``dual-arm``, ``diff-drive-base``).

    ``name``: the bundled robot's name.
    """
    if name not in BUNDLED_ROBOTS:
        raise RobotDescriptionError(
            f"unknown bundled robot {name!r}; bundled robots: {', '.join(BUNDLED_ROBOTS)}"
        )
    filename = BUNDLED_ROBOTS[name][0]
    for folder in _urdf_dirs():
        if (folder / filename).is_file():
            return folder / filename
    raise RobotDescriptionError(
        f"bundled robot {name!r}: {filename} not found in {', '.join(map(str, _urdf_dirs()))}"
    )


@dataclasses.dataclass(frozen=True)
class Wheel:
    """A driving wheel: a continuous joint on the base.

    ``axis_sign`` is +1 when the joint axis points along +y of the base (to the left),
    -1 when it points along -y; the rolling constraint is
    ``r * axis_sign * thetadot = v_x - y_offset * omega``.
    """

    joint: str
    joint_id: int
    v_index: int
    axis_sign: float
    y_offset: float  # [m] lateral position relative to P0 (right wheel < 0)


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A mobile manipulator ready for the constraint projection.

    Build it with :func:`load_robot`. ``model`` is the nominal Pinocchio model; never
    modify it in place (the true plant works on its own copy).
    """

    name: str
    source: Path | None
    model: pin.Model
    visual_model: pin.GeometryModel | None
    right_wheel: Wheel
    left_wheel: Wheel
    radius: float  # [m] wheel radius r
    half_track: float  # [m] half the axle width b
    arms: dict[str, tuple[str, ...]]  # arm name -> joint names in chain order
    arm_joints: tuple[str, ...]  # every arm joint, in eta (model) order
    arm_v_indices: tuple[int, ...]  # their velocity indices in the Pinocchio model
    locked: dict[str, float]  # joints locked at a value when the model was built
    package_dirs: tuple[str, ...] = ()
    #: link name -> (mass [kg], mass centre [m] in the link frame) as the URDF gives them
    link_inertials: dict[str, tuple[float, np.ndarray]] = dataclasses.field(default_factory=dict)
    #: invalid URDF inertias replaced by the nearest valid ones (``repair_inertia``)
    inertia_repairs: tuple[Any, ...] = ()
    #: passive casters detected and locked (see :func:`find_casters`): each (swivel, wheel)
    casters: tuple[tuple[str, ...], ...] = ()
    #: joints that became arm joints although no detected arm chain holds them
    #: (see :func:`extra_arm_joints`); a warning lists them when the model is built
    extra_joints: tuple[str, ...] = ()
    #: the warnings issued while loading (one line each)
    notes: tuple[str, ...] = ()
    #: joint name -> (effort, velocity) of its URDF ``<limit>`` as written (None: no
    #: ``<limit>``); :func:`mmctrl.plants.actuators.actuator_limits` reads the actuated ones
    urdf_limits: dict[str, tuple[float | None, float | None]] = dataclasses.field(
        default_factory=dict
    )
    #: where the wheel radius came from (the wheels' primitives, their meshes, given)
    radius_from: str = ""
    #: ``<mimic>`` joint -> the joint it follows: locked (the model has no coupled joints)
    mimics: dict[str, str] = dataclasses.field(default_factory=dict)

    # ------------------------------------------------------------------ sizes
    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def n(self) -> int:
        """Reduced dimension: 2 base velocities plus one per arm joint."""
        return 2 + len(self.arm_joints)

    @property
    def eta_names(self) -> tuple[str, ...]:
        return ("v", "omega", *self.arm_joints)

    @property
    def tau_names(self) -> tuple[str, ...]:
        return (self.right_wheel.joint, self.left_wheel.joint, *self.arm_joints)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        names = ["x", "y", "theta"]
        for j in range(2, self.model.njoints):
            names.append(self.model.names[j])
        return tuple(names)

    def subsystems(self) -> dict[str, np.ndarray]:
        """Indices into eta of each subsystem: ``base`` then each arm (paper eqs. 4-7)."""
        out: dict[str, np.ndarray] = {"base": np.array([0, 1])}
        position = {name: 2 + i for i, name in enumerate(self.arm_joints)}
        for arm, joints in self.arms.items():
            out[arm] = np.array([position[j] for j in joints])
        return out

    def arm_coordinate_indices(self) -> np.ndarray:
        """Indices into ``coords`` of the arm joints, in eta order."""
        return np.asarray(self.arm_v_indices, dtype=int)

    # ----------------------------------------------------------- coordinates
    def neutral_coordinates(self) -> np.ndarray:
        return np.zeros(self.nv)

    def coordinates(
        self,
        pose: Sequence[float] = (0.0, 0.0, 0.0),
        joints: Mapping[str, float] | None = None,
    ) -> np.ndarray:
        """Coordinates from a P0 pose ``(x, y, th)`` [m, m, rad] and named joint values."""
        coords = self.neutral_coordinates()
        coords[:3] = np.asarray(pose, dtype=float)
        for name, value in (joints or {}).items():
            coords[self.joint_coordinate_index(name)] = float(value)
        return coords

    def joint_ranges(self) -> dict[str, tuple[int, float, float]]:
        """``{joint: (coords index, lower, upper)}`` of every arm joint with a finite URDF
        range (one-coordinate joints; continuous joints have none) [rad or m]."""
        model = self.model
        out: dict[str, tuple[int, float, float]] = {}
        for name in self.arm_joints:
            j = model.joints[model.getJointId(name)]
            if j.nq != 1:
                continue
            lower = float(model.lowerPositionLimit[j.idx_q])
            upper = float(model.upperPositionLimit[j.idx_q])
            if np.isfinite(lower) and np.isfinite(upper) and lower <= upper:
                out[name] = (int(j.idx_v), lower, upper)
        return out

    def joint_coordinate_index(self, name: str) -> int:
        if not self.model.existJointName(name) or name == "root_joint":
            names = [self.model.names[j] for j in range(2, self.model.njoints)]
            locked = " (it is locked)" if name in self.locked else ""
            raise RobotDescriptionError(
                f"{self.name}: no joint {name!r} in the model{locked}; joints: "
                f"{name_list(names)}{did_you_mean(name, names)}"
            )
        return int(self.model.joints[self.model.getJointId(name)].idx_v)

    def configuration(self, coords: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio configuration ``q`` (size nq) of ``coords`` (size nv).

        A new array, or ``out`` (float64, size nq) filled and returned when given.
        """
        nq, lin_q, lin_v, angles, cos, sin = self._config_layout
        q = np.empty(nq) if out is None else out
        q[lin_q] = coords[lin_v]  # x, y and the one-coordinate joints
        for iq, iv in angles:  # theta and the continuous joints: exact (cos, sin) pairs
            angle = float(coords[iv])
            q[iq] = cos(angle)
            q[iq + 1] = sin(angle)
        return q

    @property
    def _config_layout(self) -> tuple[Any, ...]:
        """``(nq, q and coords indices of the plain entries, (iq, iv) of the angles, cos, sin)``.

        Built once; :meth:`configuration` then makes no index array per call (``math``'s
        scalar cos/sin are faster than numpy's on a few angles and agree with them).
        """
        cached = self.__dict__.get("_config_cache")
        if cached is None:
            from math import cos, sin

            iq_c, iv_c, iq_l, iv_l = self.joint_index_pairs
            lin_q = np.concatenate([[0, 1], iq_l]).astype(np.intp)
            lin_v = np.concatenate([[0, 1], iv_l]).astype(np.intp)
            angles = ((2, 2), *((int(a), int(b)) for a, b in zip(iq_c, iv_c)))
            cached = (self.nq, lin_q, lin_v, angles, cos, sin)
            object.__setattr__(self, "_config_cache", cached)
        return cached  # type: ignore[no-any-return]

    @property
    def joint_index_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(idx_q, idx_v)`` of the non-root joints with a (cos, sin) pair, then of those
        with a plain coordinate: ``(iq_continuous, iv_continuous, iq_linear, iv_linear)``."""
        cached = self.__dict__.get("_layout_cache")
        if cached is None:
            iq_c, iv_c, iq_l, iv_l = [], [], [], []
            for j in range(2, self.model.njoints):
                joint = self.model.joints[j]
                if joint.nq == 2:
                    iq_c.append(joint.idx_q)
                    iv_c.append(joint.idx_v)
                else:
                    iq_l.append(joint.idx_q)
                    iv_l.append(joint.idx_v)
            cached = tuple(np.array(a, dtype=int) for a in (iq_c, iv_c, iq_l, iv_l))
            object.__setattr__(self, "_layout_cache", cached)
        return cached  # type: ignore[no-any-return]

    def asset_folders(self) -> tuple[Path, ...] | None:
        """The real folders this robot's meshes and textures may come from, or ``None``.

        Its URDF's folder, the package folders it was loaded with and ``ROS_PACKAGE_PATH``
        (:func:`mmctrl.model.resources.asset_roots`); every viewer passes them so that a COLLADA
        texture is confined by the same rule as the meshes. ``None`` for a robot built
        without a URDF file.
        """
        if self.source is None:
            return None
        return asset_roots(self.source, self.package_dirs).folders

    def describe(self) -> str:
        arms = "; ".join(f"{a}: {', '.join(j)}" for a, j in self.arms.items()) or "none"
        return (
            f"{self.name}: nq={self.nq} nv={self.nv} reduced_dim={self.n}, "
            f"wheels {self.right_wheel.joint} (right) / {self.left_wheel.joint} (left), "
            f"r={self.radius:g} m, b={self.half_track:g} m, arms {arms}"
        )


# ---------------------------------------------------------------------------- loading


def _resolve_source(
    source: str | os.PathLike[str],
) -> tuple[Path, str | None, dict[str, Any]]:
    """URDF path, robot name and defaults (arms, lock, package dirs) of a source.

    The name is the bundled or example-robot-data name; ``None`` for a URDF file, whose
    robot is named after its ``<robot name="...">``.
    """
    text = os.fspath(source)
    if text in BUNDLED_ROBOTS:
        return bundled_urdf(text), text, {"arms": BUNDLED_ROBOTS[text][1]}
    path = Path(text)
    if path.suffix.lower() in (".urdf", ".xml") or path.exists() or os.sep in text:
        return path, None, {}
    from .robots_erd import example_robot, example_robot_names

    found = example_robot(text)
    if found is None:
        hint = did_you_mean(text, [*BUNDLED_ROBOTS, *example_robot_names()])
        raise RobotDescriptionError(
            f"{text!r} is neither a URDF file, a bundled robot ({', '.join(BUNDLED_ROBOTS)}) "
            f"nor an example-robot-data robot (mmctrl list shows them){hint}"
        )
    return found.urdf, text, found.defaults()


def load_robot(
    source: str | os.PathLike[str],
    *,
    wheels: Sequence[str] | None = None,
    arms: Mapping[str, Sequence[str]] | None = None,
    lock: Mapping[str, float] | None = None,
    radius: float | None = None,
    half_track: float | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    visuals: bool = True,
    repair_inertia: bool | None = None,
    auto_lock_casters: bool = True,
    max_joints: int | None = None,
    max_depth: int | None = None,
    max_geometries: int | None = None,
    max_mesh_bytes: int | None = None,
) -> Robot:
    """Load a mobile manipulator.

    Parameters
    ----------
    source:
        a URDF path, a bundled name (``dual-arm``, ``diff-drive-base``) or an
        example-robot-data robot name (``tiago_dual``). A URDF file's robot is named after
        its ``<robot name="...">``; the others keep the name they were loaded by.
    wheels:
        ``(right, left)`` driving-wheel joint names; detected when omitted (the one coaxial
        pair of ``continuous`` joints on the base whose links carry cylinders or spheres).
        Two or more such pairs (four-wheel, skid-steer drive) are refused: the model has
        one differential pair on a common axle. Name one pair and lock the other to load
        such a robot as an approximation.
    arms:
        arm name -> joint names in chain order; the remaining actuated chains, grouped by
        branch, when omitted. Chains that do not look like arms (see
        :func:`extra_arm_joints`) still become arms then, with a :class:`RobotWarning`
        listing them. When ``arms`` is given, such joints left out of every arm are locked
        at 0 (clipped into their limits), with a warning; any other joint left out is an
        error.
    lock:
        joint name or glob pattern (:mod:`fnmatch`: ``caster_*``, ``hand_?_joint``) ->
        value [rad or m]: joints frozen when the model is built (casters, suspension,
        fingers); their mass stays on the parent link. A pattern must match at least one
        joint; an exact name wins over a pattern that also matches it.
    radius, half_track:
        override the wheel radius r and half-track b read from the URDF geometry [m].
    repair_inertia:
        replace physically invalid link inertias (not positive semi-definite, or breaking
        the triangle inequality) by the nearest valid ones instead of refusing the file;
        the repairs are listed in ``robot.inertia_repairs``. Off for URDF files, on for
        example-robot-data robots (some of which ship such inertias), unless given.
    auto_lock_casters:
        lock the passive casters found by :func:`find_casters` at 0 (the default). A caster
        any of whose joints is named in ``wheels``, ``arms`` or ``lock`` is left to that
        choice; ``False`` leaves every caster to the caller (unlocked casters become arm
        joints, which no controller can drive: lock them yourself).
    max_joints, max_depth, max_geometries:
        the largest number of URDF joints that move, kinematic-tree depth and ``<visual>``
        plus ``<collision>`` elements accepted (defaults :data:`mmctrl.limits.MAX_JOINTS`,
        200, :data:`mmctrl.limits.MAX_DEPTH`, 256, :data:`mmctrl.limits.MAX_GEOMETRIES`,
        1,000), checked before Pinocchio reads the file.
    max_mesh_bytes:
        the largest total size of the mesh files opened (default
        :data:`mmctrl.limits.MAX_MESH_BYTES`, 32 MB), checked before any is read. Only
        visual meshes (with ``visuals``) and a wheel's meshes, when its radius is read from
        them, are opened: collision meshes are never loaded (nothing here uses them; the
        wheel and caster shapes are primitives).
    package_dirs:
        folders searched for ``package://`` meshes; with the URDF's own folder tree and
        ``ROS_PACKAGE_PATH``, the only folders meshes are read from (:mod:`mmctrl.model.resources`).
    visuals:
        load the visual meshes (for drawing); without, none is opened and ``visual_model`` is
        None (primitives still count for the wheel radius, so the model is the same).
    """
    path, name, defaults = _resolve_source(source)
    if repair_inertia is None:
        repair_inertia = bool(defaults.get("repair_inertia", False))
    summary = check_urdf(
        path,
        repair_inertia=repair_inertia,
        max_joints=max_joints,
        max_depth=max_depth,
        max_geometries=max_geometries,
    )
    mesh_budget = _mesh_budget(max_mesh_bytes)
    name = name or summary.name or path.stem
    inertials = _link_inertials(path)
    mimics, transmitted = _urdf_actuation(path)
    dirs = [os.fspath(d) for d in (*package_dirs, *defaults.get("package_dirs", ()))]

    full = _build_model(path)
    _apply_inertia_repairs(full, summary.inertia_repairs, inertials)
    roots = asset_roots(path, dirs, mesh_budget)
    # visual meshes are opened only when something draws, collision meshes never (the
    # primitives always stay: wheels and casters are found from cylinders and spheres)
    geometries = [
        _build_geometry(full, roots, pin.GeometryType.COLLISION, meshes=False),
        _build_geometry(full, roots, pin.GeometryType.VISUAL, meshes=visuals),
    ]
    full_geometries = list(geometries)  # every reduce() starts from the full model's
    movable = [full.names[j] for j in range(2, full.njoints)]
    lock_values = _expand_locks(path, movable, dict(defaults.get("lock", {})))
    user_lock = _expand_locks(path, movable, dict(lock or {}))
    lock_values.update(user_lock)

    named = set(user_lock) | set(wheels or ())
    named |= {j for joints in (arms or {}).values() for j in joints}
    casters: tuple[tuple[str, ...], ...] = ()
    if auto_lock_casters:
        casters = tuple(
            c for c in find_casters(full, geometries, transmitted) if not set(c) & named
        )
        for chain in casters:
            for joint in chain:
                lock_values.setdefault(joint, 0.0)
    notes: list[str] = []
    # a <mimic> joint follows its leader: no input of its own, and the model has no coupled
    # joints, so it is locked (a named arm joint is refused; --lock sets its value)
    locked_mimics = {j: leader for j, leader in mimics.items() if j not in user_lock}
    in_arms = sorted({j for js in (arms or {}).values() for j in js} & set(locked_mimics))
    if in_arms:
        raise RobotDescriptionError(
            f"{path}: joint {in_arms[0]!r} is a <mimic> joint (it follows "
            f"{locked_mimics[in_arms[0]]!r}): it cannot be an arm joint; leave it out (it is "
            "locked) or lock it at a value of your own (--lock or [robot.lock])"
        )
    mimic_lock = {j: _zero_in_limits(full, j) for j in locked_mimics if j not in lock_values}
    if locked_mimics:
        pairs = ", ".join(f"{j} (follows {leader})" for j, leader in locked_mimics.items())
        notes.append(
            f"{name}: locked {_count(list(locked_mimics), '<mimic> joint', '<mimic> joints')} at "
            f"0 (clipped into its limits): {pairs}; the model has no coupled joints, so a "
            "joint that follows another is held rather than driven (--lock NAME=VALUE "
            "sets the value)"
        )
    explicit_arms = arms is not None
    if arms is None and defaults.get("arms"):
        # default arm groups, minus the joints locked
        arms = {
            arm: tuple(j for j in joints if j not in lock_values)
            for arm, joints in defaults["arms"].items()
        }
        arms = {arm: joints for arm, joints in arms.items() if joints}
    if wheels is None:
        wheels = defaults.get("wheels")

    def reduce(values: Mapping[str, float]) -> tuple[Any, ...]:
        model, geoms = _lock_joints(path, full, full_geometries, values)
        _check_joint_types(path, model)
        found = _find_wheels(
            path,
            model,
            geoms,
            wheels,
            radius,
            functools.cache(lambda joint: _mesh_wheel(path, summary, joint, roots)),
        )
        return model, geoms, found

    if radius is not None:
        radius = _positive(path, "radius", radius)
    model, geometries, (right, left, r, b, p0, radius_from) = reduce(lock_values)
    driving = {right.joint, left.joint}
    extras = extra_arm_joints(model, geometries, driving, set(mimics))
    if locked_mimics:  # locked after the search: a finger whose twin mimics it is a hand's
        lock_values.update(mimic_lock)
        model, geometries, (right, left, r, b, p0, radius_from) = reduce(lock_values)
        extras = [j for j in extras if j not in mimic_lock]
    if arms is not None:
        listed = {j for joints in arms.values() for j in joints}
        left_out = [j for j in extras if j not in listed]
        if left_out:
            for joint in left_out:
                lock_values[joint] = _zero_in_limits(full, joint)
            model, geometries, (right, left, r, b, p0, radius_from) = reduce(lock_values)
            which = "named" if explicit_arms else "default"
            notes.append(
                f"{name}: locked {_count(left_out, 'joint', 'joints')} outside the {which} arms "
                f"({name_list(left_out)}): they are not on a detected arm chain"
            )
        extras = []
    elif extras:
        covers = {j: leader for j, leader in _covers(model).items() if j in extras}
        others = [j for j in extras if j not in covers]
        for joint, leader in covers.items():
            notes.append(
                f"{name}: {joint} looks like a cover that follows {leader} (a prismatic joint "
                "moving nothing, on or beside it and along the same axis, with no "
                f"<mimic>) but becomes an actuated arm joint; lock it (--lock {joint}=0 or "
                "[robot.lock]) or name the arms (--arm NAME=J1,J2,... or [robot.arms]), which "
                "locks it"
            )
        if others:
            notes.append(
                f"{name}: "
                f"{_count(others, 'joint becomes an arm joint', 'joints become arm joints')}"
                f" although no detected arm chain holds them: {name_list(others)}; lock them "
                "(--lock 'PATTERN=0' or [robot.lock]) or name the arms "
                "(--arm NAME=J1,J2,... or [robot.arms]), which locks the rest"
            )
    if half_track is not None:
        b = _positive(path, "half_track", half_track)
        right = dataclasses.replace(right, y_offset=-b)
        left = dataclasses.replace(left, y_offset=b)
    ground = p0 - np.array([0.0, 0.0, r])
    _move_root(model, geometries, ground)
    visual = geometries[1] if visuals else None

    arm_groups = _group_arms(path, model, {right.joint, left.joint}, arms, set(extras))
    arm_ids = sorted(
        (model.getJointId(j) for joints in arm_groups.values() for j in joints),
        key=lambda jid: model.joints[jid].idx_v,
    )
    for note in notes:
        warnings.warn(note, RobotWarning, stacklevel=2)
    return Robot(
        name=name,
        source=path.resolve(),
        model=model,
        visual_model=visual,
        right_wheel=right,
        left_wheel=left,
        radius=float(r),
        half_track=float(b),
        arms=arm_groups,
        arm_joints=tuple(model.names[j] for j in arm_ids),
        arm_v_indices=tuple(int(model.joints[j].idx_v) for j in arm_ids),
        locked=lock_values,
        package_dirs=tuple(dirs),
        link_inertials={k: (v[0], v[1].translation.copy()) for k, v in inertials.items()},
        inertia_repairs=summary.inertia_repairs,
        casters=casters,
        extra_joints=tuple(extras),
        notes=tuple(notes),
        urdf_limits={j.name: (j.limit_effort, j.limit_velocity) for j in summary.joints},
        radius_from=radius_from,
        mimics=locked_mimics,
    )


def _count(items: Sequence[Any], one: str, many: str) -> str:
    return f"{len(items)} {one if len(items) == 1 else many}"


_GLOB = re.compile(r"[*?\[]")


def _expand_locks(path: Path, joints: Sequence[str], lock: Mapping[str, float]) -> dict[str, float]:
    """Joint name -> value from names and :mod:`fnmatch` patterns (exact names win)."""
    out: dict[str, float] = {}
    exact: dict[str, float] = {}
    for key, value in lock.items():
        if not _GLOB.search(key):
            if key not in joints:
                hint = _close_joints(key, joints)
                raise RobotDescriptionError(
                    f"{path}: cannot lock joint {key!r}: no such joint; {hint}"
                )
            exact[key] = value
            continue
        matched = [j for j in joints if fnmatch.fnmatchcase(j, key)]
        if not matched:
            raise RobotDescriptionError(
                f"{path}: lock pattern {key!r} matches no joint; {_close_joints(key, joints)}"
            )
        for joint in matched:
            out[joint] = value
    out.update(exact)
    return out


def _close_joints(name: str, joints: Sequence[str]) -> str:
    """``close joint names: a, b`` (by :mod:`difflib`) or ``joints: ...`` when none is close."""
    plain = _GLOB.sub("", name)
    close = difflib.get_close_matches(plain, list(joints), n=5, cutoff=0.5)
    prefix = plain.split("_")[0]
    if not close and prefix:
        close = [j for j in joints if j.startswith(prefix)][:5]
    if close:
        return f"close joint names: {', '.join(close)}"
    return f"joints: {name_list(joints)}"


def _zero_in_limits(model: pin.Model, joint: str) -> float:
    """0 clipped into a one-coordinate joint's position limits (continuous joints: 0)."""
    j = model.joints[model.getJointId(joint)]
    if j.nq != 1:
        return 0.0
    lower = float(model.lowerPositionLimit[j.idx_q])
    upper = float(model.upperPositionLimit[j.idx_q])
    return float(min(max(0.0, lower), upper)) if lower <= upper else 0.0


def _urdf_actuation(path: Path) -> tuple[dict[str, str], frozenset[str]]:
    """The ``<mimic>`` joints (-> the joint each follows) and the joints named in a
    ``<transmission>`` of a URDF."""
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    root = etree.parse(str(path), parser).getroot()
    mimics = {
        j.get("name", ""): j.find("mimic").get("joint", "")
        for j in root.findall("joint")
        if j.find("mimic") is not None
    }
    transmitted = frozenset(
        j.get("name", "") for t in root.findall("transmission") for j in t.findall("joint")
    )
    return mimics, transmitted


_VERTICAL = 1.0 - 1e-3  # [-] |a_z| of a vertical axis, at least
_HORIZONTAL = 1e-3  # [-] |a_z| of a horizontal axis, at most


def _world_axes(model: pin.Model) -> dict[int, np.ndarray]:
    """Unit axis of each 1-DoF revolute joint in the base frame at ``q = neutral``."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    out = {}
    for j in range(2, model.njoints):
        joint = model.joints[j]
        if joint.nv == 1 and _joint_kind(joint) in ("revolute", "continuous"):
            J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)
            out[j] = np.asarray(J[3:, joint.idx_v], dtype=float)
    return out


def find_casters(
    model: pin.Model,
    geometries: Sequence[pin.GeometryModel],
    actuated: frozenset[str] | set[str] = frozenset(),
) -> tuple[tuple[str, str], ...]:
    """The passive casters of a model built with a planar root: ``(swivel, wheel)`` pairs.

    A *caster* is a chain of exactly two joints hanging from the base (the root link and
    every link fixed to it), with no joint below it:

    1. the swivel, a ``revolute`` or ``continuous`` joint whose axis is vertical
       (``|a_z| >= 0.999`` in the base frame at the neutral configuration);
    2. the caster wheel, a ``continuous`` joint whose axis is horizontal
       (``|a_z| <= 0.001``) and whose link carries a cylinder or sphere (collision or
       visual geometry), like a driving wheel;
    3. unactuated: when the URDF has ``<transmission>`` elements (``actuated`` holds the
       joints they name), neither joint is named in one.

    A driving wheel is a single continuous joint on the base, so it is never part of a
    caster. Not detected: a caster whose wheel is a mesh only, or a fixed-direction idler
    wheel without a swivel; lock those by name or pattern. :func:`load_robot` locks the
    casters at 0 unless ``auto_lock_casters=False`` (``--no-auto-lock-casters``,
    ``[robot] auto_lock_casters = false``) or one of their joints is named in ``wheels``,
    ``arms`` or ``lock``.

    ``model`` and its ``geometries`` (collision and visual models) are searched.
    """
    axes = _world_axes(model)
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(2, model.njoints):
        children[model.parents[j]].append(j)
    found = []
    for swivel in children[1]:
        if len(children[swivel]) != 1 or swivel not in axes:
            continue
        wheel = children[swivel][0]
        if children[wheel] or wheel not in axes:
            continue
        names = (str(model.names[swivel]), str(model.names[wheel]))
        if (
            abs(axes[swivel][2]) >= _VERTICAL
            and _is_continuous(model.joints[wheel])
            and abs(axes[wheel][2]) <= _HORIZONTAL
            and _wheel_radius(geometries, wheel) is not None
            and not set(names) & set(actuated)
        ):
            found.append(names)
    return tuple(found)


def extra_arm_joints(
    model: pin.Model,
    geometries: Sequence[pin.GeometryModel],
    wheels: set[str],
    mimics: frozenset[str] | set[str] = frozenset(),
) -> list[str]:
    """Joints that the automatic arm grouping would make arm joints but that look like none.

    The automatic grouping splits every joint that is neither a driving wheel nor locked
    into chains at branch points. A chain is *not* an arm chain when

    * it is a single ``continuous`` joint on the base whose link carries a cylinder or
      sphere: a wheel that is not one of the driving pair (e.g. the rear pair of a
      four-wheel base);
    * it is a passive caster left unlocked (:func:`find_casters`);
    * one of its joints is a ``<mimic>`` joint (it follows another joint: no input of its
      own);
    * it is a *cover* (a bellows): a single prismatic joint that moves no other joint, on
      or beside another prismatic joint along the same axis (:func:`_covers`);
    * it starts on a link that carries two or more chains and is moved by a chain longer
      than itself: a hand's fingers at the tip of an arm (a one-joint torso lift carrying
      two arms and a head is no hand).

    Returns the joints of those chains in model order.

    ``model`` and its ``geometries`` (collision and visual models); ``wheels``: the driving
    wheels' joint names; ``mimics``: the joints with a ``<mimic>`` element.
    """
    actuated = [j for j in range(2, model.njoints) if model.names[j] not in wheels]
    chains = _auto_chains(model, actuated)
    chain_of = {j: k for k, chain in enumerate(chains) for j in chain}
    starts: dict[int, int] = {}
    for chain in chains:
        starts[model.parents[chain[0]]] = starts.get(model.parents[chain[0]], 0) + 1
    casters = {j for pair in find_casters(model, geometries) for j in pair}
    casters |= set(_covers(model))
    extra: list[int] = []
    for chain in chains:
        first = chain[0]
        parent = model.parents[first]
        names = {str(model.names[j]) for j in chain}
        lone_wheel = (
            len(chain) == 1
            and parent == 1
            and _is_continuous(model.joints[first])
            and _wheel_radius(geometries, first) is not None
        )
        hand = (
            starts.get(parent, 0) >= 2
            and parent in chain_of
            and len(chains[chain_of[parent]]) > len(chain)
        )
        if lone_wheel or hand or names & casters or names & set(mimics):
            extra.extend(chain)
    return [str(model.names[j]) for j in sorted(extra, key=lambda j: model.joints[j].idx_v)]


def _covers(model: pin.Model) -> dict[str, str]:
    """Prismatic joints that look like a cover following another (Fetch's bellows over its
    torso lift): joint -> the joint it seems to follow.

    A cover moves no other joint, and hangs from a prismatic joint that does, or shares its
    parent link with one, along the same axis (either sign: Fetch's bellows moves down as
    the torso goes up) in the base frame at the neutral configuration.
    """
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    axes, has_child = {}, set()
    for j in range(2, model.njoints):
        has_child.add(model.parents[j])
        if _joint_kind(model.joints[j]) == "prismatic":
            J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)
            axes[j] = np.asarray(J[:3, model.joints[j].idx_v], dtype=float)
    out = {}
    for j, axis in axes.items():
        if j in has_child:
            continue
        for k, other in axes.items():
            if (
                k != j
                and k in has_child
                and model.parents[j] in (k, model.parents[k])
                and abs(float(axis @ other))
                >= _VERTICAL * np.linalg.norm(axis) * np.linalg.norm(other)
            ):
                out[str(model.names[j])] = str(model.names[k])
                break
    return out


def _auto_chains(
    model: pin.Model, ids: Sequence[int], separate: set[int] | frozenset[int] = frozenset()
) -> list[list[int]]:
    """Split joints into chains at branch points (a chain ends where its link branches, and
    before a joint of ``separate``, which starts a chain of its own)."""
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in ids:
        children[model.parents[j]].append(j)
    chains: list[list[int]] = []
    for j in ids:
        parent = model.parents[j]
        if parent in ids and len(children[parent]) == 1 and j not in separate:
            continue
        chain = [j]
        while len(children[chain[-1]]) == 1 and children[chain[-1]][0] not in separate:
            chain.append(children[chain[-1]][0])
        chains.append(chain)
    return chains


def _joint_kind(joint: Any) -> str:
    """A Pinocchio joint model in URDF words: continuous, revolute, prismatic, ..."""
    short = joint.shortname()
    if _is_continuous(joint):
        return "continuous"
    for key, word in (
        ("Planar", "planar"),
        ("FreeFlyer", "floating"),
        ("Spherical", "spherical"),
        ("Helical", "helical"),
        ("Translation", "translation"),
        ("Mimic", "mimic"),
        ("Composite", "composite"),
        ("Prismatic", "prismatic"),
        ("Revolute", "revolute"),
    ):
        if key in short:
            return word
    if re.fullmatch(r"JointModelR[XYZ]", short):
        return "revolute"
    if re.fullmatch(r"JointModelP[XYZ]", short):
        return "prismatic"
    return short.removeprefix("JointModel").lower()


def _link_inertials(path: Path) -> dict[str, tuple[float, pin.SE3]]:
    """Mass and inertial frame (in the link frame) of each link with an ``<inertial>``."""
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    out: dict[str, tuple[float, pin.SE3]] = {}
    for link in etree.parse(str(path), parser).getroot().iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        origin = inertial.find("origin")
        xyz, rpy = (
            ("0 0 0", "0 0 0")
            if origin is None
            else (
                origin.get("xyz", "0 0 0"),
                origin.get("rpy", "0 0 0"),
            )
        )
        frame = pin.SE3(
            pin.rpy.rpyToMatrix(*[float(x) for x in rpy.split()]),
            np.array([float(x) for x in xyz.split()], dtype=float),
        )
        out[link.get("name", "")] = (
            float(mass.get("value", 0)) if mass is not None else 0.0,
            frame,
        )
    return out


def _body_parameters(values: Sequence[float], mass: float, placement: pin.SE3) -> np.ndarray:
    """Dynamic parameters of a link inertia ``(ixx, ixy, ixz, iyy, iyz, izz)`` placed in a body."""
    ixx, ixy, ixz, iyy, iyz, izz = values
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    inertia = pin.Inertia(mass, np.zeros(3), matrix)
    return np.asarray(placement.act(inertia).toDynamicParameters())


def _apply_inertia_repairs(
    model: pin.Model, repairs: Sequence[Any], inertials: Mapping[str, tuple[float, pin.SE3]]
) -> None:
    """Swap each repaired link's inertia inside the body that Pinocchio merged it into."""
    for repair in repairs:
        if not model.existFrame(repair.link, pin.FrameType.BODY):
            continue
        frame = model.frames[model.getFrameId(repair.link, pin.FrameType.BODY)]
        mass, origin = inertials[repair.link]
        placement = frame.placement * origin

        j = frame.parentJoint
        params = (
            model.inertias[j].toDynamicParameters()
            - _body_parameters(repair.original, mass, placement)
            + _body_parameters(repair.repaired, mass, placement)
        )
        model.inertias[j] = pin.Inertia.FromDynamicParameters(params)


def inertia_repair_records(robot: Robot) -> list[dict[str, Any]]:
    """The link inertias ``robot`` was loaded with repaired (``repair_inertia``), one dict
    each: ``link``, ``reason`` and the ``original`` and ``repaired`` inertia
    ``(ixx, ixy, ixz, iyy, iyz, izz)`` [kg m^2] in the link's inertial frame."""
    return [
        {
            "link": r.link,
            "reason": r.reason,
            "original": [float(v) for v in r.original],
            "repaired": [float(v) for v in r.repaired],
        }
        for r in robot.inertia_repairs
    ]


def inertia_repair_lines(robot: Robot) -> list[str]:
    """:func:`inertia_repair_records` of ``robot`` as lines for ``mmctrl inspect``."""

    def six(values: Sequence[float]) -> str:
        return ", ".join(f"{k} {v:.4g}" for k, v in zip(_INERTIA_KEYS, values))

    return [
        f"inertia of link {r['link']!r} repaired ({r['reason']}): {six(r['original'])} -> "
        f"{six(r['repaired'])} [kg m^2]"
        for r in inertia_repair_records(robot)
    ]


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def joint_units(robot: Robot) -> dict[str, tuple[str, str, str]]:
    """Each actuated joint's units of ``robot`` (``tau_names`` order): ``(effort, velocity,
    position)``, ``("N", "m/s", "m")`` for a prismatic joint, ``("N m", "rad/s", "rad")``
    otherwise."""
    out = {}
    for name in robot.tau_names:
        kind = _joint_kind(robot.model.joints[robot.model.getJointId(name)])
        out[name] = ("N", "m/s", "m") if kind == "prismatic" else ("N m", "rad/s", "rad")
    return out


def limit_lines(robot: Robot) -> list[str]:
    """One line per actuated joint of ``robot`` for ``mmctrl inspect``: its type and URDF
    limits (effort, velocity, position) in its own units, ``none`` where its URDF gives no
    ``<limit>`` value (such a joint's actuator is unlimited)."""
    model = robot.model
    lines = []
    for name, (fu, vu, pu) in joint_units(robot).items():
        joint = model.joints[model.getJointId(name)]
        effort, velocity = robot.urdf_limits.get(name, (None, None))
        parts = [
            f"effort {effort:g} {fu}" if effort is not None else "effort none",
            f"velocity {velocity:g} {vu}" if velocity is not None else "velocity none",
        ]
        lower = float(model.lowerPositionLimit[joint.idx_q])
        upper = float(model.upperPositionLimit[joint.idx_q])
        if joint.nq == 1 and np.isfinite(lower) and np.isfinite(upper) and lower < upper:
            parts.append(f"position [{lower:g}, {upper:g}] {pu}")
        lines.append(f"{name} ({_joint_kind(joint)}): {', '.join(parts)}")
    return lines


def name_list(names: Sequence[str], limit: int = 12) -> str:
    """``a, b, c`` for messages; long lists are cut with a count of the rest."""
    names = list(names)
    if not names:
        return "none"
    shown = ", ".join(names[:limit])
    return shown if len(names) <= limit else f"{shown} and {len(names) - limit} more"


def load_robot_spec(spec: Mapping[str, Any], *, visuals: bool = False) -> Robot:
    """:func:`load_robot` from a scenario's ``[robot]`` table with its ``source`` resolved
    (the form logs keep as ``robot_spec``); visual meshes only if ``visuals``.

    ``spec``: that table.
    """
    return load_robot(
        spec["source"],
        wheels=spec.get("wheels"),
        arms=spec.get("arms"),
        lock=spec.get("lock"),
        radius=spec.get("radius"),
        half_track=spec.get("half_track"),
        auto_lock_casters=spec.get("auto_lock_casters", True),
        repair_inertia=spec.get("repair_inertia"),
        max_joints=spec.get("max_joints"),
        max_depth=spec.get("max_depth"),
        max_geometries=spec.get("max_geometries"),
        max_mesh_bytes=spec.get("max_mesh_bytes"),
        package_dirs=spec.get("package_dirs", ()),
        visuals=visuals,
    )


def _positive(path: Path, what: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise RobotDescriptionError(f"{path}: {what} must be a finite number > 0, got {value}")
    return value


def _build_model(path: Path) -> pin.Model:
    try:
        return pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
    except (ValueError, RuntimeError) as exc:
        raise RobotDescriptionError(
            f"{path}: Pinocchio could not build the model ({one_line(exc)})"
        ) from None


def _mesh_budget(value: int | None) -> int:
    if value is None:
        return limits.MAX_MESH_BYTES
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise RobotDescriptionError(f"max_mesh_bytes must be an integer >= 1, got {value!r}")
    return value


def _check_mesh_total(roots: AssetRoots, files: Sequence[Path]) -> None:
    """Refuse mesh files whose total size is over ``roots.max_mesh_bytes``, before any is read."""
    total = sum(f.stat().st_size for f in dict.fromkeys(files))
    if roots.max_mesh_bytes is not None and total > roots.max_mesh_bytes:
        raise RobotDescriptionError(
            f"{roots.urdf}: its {_count(list(dict.fromkeys(files)), 'mesh file', 'mesh files')} "
            f"take {total} bytes, over the limit of {roots.max_mesh_bytes} bytes; raise it "
            f"with {MESH_LIMIT_HINT}"
        )


def _build_geometry(
    model: pin.Model, roots: AssetRoots, kind: pin.GeometryType, *, meshes: bool
) -> pin.GeometryModel:
    name = str(kind).split(".")[-1].lower()
    xml, files = confined_geometry(roots, name, meshes=meshes)  # confined, resolved meshes
    _check_mesh_total(roots, files)
    try:
        return pin.buildGeomFromUrdfString(model, xml, kind, package_dirs=[])
    except (ValueError, RuntimeError, OSError) as exc:
        reason = loader_reason(exc)
        raise RobotDescriptionError(
            f"{roots.urdf}: cannot load the {name} geometry ({reason})"
        ) from None


def _lock_joints(
    path: Path,
    model: pin.Model,
    geometries: list[pin.GeometryModel],
    lock: Mapping[str, float],
) -> tuple[pin.Model, list[pin.GeometryModel]]:
    if not lock:
        return model, geometries
    q = pin.neutral(model)
    ids = []
    for name, value in lock.items():
        if name == "root_joint" or not model.existJointName(name):
            known = name_list([model.names[j] for j in range(2, model.njoints)])
            raise RobotDescriptionError(
                f"{path}: cannot lock joint {name!r}: no such joint; joints: {known}"
            )
        jid = model.getJointId(name)
        joint = model.joints[jid]
        value = float(value)
        if not np.isfinite(value):
            raise RobotDescriptionError(f"{path}: lock value of {name!r} must be finite")
        if joint.nv != 1:
            raise RobotDescriptionError(
                f"{path}: cannot lock the {_joint_kind(joint)} joint {name!r} at one value"
            )
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
        else:
            q[joint.idx_q] = value
        ids.append(jid)
    reduced, reduced_geometries = pin.buildReducedModel(model, geometries, ids, q)
    return reduced, list(reduced_geometries)


def _check_joint_types(path: Path, model: pin.Model) -> None:
    for j in range(2, model.njoints):
        joint = model.joints[j]
        if joint.nv != 1:
            raise RobotDescriptionError(
                f"{path}: joint {model.names[j]!r} is a {_joint_kind(joint)} joint; only "
                "one-coordinate joints (revolute, continuous, prismatic) are supported"
            )


def _joint_axis(model: pin.Model, joint_id: int) -> np.ndarray:
    """Unit axis of a revolute joint, in its parent joint's frame.

    Read from the joint's motion subspace (its Jacobian column in the local frame), so
    aligned, unaligned and flipped axes all come out right.
    """
    data = model.createData()
    joint = model.joints[joint_id]
    J = pin.computeJointJacobian(model, data, pin.neutral(model), joint_id)
    local = np.asarray(J[3:, joint.idx_v], dtype=float)
    return np.asarray(model.jointPlacements[joint_id].rotation @ local)


def _is_continuous(joint: Any) -> bool:
    short = joint.shortname()
    return "RUB" in short or "RevoluteUnbounded" in short


def _wheel_radius(geometries: Sequence[pin.GeometryModel], joint_id: int) -> float | None:
    """Radius of the cylinder-like shapes (cylinders, spheres) on a joint's link, if any."""
    for geometry in geometries:  # collision first, then visual
        radii = [
            float(obj.geometry.radius)
            for obj in geometry.geometryObjects
            if obj.parentJoint == joint_id and type(obj.geometry).__name__ in ("Cylinder", "Sphere")
        ]
        if radii:
            return max(radii)
    return None


def _find_wheels(
    path: Path,
    model: pin.Model,
    geometries: Sequence[pin.GeometryModel],
    names: Sequence[str] | None,
    radius_override: float | None,
    mesh_wheel: Any = None,
) -> tuple[Wheel, Wheel, float, float, np.ndarray, str]:
    on_base = [
        j
        for j in range(2, model.njoints)
        if model.parents[j] == 1 and _is_continuous(model.joints[j])
    ]
    if names is not None:
        if len(names) != 2:
            raise RobotDescriptionError(
                f"{path}: wheels must be two joint names (right, left), got {list(names)}"
            )
        ids = []
        for name in names:
            if not model.existJointName(name) or name == "root_joint":
                cands = name_list([model.names[j] for j in on_base])
                hint = did_you_mean(name, [model.names[j] for j in range(2, model.njoints)])
                raise RobotDescriptionError(
                    f"{path}: no wheel joint {name!r}; continuous joints on the base: {cands}{hint}"
                )
            jid = model.getJointId(name)
            if jid not in on_base:
                parent = model.parents[jid]
                where = "the base" if parent == 1 else f"the link moved by {model.names[parent]!r}"
                raise RobotDescriptionError(
                    f"{path}: wheel {name!r} must be a continuous joint attached to the base "
                    f"(it is a {_joint_kind(model.joints[jid])} joint on {where})"
                )
            ids.append(jid)
        right_id, left_id = ids
    else:
        with_cylinder = [j for j in on_base if _wheel_radius(geometries, j) is not None]
        pairs = [
            (a, b)
            for i, a in enumerate(with_cylinder)
            for b in with_cylinder[i + 1 :]
            if _coaxial(model, a, b)
        ]
        if len(pairs) > 1:
            listed = "; ".join(f"{model.names[a]} / {model.names[b]}" for a, b in pairs)
            other = " ".join(f"--lock {model.names[j]}=0" for j in pairs[1])
            raise RobotDescriptionError(
                f"{path}: {2 * len(pairs)} driving-wheel candidates in {len(pairs)} coaxial "
                f"pairs ({listed}): four-wheel (skid-steer) drive is not supported, the model "
                "assumes one differential pair on a common axle with every other wheel "
                "passive; a skid-steer model would be needed. To approximate, choose one "
                "pair with --wheels RIGHT,LEFT (or [robot] wheels in a scenario) and lock "
                f"the other ({other}, or [robot.lock])"
            )
        if not pairs and mesh_wheel is not None:
            # mesh-only wheels: a mesh round about the joint's axis, or a name saying wheel
            meshy = [j for j in on_base if _looks_like_wheel(model, j, mesh_wheel)]
            pairs = [
                (a, b) for i, a in enumerate(meshy) for b in meshy[i + 1 :] if _coaxial(model, a, b)
            ]
            if len(pairs) > 1:
                pairs = []  # ambiguous: the user names them (the message below)
        if not pairs:
            cands = name_list([model.names[j] for j in on_base])
            raise RobotDescriptionError(
                f"{path}: cannot detect the driving wheels (no coaxial pair of continuous "
                f"joints with cylinder or sphere geometry on the base); candidates: {cands}; "
                "name them with --wheels RIGHT,LEFT (or [robot] wheels in a scenario)"
            )
        a, b = pairs[0]
        ya = model.jointPlacements[a].translation[1]
        right_id, left_id = (a, b) if ya < model.jointPlacements[b].translation[1] else (b, a)

    on_wheel = [
        model.names[j] for j in range(2, model.njoints) if model.parents[j] in (right_id, left_id)
    ]
    if on_wheel:
        raise RobotDescriptionError(
            f"{path}: joint(s) {name_list(on_wheel)} are attached to a driving wheel; lock them"
        )
    axes, positions = [], []
    for jid in (right_id, left_id):
        placement = model.jointPlacements[jid]
        axis = _joint_axis(model, jid)
        if abs(abs(axis[1]) - 1.0) > _AXIS_TOL:
            raise RobotDescriptionError(
                f"{path}: wheel {model.names[jid]!r} axis {np.round(axis, 6).tolist()} is not "
                "along the base's y axis (x forward, y left, z up)"
            )
        axes.append(np.sign(axis[1]))
        positions.append(placement.translation.copy())
    if not _coaxial(model, right_id, left_id):
        raise RobotDescriptionError(
            f"{path}: wheels {model.names[right_id]!r} at {np.round(positions[0], 6).tolist()} "
            f"and {model.names[left_id]!r} at {np.round(positions[1], 6).tolist()} are not "
            "coaxial (they must differ only in y)"
        )
    if positions[0][1] >= positions[1][1]:
        raise RobotDescriptionError(
            f"{path}: the right wheel {model.names[right_id]!r} (y = {positions[0][1]:g} m) "
            f"must lie right of the left wheel {model.names[left_id]!r} "
            f"(y = {positions[1][1]:g} m); give the wheels as RIGHT,LEFT"
        )
    p0 = 0.5 * (positions[0] + positions[1])
    b = 0.5 * (positions[1][1] - positions[0][1])
    radii = {model.names[j]: _wheel_radius(geometries, j) for j in (right_id, left_id)}
    source = "the wheels' cylinder or sphere geometry"
    if radius_override is None and mesh_wheel is not None:
        for name, value in radii.items():
            if value is None:
                found = mesh_wheel(name)
                radii[name] = None if found is None else found[0]
                source = "the wheels' meshes (the largest distance of a vertex from the axis)"
    missing = [name for name, radius in radii.items() if radius is None]
    if missing and radius_override is None:
        raise RobotDescriptionError(
            f"{path}: wheel(s) {', '.join(missing)} carry no cylinder or sphere geometry to "
            "read the radius from; give it with --radius R (or [robot] radius in a scenario)"
        )
    if radius_override is not None:
        r = radius_override
        source = "given (--radius or [robot] radius)"
    else:
        # every radius is known here (a missing one was refused above)
        known = [value for value in radii.values() if value is not None]
        r = sum(known) / len(known)
    wheels = [
        Wheel(
            joint=model.names[jid],
            joint_id=jid,
            v_index=int(model.joints[jid].idx_v),
            axis_sign=float(axes[k]),
            y_offset=float(positions[k][1] - p0[1]),
        )
        for k, jid in enumerate((right_id, left_id))
    ]
    return wheels[0], wheels[1], r, float(b), p0, source


_WHEEL_WORD = re.compile(r"(^|[^a-z])wheel", re.IGNORECASE)


def _looks_like_wheel(model: pin.Model, joint_id: int, mesh_wheel: Any) -> bool:
    """A continuous joint on the base whose link has no primitive: a wheel if its mesh is
    round about the joint's axis, or if its joint or link name says wheel (and a mesh
    gives its radius)."""
    name = str(model.names[joint_id])
    found = mesh_wheel(name)
    if found is None:
        return False
    child = [
        f.name for f in model.frames if f.parentJoint == joint_id and f.type == pin.FrameType.BODY
    ]
    named = any(_WHEEL_WORD.search(n) for n in (name, *child))
    return bool(found[1] or named)


_SECTORS = 36  # angular sectors about a wheel's axis in the roundness test
_ROUND = 0.95  # [-] a mesh is round about its axis when every sector reaches this share of r


def _round_about(radial: np.ndarray, axis: np.ndarray) -> bool:
    """True if points (``radial``: their offsets from ``axis``, a unit vector) reach nearly
    the same distance from the axis in every one of :data:`_SECTORS` angular sectors: the
    outline of a wheel (a box reaches 1/sqrt(2) of its corners' distance mid-side)."""
    e1 = np.cross(axis, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(axis, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    distance = np.linalg.norm(radial, axis=1)
    sector = ((np.arctan2(radial @ e2, radial @ e1) + np.pi) / (2 * np.pi) * _SECTORS).astype(int)
    reach = np.zeros(_SECTORS)
    np.maximum.at(reach, sector % _SECTORS, distance)
    return bool(reach.max() > 0 and reach.min() >= _ROUND * reach.max())


def _mesh_wheel(
    path: Path, summary: Any, joint: str, roots: AssetRoots
) -> tuple[float, bool] | None:
    """``(radius, round)`` of a joint's link meshes about its axis: the largest distance of a
    vertex from the axis and whether the meshes are round about it (:func:`_round_about`);
    None without a readable mesh.

    yourdfpy reads the link's visual and collision geometry (the file was already checked
    strictly, so its lenient parser sees only valid XML) and trimesh loads the meshes.
    """
    try:
        import trimesh
        import yourdfpy
    except ImportError:  # pragma: no cover - both are dependencies
        return None
    info = summary.joint(joint)
    axis = np.asarray(info.axis, dtype=float)
    axis = axis / np.linalg.norm(axis)

    def resolve(name: str) -> str:
        return str(resolve_mesh(name, roots))  # confined like every mesh

    try:
        urdf = yourdfpy.URDF.load(
            str(path), load_meshes=False, build_scene_graph=False, filename_handler=resolve
        )
        link = urdf.link_map[info.child]
    except Exception:  # an unreadable file: the caller asks for an explicit radius
        return None
    items = [
        (item, item.geometry.mesh)
        for item in (*link.collisions, *link.visuals)
        if item.geometry is not None and item.geometry.mesh is not None
    ]
    # confined, in an accepted format, within the size limit (refused, not skipped)
    files = [resolve_mesh(mesh.filename, roots) for _, mesh in items]
    _check_mesh_total(roots, files)
    try:
        radii = []
        rounds = []
        for real, (item, mesh) in zip(files, items, strict=True):
            # trimesh follows a mesh's references itself: only inside the roots
            resolver = confined_resolver(real, roots)
            shape: Any = trimesh.load(str(real), force="mesh", resolver=resolver)
            vertices = np.array(shape.vertices, dtype=float)
            if mesh.scale is not None:
                vertices = vertices * np.asarray(mesh.scale, dtype=float)
            if item.origin is not None:
                origin = np.asarray(item.origin, dtype=float)
                vertices = vertices @ origin[:3, :3].T + origin[:3, 3]
            radial = vertices - np.outer(vertices @ axis, axis)
            radii.append(float(np.max(np.linalg.norm(radial, axis=1))))
            rounds.append(_round_about(radial, axis))
    except Exception:  # an unreadable mesh: the caller asks for an explicit radius
        return None
    return (max(radii), all(rounds)) if radii else None


def _coaxial(model: pin.Model, a: int, b: int) -> bool:
    pa = model.jointPlacements[a].translation
    pb = model.jointPlacements[b].translation
    return bool(
        abs(pa[0] - pb[0]) < _POS_TOL
        and abs(pa[2] - pb[2]) < _POS_TOL
        and abs(pa[1] - pb[1]) > _POS_TOL
    )


def _move_root(model: pin.Model, geometries: list[pin.GeometryModel], origin: np.ndarray) -> None:
    """Re-express everything attached to the planar root in a frame at ``origin``.

    The root joint frame moves to ``origin`` (given in the old root-link frame) while
    every body stays where it is: quantities X expressed in the root frame become
    ``T^-1 X`` with ``T`` the translation to ``origin``.
    """
    if not np.any(origin):
        return
    inv = pin.SE3(np.eye(3), -np.asarray(origin, dtype=float))
    model.inertias[1] = inv.act(model.inertias[1])
    for j in range(2, model.njoints):
        if model.parents[j] == 1:
            model.jointPlacements[j] = inv * model.jointPlacements[j]
    for frame in model.frames:
        if frame.parentJoint == 1 and frame.type != pin.FrameType.JOINT:
            frame.placement = inv * frame.placement
            frame.inertia = inv.act(frame.inertia)
    for geometry in geometries:
        for obj in geometry.geometryObjects:
            if obj.parentJoint == 1:
                obj.placement = inv * obj.placement


#: words in a chain's joint names -> the name a user would give it (first match wins)
_CHAIN_WORDS = (
    ("head", ("head", "neck")),
    ("gripper", ("gripper", "finger", "hand", "thumb")),
    ("arm", ("arm", "shoulder", "elbow", "wrist", "forearm", "upperarm")),
    ("torso", ("torso", "spine")),
)
_SIDES = (("left", ("l", "left")), ("right", ("r", "right")))


def _chain_name(joints: list[str], kinds: Sequence[str] = (), carries: bool = False) -> str:
    """The name of an automatically grouped chain: ``head``, ``gripper``, ``arm`` or
    ``torso`` as its joint names say (``left_``/``right_`` before it when they say a side),
    ``torso`` for a lone prismatic joint that ``carries`` other joints, ``arm`` for any other
    chain of three or more joints; else its first joint's name without ``_joint`` and a
    number (``kinds``: the joints' URDF types)."""
    words = {w for j in joints for w in re.split(r"[^a-z]+", j.lower()) if w}
    name = next((n for n, keys in _CHAIN_WORDS if words & set(keys)), "")
    if not name and list(kinds) == ["prismatic"] and carries:
        name = "torso"
    if not name and len(joints) >= 3:
        name = "arm"
    if not name:
        first = joints[0]
        return re.sub(r"(_?joint)?_?\d*(_joint)?$", "", first) or first
    first_words = [w for w in re.split(r"[^a-z]+", joints[0].lower()) if w]
    side = next((n for n, keys in _SIDES if set(first_words) & set(keys)), "")
    return f"{side}_{name}" if side else name


def _group_arms(
    path: Path,
    model: pin.Model,
    wheels: set[str],
    arms: Mapping[str, Sequence[str]] | None,
    separate: set[str] | frozenset[str] = frozenset(),
) -> dict[str, tuple[str, ...]]:
    actuated = [model.names[j] for j in range(2, model.njoints) if model.names[j] not in wheels]
    if arms is not None:
        groups: dict[str, tuple[str, ...]] = {}
        seen: set[str] = set()
        for arm, joints in arms.items():
            joints = tuple(joints)
            for j in joints:
                if j not in actuated:
                    why = "is a driving wheel" if j in wheels else "does not exist (or is locked)"
                    raise RobotDescriptionError(
                        f"{path}: arm {arm!r}: joint {j!r} {why}; actuated joints: "
                        f"{name_list(actuated)}"
                    )
                if j in seen:
                    raise RobotDescriptionError(f"{path}: joint {j!r} is in two arms")
                seen.add(j)
            groups[str(arm)] = joints
        left_over = [j for j in actuated if j not in seen]
        if left_over:
            raise RobotDescriptionError(
                f"{path}: joints {name_list(left_over)} are neither wheels, arm joints nor "
                "locked: add them to an arm or lock them"
            )
        return groups
    # automatic: split the joint tree into chains at branch points
    chains = [
        [model.names[k] for k in chain]
        for chain in _auto_chains(
            model,
            [model.getJointId(n) for n in actuated],
            {model.getJointId(n) for n in separate},
        )
    ]
    groups = {}
    for chain in chains:
        ids = [model.getJointId(j) for j in chain]
        carries = any(model.parents[k] == ids[-1] for k in range(2, model.njoints))
        base = _chain_name(chain, [_joint_kind(model.joints[j]) for j in ids], carries)
        key, count = base, 1
        while key in groups:
            count += 1
            key = f"{base}_{count}"
        groups[key] = tuple(chain)
    return groups
