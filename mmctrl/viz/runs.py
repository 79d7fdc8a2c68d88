"""Replays of simulation logs: one robot per run, in one self-contained HTML page.

A saved log may come from anyone. :func:`replay_logs` opens the robot it names only if that is
a bundled or example-robot-data robot, or a URDF inside the log's own folder tree or a trusted
folder (``package_dirs``, ``ROS_PACKAGE_PATH``); package folders the log lists must lie in the
same places. The robot's meshes are then confined as for any URDF (:mod:`mmctrl.model.resources`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MmctrlError
from ..limits import check_fps
from ..outputs import atomic_path
from ..reports.palette import controller_colour
from ..signals.log import MAX_LOG_BYTES, SimulationLog
from ..sim.metrics import ee_signal

__all__ = ["check_one_scenario", "replay_logs", "replay_results", "robot_for_log"]


#: The most frames a replay may have (its duration times ``fps``).
MAX_FRAMES = 1_000_000
_SPEC_KEYS = (
    "source",
    "wheels",
    "arms",
    "lock",
    "radius",
    "half_track",
    "package_dirs",
    "auto_lock_casters",
    "repair_inertia",
)


def robot_for_log(
    log: SimulationLog,
    *,
    trusted: Sequence[str | os.PathLike[str]] | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
) -> Any:
    """Reload the robot a log was recorded on (from the ``robot_spec`` in its metadata), with
    its visual meshes; ``package_dirs`` are searched first for ``package://`` meshes.

    ``trusted``: the log is untrusted; the robot and its package folders must lie in these
    folders, ``package_dirs`` or ``ROS_PACKAGE_PATH``, unless it is a bundled or
    example-robot-data robot.
    """
    from ..model.robot import load_robot_spec

    spec = log.meta.get("robot_spec")
    if not spec:
        raise MmctrlError("the log does not say which robot it was recorded on (no robot_spec)")
    if isinstance(spec, dict):  # a log cannot raise the URDF size limits (mmctrl.limits)
        raisers = ("max_joints", "max_depth", "max_geometries", "max_mesh_bytes")
        spec = {k: v for k, v in spec.items() if k not in raisers}
    if trusted is not None:
        spec = _trusted_spec(spec, [*trusted, *package_dirs])
    if package_dirs:
        spec = {
            **spec,
            "package_dirs": [*(os.fspath(d) for d in package_dirs), *spec.get("package_dirs", [])],
        }
    return load_robot_spec(spec, visuals=True)


def _trusted_spec(spec: Any, trusted: Sequence[str | os.PathLike[str]]) -> dict[str, Any]:
    """``spec`` checked for shape, its robot and package folders confined to ``trusted``."""
    from ..model.resources import inside, real_folders, ros_package_path
    from ..model.robot import BUNDLED_ROBOTS

    def bad(problem: str) -> MmctrlError:
        return MmctrlError(f"the log's robot_spec: {problem}")

    if not isinstance(spec, Mapping) or not isinstance(spec.get("source"), str):
        raise bad("expected a table with a text 'source'")
    unknown = [str(k) for k in spec if k not in _SPEC_KEYS]
    if unknown:
        raise bad(f"unknown key {unknown[0][:40]!r}")
    for key, kinds in (("wheels", (list, tuple)), ("arms", Mapping), ("lock", Mapping)):
        if key in spec and spec[key] is not None and not isinstance(spec[key], kinds):
            raise bad(f"{key} has the wrong type")
    arms, lock = spec.get("arms") or {}, spec.get("lock") or {}
    if not all(
        isinstance(j, list | tuple) and all(isinstance(n, str) for n in j) for j in arms.values()
    ):
        raise bad("arms must map names to lists of joint names")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in lock.values()):
        raise bad("lock must map joint names to numbers")
    for flag in ("auto_lock_casters", "repair_inertia"):
        if not isinstance(spec.get(flag, True), bool | None):
            raise bad(f"{flag} must be true or false")
    for key in ("radius", "half_track"):
        value = spec.get(key)
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int | float) or not value > 0
        ):
            raise bad(f"{key} must be a number > 0")
    dirs = spec.get("package_dirs", [])
    if not isinstance(dirs, list | tuple) or not all(isinstance(d, str) for d in dirs):
        raise bad("package_dirs must be a list of folder names")
    roots = real_folders(trusted) + real_folders(ros_package_path(), strict=False)

    def confine(text: str, what: str) -> None:
        real = Path(os.path.realpath(text))
        if not inside(real, roots):
            raise bad(
                f"{what} {text!r} lies outside the log's folder and the trusted folders; "
                "a log opens only files you trust: name a folder that holds it (--package-dir DIR "
                "or ROS_PACKAGE_PATH)"
            )

    source = spec["source"]
    path_like = Path(source).suffix.lower() in (".urdf", ".xml") or os.sep in source
    if source not in BUNDLED_ROBOTS and (path_like or os.path.lexists(source)):
        confine(source, "robot URDF")
    for folder in dirs:
        confine(folder, "package folder")
    return dict(spec)


def _replay_robot(robot: Any, log: SimulationLog, label: str, colour: Any, fps: float) -> Any:
    from .replay import ReplayRobot, frame_indices

    if robot.visual_model is None:
        raise MmctrlError(f"{robot.name}: loaded without visual geometry; cannot render it")
    if log.coords.shape[1] != robot.nv:
        raise MmctrlError(
            f"{label}: the log has {log.coords.shape[1]} coordinates; robot {robot.name} has "
            f"{robot.nv}"
        )
    if not (np.all(np.isfinite(log.coords)) and np.all(np.isfinite(log.ref_pose))):
        raise MmctrlError(f"{label}: the log holds non-finite poses or coordinates")
    if not (math.isfinite(fps) and fps > 0):
        raise MmctrlError(f"--fps must be a finite number > 0, got {fps:g}")
    count = (float(log.t[-1]) - float(log.t[0])) * fps + 1
    if count > MAX_FRAMES:
        raise MmctrlError(
            f"{label}: the replay would have {count:.3g} frames (duration x --fps; at most "
            f"{MAX_FRAMES}); lower --fps"
        )
    # decimate to the display rate before forming configurations
    frames = np.arange(0.0, float(log.t[-1]) + 0.5 / fps, 1.0 / fps)
    idx = np.unique(frame_indices(log.t, frames))
    q = np.array([robot.configuration(c) for c in log.coords[idx]])
    return ReplayRobot(
        label=label,
        model=robot.model,
        visual_model=robot.visual_model,
        asset_roots=robot.asset_folders(),
        t=log.t[idx],
        q=q,
        colour=colour,
        reference_xy=log.ref_pose[idx, :2],
        path_xy=log.coords[idx, :2],
        cart_xy=log.ref_pose[idx, :2],
        cart_heading=log.ref_pose[idx, 2],
        ee_references={
            name: log.signals[ee_signal(name, "reference")][idx]
            for name in log.meta.get("ee_tasks") or {}
            if ee_signal(name, "reference") in log.signals
        },
    )


def _smallest_dt(logs: Any) -> float | None:
    dts = []
    for log in logs:
        try:
            dts.append(float(log.meta.get("dt")))
        except (TypeError, ValueError):
            continue
    return min(dts) if dts else None


def replay_results(
    results: Mapping[str, Any], path: Path, *, fps: float = 30.0, robot: Any = None
) -> Path:
    """Write a replay of runs (``RunResult`` objects): one coloured robot per controller.

    ``results``: name -> run; ``path``: the HTML file written; ``fps``: the frame rate
    [1/s]; ``robot``: the robot if already loaded.
    """
    from .replay import write_replay

    if not results:
        raise MmctrlError("nothing to replay")
    logs = {name: r.log for name, r in results.items()}
    first = next(iter(logs.values()))
    fps = check_fps(fps, _smallest_dt(logs.values()), "fps")  # at most the control rate
    robot = robot_for_log(first) if robot is None else robot
    single = len(logs) == 1
    scenes = [
        _replay_robot(robot, log, name, None if single else controller_colour(name, i), fps)
        for i, (name, log) in enumerate(logs.items())
    ]
    title = f"mmctrl: {first.meta.get('scenario', robot.name)} ({', '.join(logs)})"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:  # a killed replay leaves no truncated page under its name
        write_replay(tmp, scenes, fps=fps, title=title)
    return path


def check_one_scenario(logs: Sequence[tuple[Path, SimulationLog]]) -> None:
    """Refuse logs of different scenarios: one page shows one scenario's reference path and is
    titled after it, so mixing them would mislabel some of the robots."""

    def scenario_of(log: SimulationLog) -> str:
        name = log.meta.get("scenario")
        if not name:
            return "(no scenario recorded)"
        text = "".join(c if c.isprintable() else "?" for c in str(name))  # one line, always
        return text if len(text) <= 60 else text[:57] + "..."

    if len({scenario_of(log) for _, log in logs}) > 1:
        which = "; ".join(f"{path.name}: {scenario_of(log)}" for path, log in logs)
        raise MmctrlError(
            f"replay: the logs come from different scenarios ({which}); "
            "a replay shows one scenario, so replay them separately"
        )


def replay_logs(
    paths: Sequence[Path],
    out: Path,
    *,
    fps: float = 30.0,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    max_bytes: float = MAX_LOG_BYTES,
) -> Path:
    """Write a replay of saved ``.npz`` logs (all recorded on the same robot).

    The logs are untrusted: each is checked against the size limits of
    :meth:`SimulationLog.load` (``max_bytes`` unpacked), and the robot the first names is
    opened only from a trusted place (see the module docstring): the logs' folders,
    ``package_dirs`` and ``ROS_PACKAGE_PATH``.

    ``paths``: the logs; ``out``: the HTML file written; ``fps``: the frame rate [1/s].
    """
    from dataclasses import dataclass

    @dataclass
    class _Run:
        log: SimulationLog

    runs: dict[str, Any] = {}
    loaded = [(Path(path), SimulationLog.load(path, max_bytes=max_bytes)) for path in paths]
    check_one_scenario(loaded)
    for path, log in loaded:
        name = str(log.meta.get("controller", Path(path).stem))[:80]
        while name in runs:
            name += "'"
        runs[name] = _Run(log)
    folders = sorted({os.path.dirname(os.path.abspath(p)) for p in paths})
    first = next(iter(runs.values())).log
    robot = robot_for_log(first, trusted=folders, package_dirs=package_dirs)
    return replay_results(runs, out, fps=fps, robot=robot)
