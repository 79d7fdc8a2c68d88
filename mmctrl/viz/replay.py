"""Self-contained HTML replays of logged runs (one robot, or one robot per controller).

The replay is one HTML file that needs no server and loads nothing from the network: meshcat's
bundled viewer (``main.min.js``) is inlined, and the scene is a list of recorded meshcat commands
(msgpack, base64) that the page decodes and applies in order, synchronously, with the single
``set_animation`` command last. Open it with any browser; ``replay.html#t=3.5`` seeks the
animation to 3.5 s (from the first logged time) and pauses there.

Visualisation only reads logs: ``t`` and ``q`` arrays, optional overlay arrays.
"""

from __future__ import annotations

import base64
import functools
import html
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..reports.palette import CYCLE, controller_colour
from ._meshes import MeshStore
from ._scene import (
    CART_COLOUR,
    REFERENCE_COLOUR,
    camera_for_bounds,
    cart_marker_objects,
    colour_hex,
    colour_int,
    confined_visualizer,
    flat_material,
    has_planar_root,
    reference_ribbon,
    ribbon_geometry,
    tinted_visual_model,
    to_rgb,
    trail_colour,
)
from .recorder import CommandRecorder

__all__ = [
    "ReplayBuild",
    "ReplayRobot",
    "build_replay",
    "frame_indices",
    "packed_track",
    "quantised_track",
    "meshcat_viewer_js",
    "render_html",
    "write_replay",
]

ROOT = "mmctrl"
REFERENCE_Z = 0.001
TRAIL_Z = 0.002
#: Opacity of every robot after the first on one path (see :func:`build_replay`).
SHARED_PATH_OPACITY = 0.55
#: msgpack extension code that meshcat's viewer (msgpack-lite) decodes as a Float32Array.
FLOAT32_ARRAY_EXT = 0x17


@dataclass
class ReplayRobot:
    """One logged run to replay.

    Attributes:
        label: name shown in the legend (e.g. the controller's name).
        model: ``pin.Model`` whose joint 1 is a planar root (q = x, y, cos th, sin th, ...).
        visual_model: ``pin.GeometryModel`` of visuals (``meshColor`` from the URDF).
        t: ``(N,)`` sample times in seconds, non-decreasing.
        q: ``(N, model.nq)`` configurations (valid, normalised).
        colour: rgb in [0, 1] or ``"#rrggbb"`` tinting the robot; ``None`` keeps the URDF colours
            for a single robot and picks a palette colour in a comparison.
        tint: blend weight of ``colour`` over the URDF colours (1 paints every part flat).
        reference_xy: ``(N, 2)`` reference path of the platform, drawn on the ground.
        path_xy: ``(N, 2)`` actual platform path for the trail; default ``q[:, :2]``.
        show_trail: draw the actual path as a trail that grows with the animation.
        cart_xy: ``(N, 2)`` reference-cart position, drawn as a moving marker.
        cart_heading: ``(N,)`` reference-cart heading (rad); the marker is a cone pointing along
            it (a cone pointing along +x when omitted).
        offset_xy: display offset of this robot and its overlays (e.g. to set runs side by
            side); the legend lists it.
        asset_roots: folders the meshes' textures may be read from (real paths); ``None``:
            each mesh's own folder tree. Anything else is dropped with a warning.
        ee_references: end-effector task name -> ``(N, 3)`` its reference path in the world
            [m], drawn as a line in the reference path's colour.
    """

    label: str
    model: Any
    visual_model: Any
    t: np.ndarray
    q: np.ndarray
    colour: Any = None
    tint: float = 0.8
    reference_xy: np.ndarray | None = None
    path_xy: np.ndarray | None = None
    show_trail: bool = True
    cart_xy: np.ndarray | None = None
    cart_heading: np.ndarray | None = None
    offset_xy: tuple[float, float] = (0.0, 0.0)
    asset_roots: Sequence[Any] | None = None
    ee_references: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label.strip():
            raise ValueError("ReplayRobot.label must be a non-empty string")
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        n = self.t.size
        if n == 0:
            raise ValueError(f"{self.label}: empty trajectory")
        if not np.all(np.isfinite(self.t)) or np.any(np.diff(self.t) < 0):
            raise ValueError(f"{self.label}: t must be finite and non-decreasing")
        self.q = np.asarray(self.q, dtype=float)
        if self.q.shape != (n, self.model.nq):
            raise ValueError(
                f"{self.label}: q has shape {self.q.shape}, expected ({n}, {self.model.nq})"
            )
        if not np.all(np.isfinite(self.q)):
            raise ValueError(f"{self.label}: q contains non-finite values")
        self.reference_xy = _xy(self.reference_xy, n, "reference_xy", self.label)
        self.path_xy = _xy(self.path_xy, n, "path_xy", self.label)
        self.cart_xy = _xy(self.cart_xy, n, "cart_xy", self.label)
        if self.cart_heading is not None:
            h = np.asarray(self.cart_heading, dtype=float).reshape(-1)
            if h.size != n or not np.all(np.isfinite(h)):
                raise ValueError(f"{self.label}: cart_heading must be ({n},) finite")
            if self.cart_xy is None:
                raise ValueError(f"{self.label}: cart_heading given without cart_xy")
            self.cart_heading = h
        if self.colour is not None:
            self.colour = to_rgb(self.colour)
        if not 0.0 <= float(self.tint) <= 1.0:
            raise ValueError(f"{self.label}: tint must lie in [0, 1]")
        off = np.asarray(self.offset_xy, dtype=float).reshape(-1)
        if off.size != 2 or not np.all(np.isfinite(off)):
            raise ValueError(f"{self.label}: offset_xy must be two finite floats")
        self.offset_xy = (float(off[0]), float(off[1]))
        for name, path in self.ee_references.items():
            points = np.asarray(path, dtype=float)
            if points.shape != (n, 3) or not np.all(np.isfinite(points)):
                raise ValueError(f"{self.label}: ee_references[{name!r}] must be ({n}, 3) finite")
            self.ee_references[name] = points

    def platform_xy(self) -> np.ndarray | None:
        """The actual platform path: ``path_xy`` if given, else ``q[:, :2]`` for a planar root."""
        if self.path_xy is not None:
            return self.path_xy
        if has_planar_root(self.model):
            return self.q[:, :2].copy()
        return None


@dataclass
class ReplayBuild:
    """What :func:`build_replay` produced: the recorder plus what the HTML page needs."""

    recorder: CommandRecorder
    fps: float
    n_frames: int
    duration: float
    t0: float
    legend: list[tuple[str, str]] = field(default_factory=list)
    camera: dict[str, list[float]] = field(default_factory=dict)
    layers: list[dict[str, Any]] = field(default_factory=list)
    #: the meshes (stored once), their instances and the robots' quantised motion
    scene: dict[str, Any] = field(default_factory=dict)


def frame_indices(t: np.ndarray, frame_times: np.ndarray) -> np.ndarray:
    """Index of the logged sample nearest each frame time (ties go to the earlier sample).

    ``t``: the logged times (increasing); ``frame_times``: the frames'.
    """
    t = np.asarray(t, dtype=float)
    ft = np.asarray(frame_times, dtype=float)
    if t.size == 1:
        return np.zeros(ft.shape, dtype=int)
    i = np.clip(np.searchsorted(t, ft), 1, t.size - 1)
    left = t[i - 1]
    right = t[i]
    return np.where(ft - left <= right - ft, i - 1, i).astype(int)


def build_replay(
    scenes: ReplayRobot | Sequence[ReplayRobot],
    *,
    fps: float = 30.0,
    show_grid: bool = True,
    show_axes: bool = False,
    loop: bool = False,
    camera: tuple[Sequence[float], Sequence[float]] | None = None,
) -> ReplayBuild:
    """Record the meshcat commands of a replay (objects, overlays, then the animation).

    The animation runs on a common frame grid ``t0 + k / fps`` (``t0``: the earliest first
    sample); each robot shows, at each frame, its logged sample nearest that time.

    ``scenes``: the robots and their logs; ``show_grid`` and ``show_axes``: meshcat's grid and
    axes; ``loop``: the animation repeats; ``camera``: ``(position, target)`` [m] (default:
    framed on the motion). Each trail is one ribbon the page draws up to the frame shown
    (the keyword ``trail_chunk_s`` of the chunked trails is gone: passing it is a
    ``TypeError`` naming it).
    """
    from meshcat.animation import Animation, AnimationClip

    robots = _as_list(scenes)
    if not math.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    t0 = min(float(r.t[0]) for r in robots)
    t_end = max(float(r.t[-1]) for r in robots)
    n_frames = int(math.ceil((t_end - t0) * fps - 1e-9)) + 1
    frame_times = t0 + np.arange(n_frames) / fps
    frames = list(range(n_frames))
    duration = (n_frames - 1) / fps

    colours = _assign_colours(robots)
    rec = CommandRecorder()
    if not show_axes:
        rec["/Axes"].set_property("visible", False)
    if not show_grid:
        rec["/Grid"].set_property("visible", False)

    anim = Animation(default_framerate=fps)
    store = MeshStore()
    instances: list[dict[str, Any]] = []
    tracks: list[dict[str, Any]] = []
    trails: list[dict[str, Any]] = []
    legend: list[tuple[str, str]] = []
    slugs: set[str] = set()
    lo = np.full(2, np.inf)
    hi = np.full(2, -np.inf)
    reach = 0.5

    def clip_for(path: Any) -> Any:
        clip = AnimationClip(fps=fps)
        anim.clips[path] = clip
        return clip

    layers: list[dict[str, Any]] = []
    earlier_at: dict[tuple[float, float], int] = {}
    for robot, colour in zip(robots, colours, strict=True):
        slug = _slug(robot.label, slugs)
        root = f"{ROOT}/{slug}"
        rank = earlier_at.get(robot.offset_xy, 0)
        earlier_at[robot.offset_xy] = rank + 1
        if rank:
            # Robots on one path coincide: identical surfaces at (nearly) one depth z-fight
            # into stripes. Every robot after the first is drawn see-through, and each one's
            # surfaces (robot and overlays) a little closer to the camera than the previous
            # one's (a polygon offset: no stripes, and no visible shift).
            for part, opacity in (("visuals", SHARED_PATH_OPACITY), ("overlays", 1.0)):
                path = ["meshcat", *root.split("/"), part]
                layers.append({"path": path, "opacity": opacity, "rank": rank})
        joints = _robot_nodes(rec, robot, colour, root, store, instances)
        offset = np.array([*robot.offset_xy, 0.0])
        if np.any(offset != 0.0):
            T = np.eye(4)
            T[:3, 3] = offset
            rec[root].set_transform(T)
        idx = frame_indices(robot.t, frame_times)
        q_frames = robot.q[idx]

        # One animated node per joint that carries geometry (its geometries hang below it).
        poses = _joint_poses(robot.model, q_frames, list(joints))
        base0 = q_frames[0, :3] if has_planar_root(robot.model) else np.zeros(3)
        for j, (pos, quat) in zip(joints, poses, strict=True):
            reach = max(reach, float(np.linalg.norm(pos[0, :2] - base0[:2])) + 0.3)
            if j == 0:
                continue  # the world: never moves
            T0 = np.eye(4)
            T0[:3, :3] = _quat_to_matrix(quat[0])
            T0[:3, 3] = pos[0]
            rec[joints[j]].set_transform(T0)
            tracks.append(quantised_track(f"/meshcat/{joints[j]}", pos, quat, store))

        # Overlays.
        trail_rgb = trail_colour(colour)
        if robot.reference_xy is not None:
            ref = robot.reference_xy[idx]
            ribbon = reference_ribbon(ref, REFERENCE_Z)
            if ribbon is not None:
                rec[f"{root}/overlays/reference"].set_object(*ribbon)
            lo, hi = _grow(lo, hi, ref + offset[:2])
        for k, points in enumerate(robot.ee_references.values()):
            _ee_line(rec, f"{root}/overlays/ee/{k}", points[idx])
            lo, hi = _grow(lo, hi, points[idx, :2] + offset[:2])
        path_xy = robot.platform_xy()
        if path_xy is not None:
            pts = path_xy[idx]
            lo, hi = _grow(lo, hi, pts + offset[:2])
            if robot.show_trail and n_frames > 1:
                trail = _trail(rec, f"{root}/overlays/trail", pts, trail_rgb, store)
                if trail is not None:
                    trails.append(trail)
        if robot.cart_xy is not None:
            cart = robot.cart_xy[idx]
            heading = robot.cart_heading[idx] if robot.cart_heading is not None else None
            node = rec[f"{root}/overlays/cart"]
            cart_marker_objects(node)
            cpos = np.column_stack([cart, np.full(len(cart), REFERENCE_Z)])
            h = np.zeros(len(cart)) if heading is None else heading
            cquat = np.column_stack(
                [np.zeros_like(h), np.zeros_like(h), np.sin(0.5 * h), np.cos(0.5 * h)]
            )
            T0 = np.eye(4)
            T0[:3, :3] = _quat_to_matrix(cquat[0])
            T0[:3, 3] = cpos[0]
            node.set_transform(T0)
            clip = clip_for(node.path)
            clip.tracks["position"] = packed_track("position", "vector3", frames, cpos)
            clip.tracks["quaternion"] = packed_track("quaternion", "quaternion", frames, cquat)
            lo, hi = _grow(lo, hi, cart + offset[:2])
        if has_planar_root(robot.model):
            lo, hi = _grow(lo, hi, q_frames[:, :2] + offset[:2])
        elif not np.all(np.isfinite(lo)):
            lo, hi = _grow(lo, hi, offset[None, :2])
        swatch = colour if colour is not None else trail_rgb
        text = robot.label
        if robot.offset_xy != (0.0, 0.0):
            text += f" (shown at +({robot.offset_xy[0]:g}, {robot.offset_xy[1]:g}) m)"
        legend.append((text, colour_hex(swatch)))

    if any(r.reference_xy is not None for r in robots):
        legend.append(("reference path", colour_hex(REFERENCE_COLOUR)))
    if any(r.cart_xy is not None for r in robots):
        legend.append(("reference cart", colour_hex(CART_COLOUR)))

    if camera is None:
        target, position = camera_for_bounds(lo, hi, margin=reach, height=0.3)
    else:
        target = [float(v) for v in camera[0]]
        position = [float(v) for v in camera[1]]
    repetitions = 1_000_000 if loop else 1
    # Always "play": meshcat only binds (and so can only seek) actions it has started; the page
    # pauses at t = 0 right away when it should not autoplay.
    rec.set_animation(anim, play=True, repetitions=repetitions)
    return ReplayBuild(
        recorder=rec,
        fps=float(fps),
        n_frames=n_frames,
        duration=duration,
        t0=t0,
        legend=legend,
        camera={"target": target, "position": position},
        layers=layers,
        scene={
            **store.payload(),
            "instances": instances,
            "tracks": tracks,
            "trails": trails,
            "frames": n_frames,
            "fps": float(fps),
        },
    )


def write_replay(
    path: str | Path,
    scenes: ReplayRobot | Sequence[ReplayRobot],
    *,
    fps: float = 30.0,
    title: str = "mmctrl replay",
    autoplay: bool = True,
    loop: bool = False,
    show_grid: bool = True,
    show_axes: bool = False,
    controls_open: bool = True,
    camera: tuple[Sequence[float], Sequence[float]] | None = None,
) -> Path:
    """Write a self-contained replay HTML file and return its path.

    Args:
        path: output ``.html`` file (parent directories are created).
        scenes: one :class:`ReplayRobot` (a single replay) or several (a comparison: one robot
            per controller in the same scene, each tinted its own colour and listed in the
            legend; robots after the first on one path are drawn see-through, and so never
            z-fight with it).
        fps: animation frame rate; the logs are decimated to it (nearest sample per frame).
        title: page title, also shown in the legend.
        autoplay: start playing when opened (a ``#t=...`` in the URL seeks and pauses instead).
        loop: repeat the animation instead of stopping at the end.
        show_grid, show_axes: meshcat's ground grid and world axes.
        controls_open: open meshcat's control panel (play / pause / reset / time scrubber).
        camera: ``(target, position)`` in the world frame; default frames every path.

    Each trail is one ribbon drawn up to the frame shown (``trail_chunk_s``, of the
    chunked trails, is gone: passing it is a ``TypeError`` naming it).
    """
    build = build_replay(
        scenes,
        fps=fps,
        show_grid=show_grid,
        show_axes=show_axes,
        loop=loop,
        camera=camera,
    )
    page = render_html(
        build.recorder.packed(),
        title=title,
        legend=build.legend,
        camera=build.camera,
        duration=build.duration,
        t0=build.t0,
        autoplay=autoplay,
        controls_open=controls_open,
        layers=build.layers,
        scene=build.scene,
    )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    return out


def meshcat_viewer_js() -> str:
    """The source of meshcat's bundled viewer (``meshcat/viewer/dist/main.min.js``)."""
    import meshcat

    js_path = Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js"
    if not js_path.is_file():
        raise FileNotFoundError(f"meshcat's bundled viewer is missing: {js_path}")
    return js_path.read_text(encoding="utf-8")


def render_html(
    packed_commands: Sequence[bytes],
    *,
    title: str = "mmctrl replay",
    legend: Sequence[tuple[str, str]] = (),
    camera: dict[str, list[float]] | None = None,
    duration: float = 0.0,
    t0: float = 0.0,
    autoplay: bool = True,
    controls_open: bool = True,
    layers: Sequence[dict[str, Any]] = (),
    scene: dict[str, Any] | None = None,
) -> str:
    """The replay page: inlined viewer, commands (base64 msgpack, one per line), loader script.

    The loader decodes and applies the commands one after the other in the given order, inside
    one synchronous script (no ``fetch``, no promises), so the last command (the animation) sees
    every object it animates. ``layers`` (``{"path", "opacity", "rank"}``) then make the
    materials under a scene path see-through and offset toward the camera by ``rank``.

    ``packed_commands``: the commands; ``title``: the page's; ``legend``: ``(label, colour)``
    pairs; ``camera``: its start; ``duration`` and ``t0`` [s]: of the animation;
    ``autoplay``: start playing; ``controls_open``: show the controls panel; ``scene``:
    the meshes stored once, their instances and the robots' quantised motion
    (:attr:`ReplayBuild.scene`), built and animated by the loader before the commands'
    animation starts.
    """
    js = _script_safe(meshcat_viewer_js())
    lines = "\n".join(base64.b64encode(c).decode("ascii") for c in packed_commands)
    config = {
        "camera": camera or {},
        "duration": float(duration),
        "t0": float(t0),
        "autoplay": bool(autoplay),
        "controls_open": bool(controls_open),
        "layers": [
            {
                "path": [str(p) for p in layer["path"]],
                "opacity": float(layer["opacity"]),
                "rank": int(layer["rank"]),
            }
            for layer in layers
        ],
        "scene": scene or {},
    }
    legend_rows = "\n".join(
        f'<div class="row"><span class="sw" style="background:{html.escape(c)}"></span>'
        f"{html.escape(label)}</div>"
        for label, c in legend
        if re.fullmatch(r"#[0-9a-fA-F]{6}", c)
    )
    return _PAGE.format(
        title=html.escape(title),
        legend=legend_rows,
        viewer_js=js,
        commands=lines,
        config=_script_safe(json.dumps(config, separators=(",", ":"))),
        loader=_LOADER_JS,
    )


# -- helpers ----------------------------------------------------------------------------------


def packed_track(name: str, jstype: str, frames: Sequence[float], values: np.ndarray) -> Any:
    """A :class:`meshcat.animation.AnimationTrack` lowered as flat ``Float32Array`` buffers.

    meshcat lowers a track as a list of ``{"time", "value"}`` maps (about 80 bytes and a dozen
    msgpack objects per key); three.js' ``AnimationClip.parse`` also accepts flat ``times`` /
    ``values`` arrays, which msgpack carries as typed-array extensions (4 bytes per number).

    ``name``: the animated object's path; ``jstype``: the three.js track type; ``frames``:
    the key frames, ``values`` their values.
    """
    vals = np.asarray(values, dtype=float)
    if vals.ndim != 2 or vals.shape[0] != len(frames):
        raise ValueError(f"values must be (n_keys, item), got {vals.shape} for {len(frames)} keys")
    return _packed_track_class()(name, jstype, np.asarray(frames, dtype=float), vals)


@functools.cache
def _packed_track_class() -> type:
    from meshcat.animation import AnimationTrack

    class PackedTrack(AnimationTrack):
        """Track whose keys are numpy arrays, lowered as typed arrays."""

        __slots__ = ()

        def set_property(self, frame: float, value: Any) -> None:
            raise TypeError("packed tracks are immutable; build them from arrays")

        def lower(self) -> dict[str, Any]:
            import umsgpack

            times = np.ascontiguousarray(self.frames, dtype="<f4")
            vals = np.ascontiguousarray(self.values, dtype="<f4").reshape(-1)
            return {
                "name": "." + self.name,
                "type": self.jstype,
                "times": umsgpack.Ext(FLOAT32_ARRAY_EXT, times.tobytes()),
                "values": umsgpack.Ext(FLOAT32_ARRAY_EXT, vals.tobytes()),
            }

    return PackedTrack


def _robot_nodes(
    rec: CommandRecorder,
    robot: ReplayRobot,
    colour: tuple[float, float, float] | None,
    root: str,
    store: MeshStore,
    instances: list[dict[str, Any]],
) -> dict[int, str]:
    """Record one robot's visuals: ``root/visuals/JOINT/GEOMETRY`` for each geometry, placed
    (``set_transform``, its mesh scale included) on the node of the joint that carries it.

    An STL or COLLADA mesh is stored once in ``store`` and listed in ``instances`` (the page
    builds it); any other geometry is recorded through Pinocchio's visualiser (primitives,
    the other mesh formats). Every mesh file must lie in ``robot.asset_roots``
    (:func:`~mmctrl.viz._scene.confined_visualizer`). Returns the joint nodes (joint index
    -> path below ``/meshcat``) to animate.
    """
    import warnings

    import pinocchio as pin

    vm = robot.visual_model
    shown = vm if colour is None else tinted_visual_model(vm, colour, robot.tint)
    viz = confined_visualizer(robot.model, shown, robot.asset_roots)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*get_image.*")
        viz.initViewer(viewer=rec)
    joints: dict[int, str] = {}
    joint_slugs: set[str] = set()
    geom_slugs: set[str] = set()
    for original, go in zip(vm.geometryObjects, shown.geometryObjects, strict=True):
        j = int(go.parentJoint)
        if j not in joints:
            joints[j] = f"{root}/visuals/{_slug(robot.model.names[j], joint_slugs)}"
        node = f"{joints[j]}/{_slug(go.name, geom_slugs)}"
        T = np.asarray(go.placement.homogeneous, dtype=float).copy()
        T[:3, :3] = T[:3, :3] @ np.diag(np.asarray(go.meshScale, dtype=float))
        mesh = str(go.meshPath)
        dae = mesh.lower().endswith(".dae")
        mesh_id = store.mesh(mesh, robot.asset_roots) if Path(mesh).suffix else None
        if mesh_id is not None:
            # a COLLADA file keeps its own materials unless the URDF names one
            own = dae and not bool(original.overrideMaterial)
            rgba = [float(c) for c in np.asarray(original.meshColor, dtype=float)[:4]]
            instances.append(
                {
                    "path": f"/meshcat/{node}",
                    "joint": f"/meshcat/{joints[j]}",
                    "matrix": [float(v) for v in T.T.reshape(-1)],  # column-major
                    "mesh": mesh_id,
                    "colour": None if own else rgba,
                    "tint": None if colour is None else [*colour, float(robot.tint)],
                }
            )
            continue
        rec[node].set_transform(T)
        viz.getViewerNodeName = lambda _go, _kind, node=node: node
        viz.loadViewerGeometryObject(go, pin.GeometryType.VISUAL)
        if colour is not None and dae:
            # Collada meshes keep their materials; the viewer's "color" repaints them
            rec[node].set_property("color", [float(c) for c in go.meshColor[:4]])
    return joints


def _joint_poses(
    model: Any, q_frames: np.ndarray, joints: Sequence[int]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(positions (F, 3), quaternions (F, 4) x y z w) of each joint frame, world, per frame."""
    import pinocchio as pin

    data = model.createData()
    pos = np.zeros((len(joints), len(q_frames), 3))
    quat = np.zeros((len(joints), len(q_frames), 4))
    quat[..., 3] = 1.0
    for k, q in enumerate(q_frames):
        pin.forwardKinematics(model, data, q)
        for i, j in enumerate(joints):
            M = data.oMi[j]
            pos[i, k] = M.translation
            quat[i, k] = pin.Quaternion(M.rotation).coeffs()
    # one sign per quaternion from frame to frame (q and -q are one rotation)
    flip = np.cumprod(np.where(np.sum(quat[:, 1:] * quat[:, :-1], axis=2) < 0, -1.0, 1.0), axis=1)
    quat[:, 1:] *= flip[..., None]
    return [(pos[i], quat[i]) for i in range(len(joints))]


def quantised_track(path: str, pos: np.ndarray, quat: np.ndarray, store: MeshStore) -> dict:
    """One node's motion for the page: positions as uint16 on their range (a step of 1/65535
    of the distance covered: 0.15 mm over 10 m), unit quaternions as int16 (1/32767), one key
    per frame, in ``store``'s buffer.

    ``path``: the node's scene path; ``pos`` (F, 3) [m] and ``quat`` (F, 4) (x, y, z, w)
    its world pose per frame.
    """
    return {"path": path, "position": store.add_quantised(pos), "quaternion": store.add_unit(quat)}


def _as_list(scenes: ReplayRobot | Sequence[ReplayRobot]) -> list[ReplayRobot]:
    robots = [scenes] if isinstance(scenes, ReplayRobot) else list(scenes)
    if not robots:
        raise ValueError("nothing to replay: no ReplayRobot given")
    for r in robots:
        if not isinstance(r, ReplayRobot):
            raise TypeError(f"expected ReplayRobot, got {type(r).__name__}")
    return robots


def _assign_colours(robots: list[ReplayRobot]) -> list[tuple[float, float, float] | None]:
    """Robots without a colour get the palette's, never the reference path's green."""
    if len(robots) == 1:
        return [robots[0].colour]
    palette = [to_rgb(controller_colour(r.label)) for r in robots]
    palette += [to_rgb(c) for c in CYCLE]
    taken = {r.colour for r in robots if r.colour is not None}
    ordered = list(dict.fromkeys(palette))
    free = iter([c for c in ordered if c not in taken] + ordered * len(robots))
    return [r.colour if r.colour is not None else next(free) for r in robots]


def _slug(label: str, used: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_-]+", "_", label.strip()).strip("_") or "robot"
    slug, k = base, 1
    while slug in used:
        k += 1
        slug = f"{base}_{k}"
    used.add(slug)
    return slug


def _xy(a: Any, n: int, name: str, label: str) -> np.ndarray | None:
    if a is None:
        return None
    arr = np.asarray(a, dtype=float)
    if arr.shape != (n, 2):
        raise ValueError(f"{label}: {name} has shape {arr.shape}, expected ({n}, 2)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label}: {name} contains non-finite values")
    return arr


def _grow(lo: np.ndarray, hi: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    return np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))


def _quat_to_matrix(xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(v) for v in xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _ee_line(rec: CommandRecorder, path: str, points: np.ndarray) -> None:
    """An end-effector reference path ``points`` (k, 3) [m], drawn as a line at ``path``."""
    import meshcat.geometry as g

    geometry = g.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32))
    material = g.LineBasicMaterial(color=colour_int(REFERENCE_COLOUR), linewidth=2)
    rec[path].set_object(g.Line(geometry, material))


def _trail(
    rec: CommandRecorder, root: str, pts: np.ndarray, rgb: Sequence[float], store: MeshStore
) -> dict[str, Any] | None:
    """The driven path ``pts`` (one point per frame) as one ribbon at ``root``, and for the
    page the count of its indices to draw at each frame (it grows as the robot drives)."""
    geom = ribbon_geometry(pts, 0.02, TRAIL_Z)
    if geom is None:
        return None
    rec[root].set_object(geom, flat_material(rgb))
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9  # as ribbon_geometry
    counts = 6 * np.maximum(np.cumsum(keep) - 1, 0)  # two triangles per segment driven
    return {"path": f"/meshcat/{root}", **store.add_array(counts.astype("<u4"))}


def _script_safe(text: str) -> str:
    """Make text safe inside a ``<script>`` element (no early ``</script>``)."""
    return re.sub(r"</(script)", r"<\\/\1", text, flags=re.IGNORECASE).replace("<!--", "<\\!--")


_LOADER_JS = r"""
(function () {
  "use strict";
  var status = {ready: false, applied: 0, errors: [], time: 0, marks: {start: performance.now()}};
  window.__mmctrl = status;
  window.__mmctrl_ready = false;
  var config = JSON.parse(document.getElementById("mmctrl-config").textContent);
  var pane = document.getElementById("meshcat-pane");
  status.marks.config = performance.now();
  // A software renderer (headless Chromium's SwiftShader, Mesa's llvmpipe) draws without
  // multisampling: its 4x antialiasing costs every frame, the first one most.
  var software = (function () {
    try {
      var gl = document.createElement("canvas").getContext("webgl");
      var info = gl && gl.getExtension("WEBGL_debug_renderer_info");
      var name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : "";
      var lose = gl && gl.getExtension("WEBGL_lose_context");
      if (lose) { lose.loseContext(); }
      return /swiftshader|llvmpipe|softpipe|software/i.test(name);
    } catch (err) { return false; }
  })();
  status.software = software;
  var getContext = HTMLCanvasElement.prototype.getContext;
  if (software) {
    HTMLCanvasElement.prototype.getContext = function (kind, attributes) {
      if (String(kind).indexOf("webgl") === 0) {
        attributes = Object.assign({}, attributes || {}, {antialias: false});
      }
      return getContext.call(this, kind, attributes);
    };
  }
  var viewer = new MeshCat.Viewer(pane);
  HTMLCanvasElement.prototype.getContext = getContext;
  status.marks.viewer = performance.now();
  status.viewer = viewer;
  window.viewer = viewer;

  function bytesOf(b64) {
    var bin = atob(b64);
    var out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) { out[i] = bin.charCodeAt(i); }
    return out;
  }

  // The meshes, each stored once: one geometry per part and one texture per image, shared by
  // every robot's link that shows it; then the robots' motion, dequantised, joins the
  // commands' animation.
  var THREE = MeshCat.THREE;
  var scene = config.scene || {};
  var blob = scene.blob ? bytesOf(scene.blob).buffer : new ArrayBuffer(0);
  var TYPES = {u1: Uint8Array, i1: Int8Array, u2: Uint16Array, i2: Int16Array,
               u4: Uint32Array, f4: Float32Array};
  function view(seg) { return new TYPES[seg.type](blob, seg.offset, seg.count); }
  function dequantised(seg) {
    var q = view(seg), out = new Float32Array(q.length), k = seg.size;
    for (var i = 0; i < q.length; i++) { out[i] = seg.lo[i % k] + q[i] * seg.step[i % k]; }
    return out;
  }
  function splitPath(p) { return p.split("/").filter(function (x) { return x.length > 0; }); }
  var loaded = 0;
  var textures = (scene.images || []).map(function (uri) {
    var image = new Image();
    var texture = new THREE.Texture(image);
    texture.wrapS = texture.wrapT = THREE.RepeatWrapping;
    if (THREE.SRGBColorSpace) { texture.colorSpace = THREE.SRGBColorSpace; }
    image.onload = function () {
      texture.needsUpdate = true;
      if (++loaded === scene.images.length) { viewer.set_dirty(); }  // one redraw for all
    };
    image.src = uri;
    return texture;
  });
  var geometries = (scene.meshes || []).map(function (mesh) {
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(dequantised(mesh.position), 3));
    g.setAttribute("normal", new THREE.BufferAttribute(view(mesh.normal), 3, true));
    if (mesh.uv) { g.setAttribute("uv", new THREE.BufferAttribute(dequantised(mesh.uv), 2)); }
    g.setIndex(new THREE.BufferAttribute(view(mesh.index), 1));
    mesh.groups.forEach(function (group, k) { g.addGroup(group.start, group.count, k); });
    g.computeBoundingSphere();
    return g;
  });
  var materials = {};
  function material(group, inst) {
    var rgba = inst.colour || group.colour, tint = inst.tint;
    var rgb = [rgba[0], rgba[1], rgba[2]];
    if (tint) { rgb = rgb.map(function (c, i) { return (1 - tint[3]) * c + tint[3] * tint[i]; }); }
    var image = group.image === undefined ? -1 : group.image;
    var key = rgb.join() + "/" + rgba[3] + "/" + image;
    if (!materials[key]) {
      var m = new THREE.MeshPhongMaterial({color: new THREE.Color(rgb[0], rgb[1], rgb[2])});
      if (image >= 0) { m.map = textures[image]; }
      if (rgba[3] < 1) { m.transparent = true; m.opacity = rgba[3]; }
      materials[key] = m;
    }
    return materials[key];
  }
  // Each instance hangs on its joint's node as a plain three.js mesh (no scene-tree node, so
  // no control-panel entry of its own: the joint's "visible" box shows and hides it).
  (scene.instances || []).forEach(function (inst) {
    try {
      var mesh = scene.meshes[inst.mesh];
      var object = new THREE.Mesh(geometries[inst.mesh], mesh.groups.map(function (group) {
        return material(group, inst);
      }));
      object.name = inst.path.split("/").pop();
      object.matrix.fromArray(inst.matrix);
      object.matrix.decompose(object.position, object.quaternion, object.scale);
      object.castShadow = object.receiveShadow = true;
      viewer.scene_tree.find(splitPath(inst.joint)).object.add(object);
    } catch (err) {
      status.errors.push(String(err));
    }
  });
  status.marks.meshes = performance.now();
  // The key times (frame numbers): one array per track. three.js keeps a Float32Array it is
  // given and scales it in place by 1 / fps, so two tracks sharing one would be scaled twice
  // (the motion over in 1 / fps of its time, the robot then still at its last pose).
  function frameTimes() {
    var times = new Float32Array(scene.frames);
    for (var i = 0; i < times.length; i++) { times[i] = i; }
    return times;
  }
  var motion = (scene.tracks || []).map(function (track) {
    var quat = view(track.quaternion), q = new Float32Array(quat.length);
    for (var k = 0; k < quat.length; k++) { q[k] = quat[k] / 32767; }
    return {path: track.path, clip: {fps: scene.fps, name: "default", tracks: [
      {name: ".position", type: "vector3", times: frameTimes(),
       values: dequantised(track.position)},
      {name: ".quaternion", type: "quaternion", times: frameTimes(), values: q}]}};
  });
  var meshcatHandle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type === "set_animation" && motion.length) {
      cmd.animations = motion.concat(cmd.animations || []);
      motion = [];
    }
    meshcatHandle(cmd);
  };

  // Apply every command now, in order, synchronously; the animation comes last.
  var lines = document.getElementById("mmctrl-commands").textContent.split("\n");
  for (var i = 0; i < lines.length; i++) {
    var line = lines[i].trim();
    if (!line) { continue; }
    try {
      viewer.handle_command_bytearray(bytesOf(line));
      status.applied++;
    } catch (err) {
      status.errors.push(String(err));
      if (window.console) { console.error("mmctrl replay: command", i, "failed:", err); }
    }
  }

  // The trails: each one ribbon, drawn up to the frame shown.
  var trails = (scene.trails || []).map(function (trail) {
    var node = viewer.scene_tree.find(splitPath(trail.path).concat(["<object>"]));
    var geometry = node.object && node.object.geometry;
    if (!geometry) { status.errors.push("no trail at " + trail.path); }
    return {geometry: geometry, counts: view(trail)};
  });
  function showTrails(t) {
    var k = Math.max(0, Math.round(t * (scene.fps || 0)));
    trails.forEach(function (trail) {
      if (trail.geometry && trail.counts.length) {
        trail.geometry.setDrawRange(0, trail.counts[Math.min(k, trail.counts.length - 1)]);
      }
    });
  }
  showTrails(0);

  // Robots sharing a path: see-through, and pulled toward the camera so none z-fights.
  (config.layers || []).forEach(function (layer) {
    var node = viewer.scene_tree.find(layer.path);
    if (!node || !node.object) { return; }
    node.object.traverse(function (o) {
      var mats = !o.material ? [] : (Array.isArray(o.material) ? o.material : [o.material]);
      mats.forEach(function (m) {
        m.polygonOffset = true;
        m.polygonOffsetFactor = -layer.rank;
        m.polygonOffsetUnits = -4 * layer.rank;
        if (layer.opacity < 1) {
          m.transparent = true;
          m.opacity = Math.min(m.opacity, layer.opacity);
        }
        m.needsUpdate = true;
      });
    });
  });

  var cam = config.camera || {};
  if (cam.target && cam.position && viewer.controls) {
    viewer.controls.target.set(cam.target[0], cam.target[2], -cam.target[1]);
    viewer.camera.position.set(cam.position[0], cam.position[2], -cam.position[1]);
    viewer.controls.update();
  }
  if (config.controls_open && viewer.gui) {
    viewer.gui.open();
    var folders = viewer.gui.__folders || {};
    ["Scene", "Save / Load / Capture"].forEach(function (name) {
      if (folders[name]) { folders[name].close(); }
    });
  }

  // meshcat rewinds to t = 0 when a run ends; hold the last frame instead, and let "play"
  // start over from a finished run, or go on from wherever the scrubber was left.
  var animator = viewer.animator;
  function allPaused() {
    return animator.actions.length > 0 && animator.actions.every(function (a) { return a.paused; });
  }
  animator.update = function () {
    if (!this.playing) { return; }
    this.mixer.update(this.clock.getDelta());
    this.viewer.set_dirty();
    var t = 0;
    this.actions.forEach(function (a) { t = Math.max(t, a.time); });
    this.display_progress(this.duration ? t : 0);
    if (allPaused()) { this.pause(); }
  };
  var meshcatPlay = animator.play.bind(animator);
  animator.play = function () {
    if (allPaused()) { this.reset(); }
    meshcatPlay();
  };
  var meshcatSeek = animator.seek.bind(animator);
  animator.seek = function (t) {
    meshcatSeek(t);
    this.actions.forEach(function (a) { a.paused = false; });
    this.display_progress(Math.max(0, Math.min(config.duration, Number(t))));
  };

  var timeEl = document.getElementById("mmctrl-time");
  function showTime(t) {
    if (timeEl) { timeEl.textContent = "t = " + (config.t0 + t).toFixed(2) + " s"; }
  }
  function seek(t) {
    var a = viewer.animator;
    t = Math.max(0, Math.min(config.duration, Number(t)));
    a.pause();
    a.seek(t);
    a.display_progress(t);
    viewer.set_dirty();
    status.time = t;
    showTime(t);
    return t;
  }
  function hashTime() {
    var m = /(?:^#|[#&])t=([-+0-9.eE]+)/.exec(window.location.hash || "");
    if (!m) { return null; }
    var t = parseFloat(m[1]);
    return isFinite(t) ? t : null;
  }
  status.seek = seek;
  var start = hashTime();
  if (start !== null) { seek(start); } else if (!config.autoplay) { seek(0); }
  window.addEventListener("hashchange", function () {
    var t = hashTime();
    if (t !== null) { seek(t); }
  });
  var shown = null;
  (function tick() {
    if (animator.time !== shown) {
      shown = animator.time;
      showTime(shown);
      showTrails(shown);
      viewer.set_dirty();
    }
    window.requestAnimationFrame(tick);
  })();

  status.applied_ms = performance.now();
  status.marks.applied = status.applied_ms;
  try {
    viewer.render();
    // wait for the drawing itself (WebGL runs behind the script): read one pixel back
    var gl = viewer.renderer.getContext();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  } catch (err) { status.errors.push(String(err)); }
  status.first_frame_ms = performance.now();
  status.ready = true;
  window.__mmctrl_ready = true;
  document.body.setAttribute("data-mmctrl-ready", "1");
  document.body.setAttribute("data-mmctrl-applied", String(status.applied));
  document.body.setAttribute("data-mmctrl-errors", String(status.errors.length));
  document.body.setAttribute("data-mmctrl-applied-ms", status.applied_ms.toFixed(0));
  document.body.setAttribute("data-mmctrl-first-frame-ms", status.first_frame_ms.toFixed(0));
  document.body.setAttribute("data-mmctrl-marks", JSON.stringify(status.marks));
  document.body.setAttribute("data-mmctrl-software", software ? "1" : "0");
  var attributes = viewer.renderer.getContext().getContextAttributes() || {};
  document.body.setAttribute("data-mmctrl-antialias", attributes.antialias ? "1" : "0");
})();
"""

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#mmctrl-legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 10px;
  background: rgba(20, 20, 20, 0.65); color: #eee; font-size: 13px; border-radius: 4px;
  pointer-events: none; z-index: 10; }}
#mmctrl-legend .title {{ font-weight: bold; margin-bottom: 4px; }}
#mmctrl-legend .row {{ line-height: 18px; white-space: nowrap; }}
#mmctrl-legend .sw {{ display: inline-block; width: 12px; height: 12px; margin-right: 6px;
  vertical-align: -1px; border: 1px solid #ccc; }}
#mmctrl-time {{ margin-top: 4px; font-family: monospace; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="mmctrl-legend"><div class="title">{title}</div>
{legend}
<div id="mmctrl-time"></div></div>
<script type="application/json" id="mmctrl-config">{config}</script>
<script type="text/plain" id="mmctrl-commands">
{commands}
</script>
<script>
/* meshcat's bundled viewer (MIT licence), inlined from the meshcat Python package */
{viewer_js}
</script>
<script>{loader}</script>
</body>
</html>
"""
