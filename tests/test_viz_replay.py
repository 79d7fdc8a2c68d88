"""Replays: command recording, the self-contained HTML file, and what a browser shows."""

from __future__ import annotations

import base64
import re
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

try:
    from conftest_viz import (
        OFFLINE_FLAGS,
        PROBE_RGB,
        centroid,
        circle_trajectory,
        colour_mask,
        load_mesh_robot,
        load_mini_robot,
        red_mask,
        run_chromium,
        screenshot,
    )
except ImportError:  # tests/ imported as a package
    from tests.conftest_viz import (  # type: ignore[no-redef]
        OFFLINE_FLAGS,
        PROBE_RGB,
        centroid,
        circle_trajectory,
        colour_mask,
        load_mesh_robot,
        load_mini_robot,
        red_mask,
        run_chromium,
        screenshot,
    )

pytest.importorskip("meshcat")
pin = pytest.importorskip("pinocchio")

from mmctrl.viz.recorder import CommandRecorder, order_commands  # noqa: E402
from mmctrl.viz.replay import (  # noqa: E402
    ReplayRobot,
    build_replay,
    frame_indices,
    write_replay,
)

MAGENTA = (0.8, 0.1, 0.8)


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory):
    return load_mini_robot(tmp_path_factory.mktemp("mini_robot"))


@pytest.fixture(scope="module")
def long_run(robot):
    """20 s at 1 kHz: 20001 samples."""
    model, _ = robot
    return circle_trajectory(model, duration=20.0, rate_hz=1000.0)


@pytest.fixture(scope="module")
def replay_file(tmp_path_factory, robot, long_run) -> Path:
    model, visual = robot
    t, q, ref = long_run
    heading = np.arctan2(q[:, 3], q[:, 2])
    run = ReplayRobot(
        "probe", model, visual, t, q, colour=PROBE_RGB, tint=1.0, reference_xy=ref,
        cart_xy=ref, cart_heading=heading,
    )  # fmt: skip
    out = tmp_path_factory.mktemp("replay") / "replay.html"
    start = time.perf_counter()
    write_replay(out, [run], fps=30.0, title="probe run")
    elapsed = time.perf_counter() - start
    print(f"\nreplay of 20001 samples: {out.stat().st_size / 1e6:.2f} MB in {elapsed:.2f} s")
    return out


def _decoded_commands(page: str) -> list[dict]:
    import umsgpack

    m = re.search(r'<script type="text/plain" id="mmctrl-commands">(.*?)</script>', page, re.S)
    assert m, "no command block in the page"
    lines = [ln for ln in m.group(1).split("\n") if ln.strip()]
    return [umsgpack.unpackb(base64.b64decode(ln)) for ln in lines]


def _scene_of(page: str) -> dict:
    """The page's scene: meshes stored once, their instances, the robots' motion."""
    import json

    m = re.search(r'<script type="application/json" id="mmctrl-config">(.*?)</script>', page, re.S)
    assert m, "no config in the page"
    return json.loads(m.group(1))["scene"]


class _ResourceScan(HTMLParser):
    """Collects attributes that make a browser load something, and the style text."""

    LOADING = {"src", "href", "srcset", "data", "poster", "action", "formaction", "background"}

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []
        self.styles: list[str] = []
        self.tags: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for name, value in attrs:
            if name in self.LOADING and value:
                self.urls.append(value)
            if name == "style" and value:
                self.styles.append(value)
            if tag == "meta" and name == "content" and value and "url=" in value.lower():
                self.urls.append(value)
        self._in_style = tag == "style"

    def handle_endtag(self, tag):
        self._in_style = False

    def handle_data(self, data):
        if self._in_style:
            self.styles.append(data)


# -- recording ------------------------------------------------------------------------------


def test_recorder_drives_pinocchio_visualizer(robot):
    from pinocchio.visualize import MeshcatVisualizer

    model, visual = robot
    rec = CommandRecorder()
    viz = MeshcatVisualizer(model, None, visual)
    viz.initViewer(viewer=rec)
    viz.loadViewerModel(rootNodeName="demo")
    viz.display(pin.neutral(model))
    types = [c["type"] for c in rec.commands]
    objects = [c["path"] for c in rec.commands if c["type"] == "set_object"]
    assert len(objects) == len(visual.geometryObjects)
    assert all(p.startswith("/meshcat/demo/visuals/") for p in objects)
    # loading came before placing, and every command is a lowered meshcat dict
    assert types.index("set_object") < types.index("set_transform")
    assert all(isinstance(c, dict) and "path" in c for c in rec.commands)
    # a view shares the recording; a leading "/" restarts at the root
    rec["/Background"].set_property("visible", False)
    assert rec.commands[-1]["path"] == "/Background"
    # msgpack round trip of what the page will decode
    import umsgpack

    for blob, cmd in zip(rec.packed(single_precision=False), rec.ordered_commands(), strict=True):
        assert umsgpack.unpackb(blob)["type"] == cmd["type"]


def test_animation_is_ordered_last():
    cmds = [
        {"type": "set_animation", "path": ""},
        {"type": "set_object", "path": "/a"},
        {"type": "set_transform", "path": "/a"},
    ]
    assert [c["type"] for c in order_commands(cmds)] == [
        "set_object",
        "set_transform",
        "set_animation",
    ]


def test_frame_indices_pick_nearest_sample():
    t = np.array([0.0, 0.1, 0.2, 0.35])
    idx = frame_indices(t, np.array([-1.0, 0.0, 0.04, 0.06, 0.3, 0.5]))
    assert idx.tolist() == [0, 0, 0, 1, 3, 3]
    assert frame_indices(np.array([2.0]), np.array([0.0, 5.0])).tolist() == [0, 0]


def test_replay_robot_validates_shapes(robot, long_run):
    model, visual = robot
    t, q, ref = long_run
    with pytest.raises(ValueError, match="q has shape"):
        ReplayRobot("x", model, visual, t, q[:, :-1])
    with pytest.raises(ValueError, match="reference_xy"):
        ReplayRobot("x", model, visual, t, q, reference_xy=ref[:-1])
    with pytest.raises(ValueError, match="non-decreasing"):
        ReplayRobot("x", model, visual, t[::-1], q)
    with pytest.raises(ValueError, match="colour"):
        ReplayRobot("x", model, visual, t, q, colour=(2.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="nothing to replay"):
        build_replay([])


def test_the_removed_trail_chunk_keyword_is_refused_by_name(robot, tmp_path):
    """``trail_chunk_s`` was accepted and ignored (the trail is one ribbon): a caller
    passing it is told, by name, rather than getting a replay that ignores it."""
    model, visual = robot
    t, q, _ = circle_trajectory(model, duration=0.2, rate_hz=50.0)
    run = ReplayRobot("x", model, visual, t, q)
    with pytest.raises(TypeError, match="trail_chunk_s"):
        build_replay([run], fps=10.0, trail_chunk_s=0.25)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="trail_chunk_s"):
        write_replay(tmp_path / "r.html", [run], trail_chunk_s=0.25)  # type: ignore[call-arg]
    assert not (tmp_path / "r.html").exists()


def test_comparison_assigns_distinct_colours_and_legend(robot):
    model, visual = robot
    t, q, ref = circle_trajectory(model, duration=2.0, rate_hz=200.0)
    _, q2, _ = circle_trajectory(model, duration=2.0, rate_hz=200.0, phase=0.3)
    runs = [
        ReplayRobot("PD", model, visual, t, q, reference_xy=ref),
        ReplayRobot("PD", model, visual, t, q2),  # same label: still two robots
        ReplayRobot("SMNN", model, visual, t, q, colour="#ff00ff", offset_xy=(0.0, 3.0)),
    ]
    build = build_replay(runs, fps=10.0)
    labels = [label for label, _ in build.legend]
    colours = [c for _, c in build.legend[:3]]
    assert labels[:2] == ["PD", "PD"] and labels[2].startswith("SMNN")
    assert len(set(colours)) == 3 and colours[2] == "#ff00ff"
    assert "reference path" in labels
    roots = {c["path"].split("/")[3] for c in build.recorder.commands if c["type"] == "set_object"}
    assert roots == {"PD", "PD_2", "SMNN"}
    assert build.n_frames == 21 and build.duration == pytest.approx(2.0)


# -- the HTML file ----------------------------------------------------------------------------


def test_replay_file_is_self_contained_and_small(replay_file: Path, long_run):
    size = replay_file.stat().st_size
    print(f"\nreplay size for a 20 s, 1 kHz run: {size / 1e6:.2f} MB")
    assert size < 20e6
    page = replay_file.read_text(encoding="utf-8")

    scan = _ResourceScan()
    scan.feed(page)
    assert scan.tags.count("script") == 4
    remote = [u for u in scan.urls if re.match(r"\s*(https?:)?//", u, re.I)]
    assert not remote, f"remote resources: {remote}"
    assert not re.search(r"url\(\s*['\"]?\s*(https?:)?//", " ".join(scan.styles), re.I)
    assert not re.search(r"@import", " ".join(scan.styles), re.I)
    # Raw greps over the whole file, main.min.js included.
    for pattern in (
        r"""<(script|link|img|iframe)\b[^>]*\b(src|href)\s*=\s*["']?\s*(https?:)?//""",
        r"""\bimport\b[^;'"]{0,200}\bfrom\s*["']https?:""",
        r"""\bimport\s*\(\s*["']https?:""",
        r"""importScripts\s*\(\s*["']https?:""",
        r"""url\(\s*["']?https?:""",
    ):
        assert not re.search(pattern, page, re.I), pattern

    cmds = _decoded_commands(page)
    types = [c["type"] for c in cmds]
    assert types[-1] == "set_animation" and types.count("set_animation") == 1
    created = [c["path"] for c in cmds if c["type"] == "set_object"]
    animated = [a["path"] for a in cmds[-1]["animations"]]
    assert len(animated) >= 1  # the cart
    for path in animated:
        assert any(p == path or p.startswith(path + "/") for p in created), path
    # the robot moves by its joints: one track per joint carrying geometry (the planar root,
    # two wheels, two arm joints), 20 s at 30 fps: 601 frames, quantised in the page's buffer
    t, _, _ = long_run
    scene = _scene_of(page)
    placed = {c["path"] for c in cmds if c["type"] == "set_transform"}
    paths = [track["path"] for track in scene["tracks"]]
    assert len(paths) == 5 and set(paths) <= placed
    assert scene["frames"] == 601 and scene["fps"] == 30.0
    assert (scene["frames"] - 1) / scene["fps"] == pytest.approx(t[-1])
    # the trail: one ribbon, drawn up to each frame (two triangles per segment driven)
    (trail,) = scene["trails"]
    assert trail["path"] in created and trail["type"] == "u4" and trail["count"] == 601
    blob = base64.b64decode(scene["blob"])
    counts = np.frombuffer(blob, "<u4", trail["count"], trail["offset"])
    assert counts[0] == 0 and np.all(np.diff(counts.astype(int)) >= 0) and counts[-1] == 6 * 600
    for track in scene["tracks"]:
        assert track["position"]["type"] == "u2" and track["position"]["count"] == 601 * 3
        assert track["quaternion"]["type"] == "i2" and track["quaternion"]["count"] == 601 * 4


def test_import_of_mmctrl_viz_is_lazy():
    code = (
        "import sys, mmctrl, mmctrl.viz; "
        "assert 'meshcat' not in sys.modules, 'meshcat imported'; "
        "assert 'pinocchio.visualize' not in sys.modules; "
        "print(mmctrl.viz.write_replay.__name__)"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=60,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "write_replay"


# -- in a real browser ------------------------------------------------------------------------


def test_replay_renders_offline_with_all_commands_applied(replay_file: Path):
    dom = run_chromium(
        f"{replay_file.as_uri()}#t=5", ["--dump-dom"], extra=OFFLINE_FLAGS
    ).stdout  # fmt: skip
    body = re.search(r"<body[^>]*>", dom)
    assert body, "no body in the dumped DOM"
    attrs = dict(re.findall(r'(data-mmctrl-[a-z]+)="([^"]*)"', body.group(0)))
    assert attrs.get("data-mmctrl-ready") == "1", body.group(0)
    assert attrs.get("data-mmctrl-errors") == "0", body.group(0)
    n_cmds = len(_decoded_commands(replay_file.read_text(encoding="utf-8")))
    assert int(attrs["data-mmctrl-applied"]) == n_cmds


def test_replay_shows_robot_moving(replay_file: Path, tmp_path: Path):
    early = screenshot(f"{replay_file.as_uri()}#t=0", tmp_path / "t0.png", extra=OFFLINE_FLAGS)
    late = screenshot(f"{replay_file.as_uri()}#t=15", tmp_path / "t15.png", extra=OFFLINE_FLAGS)
    m0, m1 = red_mask(early), red_mask(late)
    print(f"\nprobe-red pixels: t=0 {m0.sum()}, t=15 {m1.sum()}")
    assert m0.sum() > 400 and m1.sum() > 400, "robot not visible"
    shift = float(np.linalg.norm(centroid(m0) - centroid(m1)))
    print(f"robot centroid moved {shift:.0f} px")
    assert shift > 60.0
    # the trail grows: at t=0 none of it, at t=15 a long pinkish ribbon
    assert not np.array_equal(early, late)


def test_comparison_replay_shows_both_robots(robot, tmp_path: Path):
    model, visual = robot
    t, q, ref = circle_trajectory(model, duration=6.0, rate_hz=500.0)
    _, q2, _ = circle_trajectory(model, duration=6.0, rate_hz=500.0, phase=-0.8)
    out = write_replay(
        tmp_path / "compare.html",
        [
            ReplayRobot("ctc", model, visual, t, q, colour=PROBE_RGB, tint=1.0, reference_xy=ref),
            ReplayRobot("hsmnn", model, visual, t, q2, colour=MAGENTA, tint=1.0),
        ],
        title="comparison",
    )
    page = out.read_text(encoding="utf-8")
    assert "ctc" in page and "hsmnn" in page
    img = screenshot(f"{out.as_uri()}#t=3", tmp_path / "cmp.png", extra=OFFLINE_FLAGS)
    red, magenta = red_mask(img), colour_mask(img, MAGENTA)
    print(f"\nred pixels {red.sum()}, magenta pixels {magenta.sum()}")
    assert red.sum() > 300 and magenta.sum() > 300
    assert np.linalg.norm(centroid(red) - centroid(magenta)) > 30.0


def test_mesh_robot_replay_stores_each_mesh_once_and_tints_every_robot(tmp_path: Path):
    model, visual = load_mesh_robot(tmp_path)
    t = np.linspace(0.0, 2.0, 201)
    q = np.zeros((t.size, model.nq))
    q[:, 0], q[:, 2] = t, 1.0
    runs = [
        ReplayRobot("a", model, visual, t, q),
        ReplayRobot("b", model, visual, t, q, offset_xy=(0.0, 1.0)),
        ReplayRobot("c", model, visual, t, q, offset_xy=(0.0, 2.0)),
    ]
    out = write_replay(tmp_path / "mesh.html", runs, fps=20.0)
    page = out.read_text(encoding="utf-8")
    cmds = _decoded_commands(page)
    scene = _scene_of(page)
    # one STL and one COLLADA file, three robots: two meshes stored, six instances of them
    assert [m["file"] for m in scene["meshes"]] == ["tet.stl", "tet.dae"]
    assert not [c for c in cmds if c["type"] == "set_object" and "/visuals/" in c["path"]]
    assert "<COLLADA" not in page and "solid tet" not in page  # no mesh text, binary only
    by_path = {i["path"]: i for i in scene["instances"]}
    assert len(by_path) == 6
    stl = by_path["/meshcat/mmctrl/a/visuals/root_joint/base_link_0"]
    dae = by_path["/meshcat/mmctrl/a/visuals/root_joint/base_link_1"]
    assert stl["mesh"] == 0 and dae["mesh"] == 1
    assert stl["colour"] == pytest.approx([0.5, 0.5, 0.5, 1.0])  # the URDF's material
    assert dae["colour"] is None  # no URDF material: the file's own (red)
    assert scene["meshes"][1]["groups"][0]["colour"][:3] == pytest.approx(
        [0.9, 0.1, 0.1], abs=1 / 255
    )
    tints = {i["path"].split("/")[3]: tuple(i["tint"]) for i in scene["instances"]}
    assert len(set(tints.values())) == 3  # each robot its own colour
    # the x2 mesh scale is in the geometry's placement below its joint's animated node
    assert stl["joint"] == "/meshcat/mmctrl/a/visuals/root_joint"
    assert stl["joint"] in {track["path"] for track in scene["tracks"]}
    T = np.array(stl["matrix"]).reshape(4, 4).T  # column-major, as three.js reads it
    assert np.linalg.norm(T[:3, :3], axis=0) == pytest.approx([2.0, 2.0, 2.0])
    # the tetrahedron: 4 triangles per file, quantised positions on its bounding box
    part = scene["meshes"][0]
    assert part["position"]["type"] == "u2" and part["index"]["count"] == 12
    blob = base64.b64decode(scene["blob"])
    seg = part["position"]
    xyz = np.frombuffer(blob, "<u2", seg["count"], seg["offset"]).reshape(-1, 3)
    xyz = np.asarray(seg["lo"]) + xyz * np.asarray(seg["step"])
    assert xyz.min(axis=0) == pytest.approx([0, 0, 0], abs=1e-6)
    assert xyz.max(axis=0) == pytest.approx([0.2, 0.2, 0.2], abs=1e-6)
    dom = run_chromium(f"{out.as_uri()}#t=1", ["--dump-dom"], extra=OFFLINE_FLAGS).stdout
    assert 'data-mmctrl-ready="1"' in dom and 'data-mmctrl-errors="0"' in dom


def test_autoplay_runs_to_the_end_and_holds_the_last_frame(robot, tmp_path: Path):
    model, visual = robot
    t, q, _ = circle_trajectory(model, duration=2.0, rate_hz=100.0)
    out = write_replay(
        tmp_path / "short.html",
        ReplayRobot("a", model, visual, t, q, colour=PROBE_RGB, tint=1.0),
        controls_open=False,
    )
    # 3 s of virtual time: the 2 s run has played through. meshcat itself would rewind to
    # t = 0 (the start is 2.1 m away from the end: hundreds of pixels).
    played = red_mask(screenshot(out.as_uri(), tmp_path / "played.png", budget_ms=3000))
    end = red_mask(screenshot(f"{out.as_uri()}#t=2", tmp_path / "end.png"))
    assert played.sum() > 300
    assert np.linalg.norm(centroid(played) - centroid(end)) < 3.0


def test_robots_on_one_path_are_layered_not_z_fighting(robot, tmp_path: Path):
    """Two robots 0.3 mm apart: without layering their faces interleave in stripes of both
    colours; with it, the second is see-through and drawn over the first everywhere."""
    from mmctrl.viz.replay import SHARED_PATH_OPACITY

    model, visual = robot
    t, q, ref = circle_trajectory(model, duration=6.0, rate_hz=100.0)
    nudge = np.zeros(q.shape[1])
    nudge[:2] = (3e-4, 2e-4)
    runs = [
        ReplayRobot("a", model, visual, t, q, colour=PROBE_RGB, tint=1.0, reference_xy=ref),
        ReplayRobot("b", model, visual, t, q + nudge, colour=MAGENTA, tint=1.0),
        ReplayRobot("c", model, visual, t, q, colour="#00ffff", offset_xy=(0.0, 3.0)),
    ]
    build = build_replay(runs, fps=10.0)
    assert [(ly["path"][2:], ly["opacity"], ly["rank"]) for ly in build.layers] == [
        (["b", "visuals"], SHARED_PATH_OPACITY, 1),
        (["b", "overlays"], 1.0, 1),
    ]  # "c" is shown elsewhere: nothing to layer
    out = write_replay(tmp_path / "same-path.html", runs[:2], fps=10.0)
    img = screenshot(f"{out.as_uri()}#t=3", tmp_path / "same.png", extra=OFFLINE_FLAGS)
    scene = img.copy()
    scene[:, 550:] = 0  # meshcat's control panel has reddish bars
    red, magenta = red_mask(scene), colour_mask(scene, MAGENTA)
    blend_rgb = tuple(
        (1 - SHARED_PATH_OPACITY) * a + SHARED_PATH_OPACITY * b
        for a, b in zip(PROBE_RGB, MAGENTA, strict=True)
    )
    blended = colour_mask(scene, blend_rgb)
    print(f"\nred {red.sum()}, magenta {magenta.sum()}, blend {blended.sum()} pixels")
    # Unlayered, this scene is about 1300 red and 1200 magenta pixels in stripes, no blend.
    assert blended.sum() > 500
    assert red.sum() < 60, "the first robot shows through the second in stripes"
    assert magenta.sum() < 0.2 * blended.sum()


# -- a primitive-geometry robot (boxes, cylinders, spheres: meshcat's own objects) ----------


@pytest.fixture(scope="module")
def dual_arm_run():
    """The bundled dual-arm robot (urdf/, primitives only) for 3 s at 100 Hz: the base drives
    0.5 m/s along x, the arms swing, and a reference cart runs ahead (its clip, recorded as
    meshcat commands, lasts the whole run)."""
    from mmctrl.model.robot import load_robot

    robot = load_robot("dual-arm")
    model = robot.model
    t = np.linspace(0.0, 3.0, 301)
    q = np.tile(pin.neutral(model), (t.size, 1))
    q[:, 0], q[:, 1] = 0.5 * t, 0.1 * t
    for name in ("left_arm_joint1", "right_arm_joint2"):
        q[:, model.idx_qs[model.getJointId(name)]] = 0.6 * np.sin(2.0 * t)
    cart = np.column_stack([0.5 * t + 0.2, 0.1 * t])
    return robot, t, q, cart


def _dual_arm_replays(dual_arm_run) -> list[ReplayRobot]:
    robot, t, q, cart = dual_arm_run
    return [
        ReplayRobot(
            "probe", robot.model, robot.visual_model, t, q, colour=PROBE_RGB, tint=1.0,
            reference_xy=cart, cart_xy=cart,
        )
    ]  # fmt: skip


def test_primitive_robot_geometry_hangs_on_animated_nodes(dual_arm_run):
    """Every geometry of a primitive robot (meshcat objects, not stored meshes) lies below a
    node one of the robot's motion tracks animates."""
    import umsgpack

    build = build_replay(_dual_arm_replays(dual_arm_run), fps=30.0)
    animated = [tr["path"] for tr in build.scene["tracks"]]
    assert len(set(animated)) == len(animated)
    objects = [
        c["path"]
        for c in (umsgpack.unpackb(b) for b in build.recorder.packed())
        if c.get("type") == "set_object" and "/visuals/" in c.get("path", "")
    ]
    robot = dual_arm_run[0]
    assert len(objects) == len(robot.visual_model.geometryObjects)  # no stored meshes here
    for path in objects + [inst["path"] for inst in build.scene["instances"]]:
        assert any(path.startswith(node + "/") for node in animated), path
    for track in build.scene["tracks"]:
        assert track["position"]["count"] == 3 * build.n_frames
        assert track["quaternion"]["count"] == 4 * build.n_frames


_PROBE_JS = """<script>(function () {
  var a = window.viewer.animator;
  var out = a.actions.map(function (x) {
    return {name: x.getRoot().name, duration: x._clip.duration, time: x.time,
            position: x.getRoot().position.toArray()};
  });
  document.body.setAttribute("data-probe", JSON.stringify({duration: a.duration, actions: out}));
})();</script></body>"""


def test_primitive_robot_replay_moves_through_the_run(dual_arm_run, tmp_path: Path):
    """In Chromium the robot's animation lasts the whole run (each motion clip as long as the
    replay), its base is where the log puts it mid-run, and it is elsewhere at 1 s and 2 s.

    (Motion clips once lasted 1 / fps of the run: the robot then stood at its last pose.)"""
    import html
    import json

    _, t, q, _ = dual_arm_run
    out = write_replay(tmp_path / "dual-arm.html", _dual_arm_replays(dual_arm_run), fps=30.0)
    probe = tmp_path / "probe.html"
    probe.write_text(out.read_text(encoding="utf-8").replace("</body>", _PROBE_JS))
    dom = run_chromium(f"{probe.as_uri()}#t=1.5", ["--dump-dom"], extra=OFFLINE_FLAGS).stdout
    found = re.search(r'data-probe="([^"]*)"', dom)
    assert found, "the probe script did not run"
    state = json.loads(html.unescape(found.group(1)))
    assert state["duration"] == pytest.approx(3.0, abs=1e-3)
    assert len(state["actions"]) >= 7  # six moving joints, the root, the cart
    for action in state["actions"]:
        assert action["duration"] == pytest.approx(3.0, abs=1e-3), action
        assert action["time"] == pytest.approx(1.5, abs=1e-3), action
    (root,) = [a for a in state["actions"] if a["name"] == "root_joint"]
    k = int(np.argmin(np.abs(t - 1.5)))
    assert root["position"][:2] == pytest.approx(q[k, :2], abs=1e-3)

    early = red_mask(screenshot(f"{out.as_uri()}#t=1", tmp_path / "t1.png", extra=OFFLINE_FLAGS))
    late = red_mask(screenshot(f"{out.as_uri()}#t=2", tmp_path / "t2.png", extra=OFFLINE_FLAGS))
    assert early.sum() > 400 and late.sum() > 400, (early.sum(), late.sum())
    shift = float(np.linalg.norm(centroid(early) - centroid(late)))
    print(f"\ndual-arm robot centroid moved {shift:.0f} px from t=1 to t=2")
    assert shift > 20.0
