"""Scene building blocks shared by the replay writer and the live viewer.

Everything here talks to a meshcat-like viewer (a :class:`meshcat.Visualizer` or a
:class:`~mmctrl.viz.recorder.CommandRecorder`) and to Pinocchio; nothing drives a simulation.
Coordinates are the robot's world frame (z up); meshcat's three.js scene is y up, and the camera
lives in a frame where a world point (x, y, z) is written (x, z, -y).
"""

from __future__ import annotations

import copy
import re
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "PALETTE",
    "ColourLike",
    "RobotScene",
    "VectorLike",
    "blend",
    "camera_for_bounds",
    "colour_hex",
    "colour_int",
    "ribbon_geometry",
    "to_rgb",
    "world_to_camera_frame",
]

#: A colour: ``"#rrggbb"`` or three floats in [0, 1].
ColourLike = str | Sequence[float]
#: A small vector: a sequence of floats or a 1-D array.
VectorLike = Sequence[float] | np.ndarray

#: Distinct colours for comparison replays (tab10 without red, which tests use as a probe).
PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.122, 0.467, 0.706),  # blue
    (1.000, 0.498, 0.055),  # orange
    (0.173, 0.627, 0.173),  # green
    (0.580, 0.404, 0.741),  # purple
    (0.549, 0.337, 0.294),  # brown
    (0.890, 0.467, 0.761),  # pink
    (0.090, 0.745, 0.812),  # cyan
    (0.737, 0.741, 0.133),  # olive
    (0.498, 0.498, 0.498),  # grey
)

REFERENCE_COLOUR = (0.10, 0.75, 0.25)
CART_COLOUR = (1.00, 0.80, 0.10)
DEFAULT_TRAIL_COLOUR = (0.25, 0.45, 0.95)


def to_rgb(colour: Any) -> tuple[float, float, float]:
    """Parse a colour: ``"#rrggbb"`` or three floats in [0, 1] (an alpha, if given, is dropped).

    >>> to_rgb("#ff8000")
    (1.0, 0.5019607843137255, 0.0)
    """
    if isinstance(colour, str):
        m = re.fullmatch(r"#?([0-9a-fA-F]{6})", colour.strip())
        if not m:
            raise ValueError(f"colour string must be '#rrggbb', got {colour!r}")
        h = m.group(1)
        return tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))  # type: ignore[return-value]
    arr = np.asarray(colour, dtype=float).ravel()
    if arr.size not in (3, 4) or not np.all(np.isfinite(arr)):
        raise ValueError(f"colour must be 3 (or 4) finite floats, got {colour!r}")
    if arr.min() < 0.0 or arr[:3].max() > 1.0:
        raise ValueError(f"colour components must lie in [0, 1], got {colour!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def colour_int(rgb: Sequence[float]) -> int:
    """0xRRGGBB integer as meshcat materials expect."""
    r, g, b = (int(round(255 * min(max(float(c), 0.0), 1.0))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def colour_hex(rgb: Sequence[float]) -> str:
    """``#rrggbb`` for HTML."""
    return f"#{colour_int(rgb):06x}"


def blend(a: VectorLike, b: VectorLike, weight_b: float) -> tuple[float, float, float]:
    """``(1 - w) a + w b`` per channel."""
    w = float(weight_b)
    return tuple((1.0 - w) * float(x) + w * float(y) for x, y in zip(a[:3], b[:3], strict=True))  # type: ignore[return-value]


def world_to_camera_frame(p: Sequence[float]) -> list[float]:
    """World (z up) point -> meshcat camera-parent coordinates (y up): (x, z, -y)."""
    return [float(p[0]), float(p[2]), -float(p[1])]


def camera_for_bounds(
    lo: VectorLike, hi: VectorLike, *, margin: float = 0.6, height: float = 0.0
) -> tuple[list[float], list[float]]:
    """A camera (target, position), world frame, that frames the xy box ``[lo, hi]``.

    Looks from the -y side, raised about 40 degrees, far enough that the box plus ``margin``
    fits the 75 degree field of view of meshcat's default camera.
    """
    lo_a = np.asarray(lo, dtype=float)[:2]
    hi_a = np.asarray(hi, dtype=float)[:2]
    centre = 0.5 * (lo_a + hi_a)
    radius = 0.5 * float(np.linalg.norm(hi_a - lo_a)) + margin
    distance = 1.3 * radius + 0.3
    direction = np.array([0.35, -0.75, 0.75])
    direction /= np.linalg.norm(direction)
    target = [float(centre[0]), float(centre[1]), float(height)]
    position = (np.asarray(target) + distance * direction).tolist()
    return target, position


def ribbon_geometry(xy: np.ndarray, width: float, z: float) -> Any | None:
    """A flat triangle strip of ``width`` along the polyline ``xy`` at height ``z``.

    WebGL draws lines one pixel wide whatever ``linewidth`` says; a ribbon stays visible.
    Returns None for fewer than two distinct points.
    """
    import meshcat.geometry as mg

    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return None
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
    pts = pts[keep]
    if len(pts) < 2:
        return None
    tangent = np.gradient(pts, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    left = pts + 0.5 * width * normal
    right = pts - 0.5 * width * normal
    n = len(pts)
    vertices = np.empty((2 * n, 3), dtype=np.float32)
    vertices[0::2, :2] = left
    vertices[1::2, :2] = right
    vertices[:, 2] = z
    i = np.arange(n - 1)
    # segment by segment (two triangles each), so that the first k segments are a prefix
    faces = (
        np.stack(
            [
                np.stack([2 * i, 2 * i + 1, 2 * i + 2], 1),
                np.stack([2 * i + 1, 2 * i + 3, 2 * i + 2], 1),
            ],
            axis=1,
        )
        .reshape(-1, 3)
        .astype(np.uint32)
    )
    return mg.TriangularMeshGeometry(vertices, faces)


def reference_ribbon(xy: np.ndarray, z: float) -> tuple[Any, Any] | None:
    """The platform's reference path ``xy`` (N, 2) at height ``z`` [m] as meshcat's
    ``(geometry, material)``: a ribbon 15 mm wide in :data:`REFERENCE_COLOUR`; None for
    fewer than two distinct points."""
    geom = ribbon_geometry(xy, 0.015, z)
    return None if geom is None else (geom, flat_material(REFERENCE_COLOUR))


def trail_colour(colour: Sequence[float] | None) -> tuple[float, float, float]:
    """The colour of a robot's driven trail: its ``colour`` (None: the default trail
    colour) blended 40 % toward white."""
    return blend(colour if colour is not None else DEFAULT_TRAIL_COLOUR, (1.0, 1.0, 1.0), 0.4)


def flat_material(rgb: Sequence[float], opacity: float = 1.0) -> Any:
    """Unlit material (exact colour on screen), double sided."""
    import meshcat.geometry as mg

    return mg.MeshBasicMaterial(color=colour_int(rgb), opacity=opacity)


def cart_marker_objects(viewer: Any, size: float = 0.12) -> None:
    """A cone lying flat on the ground, its apex along the node's +x (the heading)."""
    import meshcat.geometry as mg

    radius = 0.35 * size
    # three.js cylinders run along their local y: rotate -90 deg about z so the apex is at +x.
    rz = np.eye(4)
    rz[:2, :2] = [[0.0, 1.0], [-1.0, 0.0]]
    rz[:3, 3] = [0.0, 0.0, radius]
    viewer["cone"].set_object(
        mg.Cylinder(size, radiusTop=0.0, radiusBottom=radius),
        mg.MeshLambertMaterial(color=colour_int(CART_COLOUR)),
    )
    viewer["cone"].set_transform(rz)


class RobotScene:
    """One robot loaded into a viewer under ``/meshcat/<root>``, via Pinocchio's visualizer.

    ``colour`` (rgb) tints every visual geometry: ``tint`` = 1 paints it flat, smaller values
    blend with the URDF colour (link shapes stay distinguishable). ``colour=None`` keeps the
    URDF colours.

    ``asset_roots``: the real folders the robot's files may come from (its URDF's folder and
    package folders); a mesh outside them raises :class:`~mmctrl.model.resources.UntrustedFileError`
    and a COLLADA texture outside them is dropped with a warning. ``None``: textures only from
    each mesh's own folder tree.
    """

    def __init__(
        self,
        viewer: Any,
        model: Any,
        visual_model: Any,
        root: str,
        *,
        colour: tuple[float, float, float] | None = None,
        tint: float = 0.8,
        asset_roots: Sequence[Any] | None = None,
    ) -> None:
        import pinocchio as pin

        self.pin = pin
        self.model = model
        self.root = root.strip("/")
        vm = visual_model
        if colour is not None:
            vm = tinted_visual_model(visual_model, colour, tint)
        self.visual_model = vm
        self.viz = confined_visualizer(model, vm, asset_roots)
        with warnings.catch_warnings():
            # A recorder has no get_image(); Pinocchio warns about it (harmless here).
            warnings.filterwarnings("ignore", message=".*get_image.*")
            self.viz.initViewer(viewer=viewer)
        self.viz.loadViewerModel(rootNodeName=self.root)
        if colour is not None:
            # Collada meshes keep the materials of the file whatever the material sent with
            # them; the viewer's "color" property repaints every material under the node.
            for go in vm.geometryObjects:
                if str(go.meshPath).lower().endswith(".dae"):
                    rgba = [float(c) for c in np.asarray(go.meshColor, dtype=float)[:4]]
                    name = self.viz.getViewerNodeName(go, pin.GeometryType.VISUAL)
                    viewer[name].set_property("color", rgba)
        self.data = model.createData()
        self.geom_data = vm.createData()
        self.node_names = [
            self.viz.getViewerNodeName(go, pin.GeometryType.VISUAL) for go in vm.geometryObjects
        ]
        self.scales = [np.asarray(go.meshScale, dtype=float).copy() for go in vm.geometryObjects]

    def poses(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(position (3,), quaternion (x, y, z, w)) of each visual geometry at ``q``."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model, self.geom_data)
        out = []
        for M in self.geom_data.oMg:
            out.append((M.translation.copy(), pin.Quaternion(M.rotation).coeffs().copy()))
        return out

    def display(self, q: np.ndarray) -> None:
        """Place every geometry at configuration ``q`` (one ``set_transform`` each)."""
        self.viz.display(np.asarray(q, dtype=float))

    def base_xy(self, q: np.ndarray) -> np.ndarray:
        """Platform position (x, y) for rows of ``q`` (planar root: the first two entries)."""
        q = np.asarray(q, dtype=float)
        return q[..., :2].copy()


def tinted_visual_model(visual_model: Any, colour: Sequence[float], tint: float) -> Any:
    """A copy of ``visual_model`` whose mesh colours are blended toward ``colour``."""
    if not 0.0 <= tint <= 1.0:
        raise ValueError(f"tint must lie in [0, 1], got {tint}")
    vm = copy.deepcopy(visual_model)
    for go in vm.geometryObjects:
        base = np.asarray(go.meshColor, dtype=float)
        rgb = blend(base[:3], colour, tint)
        go.meshColor = np.array([*rgb, base[3] if base.size > 3 else 1.0])
        # Collada meshes keep their own materials unless told otherwise.
        go.overrideMaterial = True
    return vm


def has_planar_root(model: Any) -> bool:
    """True if joint 1 is a planar joint (q starts with x, y, cos th, sin th)."""
    if model.njoints < 2:
        return False
    return model.joints[1].shortname() == "JointModelPlanar"


def confined_visualizer(model: Any, visual_model: Any, asset_roots: Sequence[Any] | None) -> Any:
    """Pinocchio's meshcat visualizer, reading only trusted files.

    Every mesh file must lie inside ``asset_roots`` (real folders; not checked when ``None``);
    COLLADA textures are read by :func:`mmctrl.model.resources.dae_with_textures`, which drops any
    outside the roots (Pinocchio's own loader embeds whatever file a texture names).
    """
    import os
    from pathlib import Path

    import meshcat.geometry as mg
    from pinocchio.visualize import MeshcatVisualizer
    from pinocchio.visualize.meshcat_visualizer import DaeMeshGeometry

    from ..model.resources import (
        MESH_FORMATS,
        PACKAGE_HINT,
        UntrustedFileError,
        dae_with_textures,
        inside,
    )

    roots = None if asset_roots is None else [Path(os.path.realpath(r)) for r in asset_roots]
    if roots is not None:
        for go in visual_model.geometryObjects:
            mesh = str(go.meshPath)
            if mesh and Path(mesh).suffix:  # a file (primitives are named BOX, SPHERE, ...)
                real = Path(os.path.realpath(mesh))
                if not inside(real, roots):
                    raise UntrustedFileError(
                        f"visual {go.name!r}: mesh {mesh} lies outside the trusted folders "
                        f"({PACKAGE_HINT})"
                    )
                if real.suffix.lower() not in MESH_FORMATS:
                    raise UntrustedFileError(
                        f"visual {go.name!r}: mesh {mesh}: the format {real.suffix!r} is not "
                        f"accepted (accepted: {', '.join(MESH_FORMATS)})"
                    )

    class _Confined(MeshcatVisualizer):  # type: ignore[misc]
        def loadMeshFromFile(self, geometry_object: Any) -> Any:  # noqa: N802 (Pinocchio's name)
            path = str(geometry_object.meshPath)
            if not path.lower().endswith(".dae"):
                return super().loadMeshFromFile(geometry_object)
            obj = DaeMeshGeometry.__new__(DaeMeshGeometry)
            mg.ReferenceSceneElement.__init__(obj)
            obj.path = None
            obj.material = None
            obj.intrinsic_transform = mg.tf.identity_matrix()
            obj.dae_raw, obj.img_resources = dae_with_textures(path, roots)
            return obj

    return _Confined(model, None, visual_model)
