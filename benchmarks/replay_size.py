"""Replay benchmark: the size of a comparison replay and its first frame in headless Chromium.

For each robot, a comparison replay of ``--runs`` robots (one per controller, as ``mmctrl
compare --replay`` writes it) of a ``--duration`` s motion logged at ``--rate`` Hz: the
platform on a circle (each run a little out of phase), every other joint on a sinusoid
within its limits. The replay is written with :func:`mmctrl.viz.write_replay` at ``--fps``;
reported: the file's size, the time to write it, and the wall time of one headless Chromium
(``chromium --headless --no-sandbox``, software rendering, offline) that opens it, applies
every command and draws the first frame (``--dump-dom`` after the page says it is ready),
with the page's own times (commands applied, first frame drawn, from navigation start).

Robots (all with their meshes in example-robot-data, so no network is needed):

* ``anymal_c``: ANYmal C, 12 joints, textured COLLADA meshes (JPEG textures), on a planar
  root (a legged robot shown gliding: the replay draws what it is given);
* ``tiago``: TIAGo as mmctrl loads it (its defaults: casters, hand and head locked), STL
  meshes.

::

    python benchmarks/replay_size.py                 # table
    python benchmarks/replay_size.py --json          # one JSON object
    python benchmarks/replay_size.py --robots anymal_c --keep /tmp/replays
"""

from __future__ import annotations

import argparse
import html
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mmctrl.viz.chromium import CHROMIUM_FLAGS, OFFLINE_FLAGS  # noqa: E402

ROBOTS = ("anymal_c", "tiago")
CONTROLLERS = ("ctc", "smnn", "hsmnn")


def load_visual_robot(name: str) -> tuple[Any, Any, tuple[Path, ...]]:
    """``(model, visual_model, asset_roots)`` of an example-robot-data robot, planar root.

    ``tiago`` goes through :func:`mmctrl.load_robot` (its locked joints, its confined meshes);
    any other name is built by Pinocchio from its URDF with a planar root joint, its meshes
    read from its package folders.
    """
    if name == "tiago":
        from mmctrl import load_robot

        robot = load_robot("tiago", visuals=True)
        return robot.model, robot.visual_model, tuple(robot.asset_folders() or ())
    import pinocchio as pin

    from mmctrl.model.robots_erd import example_robot

    erd = example_robot(name)
    if erd is None:
        raise SystemExit(f"{name}: not an example-robot-data robot")
    model = pin.buildModelFromUrdf(str(erd.urdf), pin.JointModelPlanar())
    visual = pin.buildGeomFromUrdf(
        model, str(erd.urdf), pin.GeometryType.VISUAL, package_dirs=list(erd.package_dirs)
    )
    roots = tuple(Path(d).resolve() for d in erd.package_dirs)
    return model, visual, roots


def motion(model: Any, duration: float, rate: float, phase: float) -> tuple[Any, Any, Any]:
    """``t``, ``q`` and the reference path of one run (see the module docstring)."""
    import pinocchio as pin

    n = int(round(duration * rate)) + 1
    t = np.linspace(0.0, duration, n)
    th = 0.2 * t + phase
    q = np.tile(pin.neutral(model), (n, 1))
    q[:, 0], q[:, 1] = 1.5 * np.sin(th), 1.5 * (1.0 - np.cos(th))
    q[:, 2], q[:, 3] = np.cos(th), np.sin(th)
    for j in range(2, model.njoints):
        joint = model.joints[j]
        if joint.nq != 1:
            continue
        i = joint.idx_q
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        mid = 0.5 * (lo + hi) if np.isfinite(lo + hi) and hi - lo < 20 else 0.0
        amp = 0.3 * (hi - lo) / 2 if np.isfinite(lo + hi) and hi - lo < 20 else 0.5
        q[:, i] = mid + amp * np.sin(0.8 * t + j + phase)
    ref = np.column_stack([q[:, 0], q[:, 1]]) + 0.03
    return t, q, ref


def replay_runs(name: str, duration: float, rate: float, runs: int) -> list[Any]:
    """The :class:`~mmctrl.viz.replay.ReplayRobot` of each run of ``name``."""
    from mmctrl.reports.palette import controller_colour
    from mmctrl.viz.replay import ReplayRobot

    model, visual, roots = load_visual_robot(name)
    out = []
    for k in range(runs):
        label = CONTROLLERS[k] if k < len(CONTROLLERS) else f"run{k}"
        t, q, ref = motion(model, duration, rate, 0.15 * k)
        heading = np.arctan2(q[:, 3], q[:, 2])
        out.append(
            ReplayRobot(
                label, model, visual, t, q, colour=controller_colour(label, k),
                reference_xy=ref, cart_xy=ref, cart_heading=heading, asset_roots=roots,
            )
        )  # fmt: skip
    return out


def first_frame(page: Path, *, timeout: float = 300.0, budget_ms: int = 100) -> dict[str, Any]:
    """Open ``page`` in headless Chromium (``#t=1``: seek and pause) until its DOM is dumped.

    Returns the wall time [s] (Chromium's start-up included, and ``budget_ms`` of virtual
    time after the page loaded, each frame of which software rendering draws), whether the
    page reported itself ready without errors, and the page's own times [ms from navigation
    start]: every command applied, the first frame drawn (absent on pages that do not say).
    """
    exe = shutil.which("chromium")
    if exe is None:
        return {"chromium": None}
    with tempfile.TemporaryDirectory(prefix="mmctrl-chromium-") as profile:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            *OFFLINE_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={budget_ms}",
            "--dump-dom",
            f"{page.as_uri()}#t=1",
        ]
        start = time.perf_counter()
        try:
            done = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
            )
        except subprocess.TimeoutExpired:
            return {"chromium": exe, "wall_s": None, "timed_out": timeout}
        wall = time.perf_counter() - start
    body = re.search(r"<body[^>]*>", done.stdout)
    attrs = dict(re.findall(r'(data-mmctrl-[a-z-]+)="([^"]*)"', body.group(0) if body else ""))
    out: dict[str, Any] = {
        "chromium": exe,
        "wall_s": wall,
        "ready": attrs.get("data-mmctrl-ready") == "1",
        "errors": int(attrs.get("data-mmctrl-errors", "-1")),
        # a software renderer found, and the viewer's context then without multisampling
        "software": attrs.get("data-mmctrl-software") == "1",
        "antialias": attrs.get("data-mmctrl-antialias") == "1",
    }
    for key in ("applied-ms", "first-frame-ms", "marks"):
        if f"data-mmctrl-{key}" in attrs:
            text = html.unescape(attrs[f"data-mmctrl-{key}"])
            out[key.replace("-", "_")] = json.loads(text)
    return out


def blank_page_wall(folder: Path) -> float | None:
    """Wall time of the same Chromium on an empty page: its start-up, for comparison."""
    blank = folder / "blank.html"
    blank.write_text('<!DOCTYPE html><body data-mmctrl-ready="1"></body>', encoding="utf-8")
    return first_frame(blank).get("wall_s")


def measure(name: str, args: argparse.Namespace, folder: Path) -> dict[str, Any]:
    from mmctrl.viz.replay import write_replay

    scenes = replay_runs(name, args.duration, args.rate, args.runs)
    page = folder / f"{name}.html"
    start = time.perf_counter()
    write_replay(page, scenes, fps=args.fps, title=f"{name} x {args.runs}")
    write_s = time.perf_counter() - start
    row: dict[str, Any] = {
        "robot": name,
        "joints": int(scenes[0].model.njoints - 2),
        "visuals": len(scenes[0].visual_model.geometryObjects),
        "runs": args.runs,
        "duration_s": args.duration,
        "fps": args.fps,
        "bytes": page.stat().st_size,
        "write_s": write_s,
    }
    if not args.no_browser:
        row["browser"] = first_frame(page, timeout=args.timeout, budget_ms=args.budget)
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS))
    parser.add_argument("--runs", type=int, default=3, help="robots in the replay")
    parser.add_argument("--duration", type=float, default=10.0, help="[s] of motion")
    parser.add_argument("--rate", type=float, default=1000.0, help="[Hz] the log's rate")
    parser.add_argument("--fps", type=float, default=30.0, help="[1/s] the replay's")
    parser.add_argument("--timeout", type=float, default=300.0, help="[s] for Chromium")
    parser.add_argument("--budget", type=int, default=100, help="[ms] Chromium's virtual time")
    parser.add_argument("--no-browser", action="store_true", help="sizes only")
    parser.add_argument("--keep", type=Path, help="write the replays into this folder")
    parser.add_argument("--json", action="store_true", help="one JSON object")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="mmctrl-replay-bench-") as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        rows = [measure(name, args, folder) for name in args.robots]
        blank = None if args.no_browser else blank_page_wall(folder)
    result = {"blank_page_wall_s": blank, "results": rows}
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(
        f"{'robot':<10} {'joints':>6} {'visuals':>7} {'runs':>4} {'MB':>7} {'write s':>7} "
        f"{'chromium s':>10} {'applied ms':>10} {'frame ms':>9}"
    )
    nan = float("nan")
    for row in rows:
        b = row.get("browser", {})
        wall = b.get("wall_s")
        wall_text = "-" if wall is None else f"{wall:.1f}"
        if b.get("timed_out"):
            wall_text = f">{b['timed_out']:.0f}"
        print(
            f"{row['robot']:<10} {row['joints']:>6} {row['visuals']:>7} {row['runs']:>4} "
            f"{row['bytes'] / 1e6:>7.2f} {row['write_s']:>7.1f} {wall_text:>10} "
            f"{b.get('applied_ms', nan):>10.0f} {b.get('first_frame_ms', nan):>9.0f}"
        )
    if blank is not None:
        print(f"(Chromium on an empty page: {blank:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
