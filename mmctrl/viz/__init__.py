"""Visualisation of logged runs in meshcat: HTML replays, comparisons and a live view.

Only reads logs (``t``, ``q`` and overlay arrays); never drives a simulation. meshcat and
Pinocchio's visualiser are imported on first use, so ``import mmctrl.viz`` stays cheap.

- :func:`write_replay` / :class:`ReplayRobot`: one self-contained HTML file per run or
  comparison (see :mod:`mmctrl.viz.replay`).
- :class:`LiveViewer`: stream configurations to a meshcat server bound to 127.0.0.1.
- :class:`CommandRecorder`: a meshcat ``Visualizer`` stand-in that records commands.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "CommandRecorder",
    "LiveViewer",
    "ReplayRobot",
    "build_replay",
    "write_replay",
]

_EXPORTS = {
    "CommandRecorder": "mmctrl.viz.recorder",
    "LiveViewer": "mmctrl.viz.live",
    "ReplayRobot": "mmctrl.viz.replay",
    "build_replay": "mmctrl.viz.replay",
    "write_replay": "mmctrl.viz.replay",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mmctrl.viz' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
