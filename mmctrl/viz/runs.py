"""Replays of simulation logs: one robot per run, in one self-contained HTML page."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MmctrlError
from ..limits import check_fps
from ..log import SimulationLog
from ..outputs import atomic_path
from ..palette import controller_colour

__all__ = ["check_one_scenario", "replay_logs", "replay_results", "robot_for_log"]


def robot_for_log(log: SimulationLog) -> Any:
    """Reload the robot a log was recorded on (from the ``robot_spec`` in its metadata)."""
    from ..robot import load_robot_spec

    spec = log.meta.get("robot_spec")
    if not spec:
        raise MmctrlError("the log does not say which robot it was recorded on (no robot_spec)")
    if isinstance(spec, dict):  # a log cannot raise the URDF size limits (mmctrl.limits)
        spec = {k: v for k, v in spec.items() if k not in ("max_joints", "max_depth")}
    return load_robot_spec(spec)


def _replay_robot(robot: Any, log: SimulationLog, label: str, colour: Any, fps: float) -> Any:
    from .replay import ReplayRobot, frame_indices

    if robot.visual_model is None:
        raise MmctrlError(f"{robot.name}: loaded without visual geometry; cannot render it")
    # decimate to the display rate before forming configurations
    frames = np.arange(0.0, float(log.t[-1]) + 0.5 / fps, 1.0 / fps)
    idx = np.unique(frame_indices(log.t, frames))
    q = np.array([robot.configuration(c) for c in log.coords[idx]])
    return ReplayRobot(
        label=label,
        model=robot.model,
        visual_model=robot.visual_model,
        t=log.t[idx],
        q=q,
        colour=colour,
        reference_xy=log.ref_pose[idx, :2],
        path_xy=log.coords[idx, :2],
        cart_xy=log.ref_pose[idx, :2],
        cart_heading=log.ref_pose[idx, 2],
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
    """Write a replay of runs (``RunResult`` objects): one coloured robot per controller."""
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


def replay_logs(paths: Sequence[Path], out: Path, *, fps: float = 30.0) -> Path:
    """Write a replay of saved ``.npz`` logs (one scenario, so one robot; else MmctrlError)."""
    from dataclasses import dataclass

    @dataclass
    class _Run:
        log: SimulationLog

    runs: dict[str, Any] = {}
    loaded = [(Path(path), SimulationLog.load(path)) for path in paths]
    check_one_scenario(loaded)
    for path, log in loaded:
        name = str(log.meta.get("controller", Path(path).stem))
        while name in runs:
            name += "'"
        runs[name] = _Run(log)
    return replay_results(runs, out, fps=fps)
