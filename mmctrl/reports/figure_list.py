"""The figures' file names and captions, without matplotlib: the command line plans the
files and the report captions them before, or without, anything is drawn
(:mod:`mmctrl.reports.plotting` draws them, :mod:`mmctrl.reports.figure_worker` in a
worker process)."""

from __future__ import annotations

__all__ = ["CAPTIONS", "caption", "ee_figure_name"]

#: figure name (the file is ``<name>.png``) -> caption, in the order they are drawn
CAPTIONS = {
    "xy": "x-y paths of the platform against the reference",
    "sse": "running SSE of the overall position and velocity errors",
    "effort": "absolute magnitude sum of the applied torques",
    "performance": "performance comparison (SSE and effort)",
    "errors": "position errors e1, e2, e3",
    "velocities": "platform velocities",
    "torques": "wheel torques",
    "sliding": "sliding surfaces",
    "arm_errors": "arm joint tracking errors z = q - q_d, per arm",
    "arm_torques": "arm joint torques, per arm",
}


def caption(name: str) -> str:
    """The caption of figure ``name`` (a key of :data:`CAPTIONS`; an end-effector figure's
    caption is its name)."""
    return CAPTIONS.get(name, name)


def ee_figure_name(name: str) -> str:
    """The file of end-effector task ``name``'s figure: ``ee_<name>.png``, every character
    but letters, digits, ``-`` and ``_`` replaced by ``_``."""
    return (
        "ee_"
        + "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_" for ch in name)
        + ".png"
    )
