"""The ground supports of a robot's base and how its weight is shared among them.

The wheels and the base's support spheres (passive casters, ground-touching spheres of the
URDF's root link, declared points) are where the robot stands: the MuJoCo plant builds its
support spheres from :func:`support_points`, and the ``qp`` controller its support polygon
and each wheel's static load from the same points (:func:`ground_points`,
:func:`support_polygon`, :func:`static_loads`). Frames: P0's (x forward, y left, z up,
the ground at z = 0). SI units.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotDescriptionError
from .robot import Robot

__all__ = [
    "SUPPORT_TOUCH",
    "ground_points",
    "link_offset",
    "load_map",
    "root_link",
    "root_primitives",
    "static_loads",
    "support_points",
    "support_polygon",
    "urdf_root",
]


def urdf_root(path: Path | None) -> Any:
    """The ``<robot>`` element of the URDF at ``path`` (parsed safely: no entities, no
    network, no DTD)."""
    from lxml import etree

    if path is None:
        raise RobotDescriptionError("the robot's supports need its URDF file")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    return etree.parse(str(path), parser).getroot()


def root_link(robot: Robot) -> str:
    """The root link of ``robot``'s URDF: the one link that no joint has as its child."""
    root = urdf_root(robot.source)
    children = {c.get("link") for joint in root.iter("joint") for c in joint.findall("child")}
    roots = [link.get("name", "") for link in root.iter("link") if link.get("name") not in children]
    if len(roots) != 1 or not robot.model.existFrame(roots[0]):  # pragma: no cover - checked
        raise RobotDescriptionError(f"{robot.source}: no single root link ({roots})")
    return roots[0]


def link_offset(robot: Robot) -> np.ndarray:
    """Position of P0 in the root link frame of ``robot``: minus the root link's origin seen
    from P0."""
    model = robot.model
    frame = model.frames[model.getFrameId(root_link(robot))]
    return -np.asarray(frame.placement.translation, dtype=float)


#: [m] a sphere of the URDF's root link whose lowest point is this close to the ground at
#: rest is a support (:func:`support_points`)
SUPPORT_TOUCH = 1e-3


def support_points(
    robot: Robot, declared: Sequence[Sequence[float]] | None = None
) -> list[tuple[np.ndarray, float]]:
    """Support spheres of the base: ``(centre relative to P0 [m], radius [m])`` each.

    * One per passive caster of :attr:`Robot.casters`: centred on the caster wheel's axle
      (its link frame at the locked configuration), with the axle's height above the ground
      as radius, so the sphere touches the ground exactly where the caster does.
    * One per sphere of the URDF's root link (a ``<visual>`` or a ``<collision>``) whose
      lowest point touches the ground at rest (within :data:`SUPPORT_TOUCH`): a caster or
      a skid drawn as a ball (the dual-arm robot's front caster at x = 1.1 m), the sphere
      itself.
    * ``declared`` (``[robot] supports = [[x, y], ...]``, ``--support X,Y``): for a URDF
      that models none, a sphere of radius ``r / 2`` touching the ground at each ``(x,
      y)`` [m] of P0's frame (a third entry, the support's stiffness, is the MuJoCo
      plant's ``contact_stiffness``'s); given, it replaces the two below.
    * A robot with none of these needs them too, or the base pitches about the axle: two
      spheres of radius ``r / 2`` on the base's centre line (y = 0), at the front and rear
      ends of the root link's primitive collision geometry (its footprint along x, less
      the radius), or at ``x = ±b`` when the root link has none (the base robot of Case B).

    Frictionless and massless, they leave the planar motion to the wheels; their placement
    sets the support polygon (which way and how easily the robot tips) and, with the
    contacts' equal compliance, how the weight is shared with the wheels.
    """
    model = robot.model
    out: list[tuple[np.ndarray, float]] = []
    for _swivel, wheel in robot.casters:
        # a locked joint stays in the model as a fixed frame of its own name, placed at
        # its lock value relative to the root (P0)
        fid = model.getFrameId(wheel) if model.existFrame(wheel) else None
        if fid is None:  # pragma: no cover - every locked joint keeps a frame
            continue
        centre = np.array(model.frames[fid].placement.translation, dtype=float)
        if centre[2] > 1e-4:
            out.append((centre, float(centre[2])))
    for centre, radius in _root_spheres(robot):
        if abs(centre[2] - radius) <= SUPPORT_TOUCH:
            out.append((centre, radius))
    radius = 0.5 * robot.radius
    if declared:
        out += [(np.array([float(p[0]), float(p[1]), radius]), radius) for p in declared]
    if out:
        return out
    footprint = _root_footprint(robot)
    if footprint is None:
        front, rear = robot.half_track, -robot.half_track
    else:
        rear, front = footprint[0] + radius, footprint[1] - radius
    return [(np.array([x, 0.0, radius]), radius) for x in (front, rear)]


def _root_spheres(robot: Robot) -> list[tuple[np.ndarray, float]]:
    """The spheres of the URDF's root link, visuals and collisions: ``(centre relative to
    P0, radius)``."""
    root = urdf_root(robot.source)
    name = root_link(robot)
    offset = link_offset(robot)
    out: list[tuple[np.ndarray, float]] = []
    for link in root.iter("link"):
        if link.get("name") != name:
            continue
        for item in [*link.findall("visual"), *link.findall("collision")]:
            sphere = item.find("geometry/sphere")
            if sphere is None:
                continue
            origin = item.find("origin")
            xyz = np.zeros(3)
            if origin is not None:
                xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            found = (xyz - offset, float(sphere.get("radius", "0")))
            if not any(np.array_equal(found[0], c) and found[1] == r for c, r in out):
                out.append(found)  # a ball drawn and collided once
    return out


def root_primitives(robot: Robot) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The root link's unrotated primitive collision geoms: ``(kind, centre rel. P0, half
    sizes)``; rotated ones are left out (no bundled robot has one)."""
    root = urdf_root(robot.source)
    name = root_link(robot)
    offset = link_offset(robot)
    out = []
    for link in root.iter("link"):
        if link.get("name") != name:
            continue
        for item in link.findall("collision"):
            origin = item.find("origin")
            xyz = np.zeros(3)
            rotated = False
            if origin is not None:
                xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
                rotated = any(float(v) != 0 for v in origin.get("rpy", "0 0 0").split())
            box = item.find("geometry/box")
            sphere = item.find("geometry/sphere")
            cyl = item.find("geometry/cylinder")
            if rotated:
                continue
            if box is not None:
                half = 0.5 * np.array([float(v) for v in box.get("size", "0 0 0").split()])
                out.append(("box", xyz - offset, half))
            elif sphere is not None:
                rad = float(sphere.get("radius", "0"))
                out.append(("sphere", xyz - offset, np.full(3, rad)))
            elif cyl is not None:
                rad, length = float(cyl.get("radius", "0")), float(cyl.get("length", "0"))
                out.append(("cylinder", xyz - offset, np.array([rad, rad, 0.5 * length])))
    return out


def _root_footprint(robot: Robot) -> tuple[float, float] | None:
    prims = root_primitives(robot)
    if not prims:
        return None
    lo = min(float(c[0] - h[0]) for _, c, h in prims)
    hi = max(float(c[0] + h[0]) for _, c, h in prims)
    return (lo, hi) if hi - lo > 2.0 * robot.radius else None


def ground_points(
    robot: Robot, declared: Sequence[Sequence[float]] | None = None
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Where the robot touches the ground at rest, in P0's frame: ``(points (k, 2) [m],
    names)``, the two driving wheels first (``wheel_right``, ``wheel_left``: straight below
    their axles, ``(0, y_k)``), then each support sphere of :func:`support_points`
    (``support_0``, ...: below its centre). ``declared``: the scenario's ``[robot]
    supports`` (as for :func:`support_points`)."""
    pts = [(0.0, robot.right_wheel.y_offset), (0.0, robot.left_wheel.y_offset)]
    names = ["wheel_right", "wheel_left"]
    for k, (centre, _radius) in enumerate(support_points(robot, declared)):
        pts.append((float(centre[0]), float(centre[1])))
        names.append(f"support_{k}")
    return np.array(pts, dtype=float), tuple(names)


def support_polygon(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The support polygon of ground ``points`` (k, 2) as half-planes: ``(normals (e, 2),
    offsets (e,))`` with ``normals @ p <= offsets`` exactly for ``p`` inside (unit outward
    normals, one per edge of the convex hull, counter-clockwise)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.asarray(points, dtype=float))
    # scipy's equations: n . p + c <= 0 inside, n a unit outward normal
    normals = np.array(hull.equations[:, :2], dtype=float)
    offsets = -np.array(hull.equations[:, 2], dtype=float)
    return normals, offsets


def load_map(points: np.ndarray) -> np.ndarray:
    """``P`` (k, 3) with ``P @ (1, x_c, y_c) W`` the equal-springs loads of
    :func:`static_loads` for the centre of mass at ``(x_c, y_c)`` and weight ``W``: a
    constant of the ground ``points`` (k, 2) [m]."""
    xy = np.asarray(points, dtype=float)
    rows = np.column_stack([np.ones(len(xy)), xy])
    return np.asarray(rows @ np.linalg.pinv(rows.T @ rows))


def static_loads(points: np.ndarray, com: np.ndarray, weight: float) -> np.ndarray:
    """The normal load [N] at each ground point of a rigid base on equal springs (the
    MuJoCo plant's contact law, docs/plants.md section 7): ``f_i = a + b x_i + c y_i``
    with the force and both moments balanced (on three points statics alone).

    ``points`` (k, 2) [m]; ``com`` the centre of mass's ground projection (2,) [m];
    ``weight`` [N]. A load may come out negative (the centre of mass outside the polygon).
    """
    return np.asarray(load_map(points) @ np.array([1.0, float(com[0]), float(com[1])]) * weight)
