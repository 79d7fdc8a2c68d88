"""Old module paths of mmctrl (before the stage folders), kept for one release.

``import mmctrl.plant`` (or ``mmctrl.scenario``, ``mmctrl.mujoco_plant``, any path in
:data:`MOVED`) gives the module at its new path, the same module object, with a
:class:`DeprecationWarning` naming the new path. ``mmctrl.studies`` is now the folder of
studies: its old contents are in ``mmctrl.studies.parameter``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Sequence
from types import ModuleType

__all__ = ["MOVED", "MovedFinder", "install"]

#: old dotted path -> new dotted path
MOVED: dict[str, str] = {
    "mmctrl.actuators": "mmctrl.plants.actuators",
    "mmctrl.assembly": "mmctrl.studies.assembly",
    "mmctrl.claims": "mmctrl.reports.claims",
    "mmctrl.document": "mmctrl.reports.document",
    "mmctrl.dynamics": "mmctrl.model.dynamics",
    "mmctrl.experiment": "mmctrl.studies.experiment",
    "mmctrl.fair": "mmctrl.studies.fair",
    "mmctrl.log": "mmctrl.signals.log",
    "mmctrl.metrics": "mmctrl.sim.metrics",
    "mmctrl.mujoco_plant": "mmctrl.plants.mujoco",
    "mmctrl.palette": "mmctrl.reports.palette",
    "mmctrl.plant": "mmctrl.plants.reduced",
    "mmctrl.plants_report": "mmctrl.reports.plants_report",
    "mmctrl.plotting": "mmctrl.reports.plotting",
    "mmctrl.progress": "mmctrl.cli.progress",
    "mmctrl.reference": "mmctrl.signals.reference",
    "mmctrl.report": "mmctrl.reports.report",
    "mmctrl.resources": "mmctrl.model.resources",
    "mmctrl.robot": "mmctrl.model.robot",
    "mmctrl.robots_erd": "mmctrl.model.robots_erd",
    "mmctrl.scenario": "mmctrl.studies.scenario",
    "mmctrl.sensors": "mmctrl.plants.sensors",
    "mmctrl.simulate": "mmctrl.sim.simulate",
    "mmctrl.sweep": "mmctrl.studies.sweep",
    "mmctrl.sweep.distributions": "mmctrl.studies.sweep.distributions",
    "mmctrl.sweep.engines": "mmctrl.studies.sweep.engines",
    "mmctrl.sweep.plan": "mmctrl.studies.sweep.plan",
    "mmctrl.sweep.report": "mmctrl.studies.sweep.report",
    "mmctrl.sweep.run": "mmctrl.studies.sweep.run",
    "mmctrl.sweep.spec": "mmctrl.studies.sweep.spec",
    "mmctrl.sweep.table": "mmctrl.studies.sweep.table",
    "mmctrl.tune": "mmctrl.studies.tune",
    "mmctrl.urdf_check": "mmctrl.model.urdf_check",
}


class _Alias(importlib.abc.Loader):
    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} is now {self.new}: import that (the old path goes in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the module at the new path is already imported."""


class MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old paths of :data:`MOVED`."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        """The spec of ``fullname`` if it is an old path (``path``, ``target``: unused)."""
        new = MOVED.get(fullname)
        return None if new is None else importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Put a :class:`MovedFinder` first in ``sys.meta_path`` (once): an old path is never
    looked for elsewhere (an editable install of an older tree would hold it)."""
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedFinder())
