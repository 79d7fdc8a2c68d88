"""The old module paths (before the stage folders) still import, with a warning."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import pytest

from mmctrl.old_paths import MOVED


@pytest.mark.parametrize("old", ["mmctrl.plant", "mmctrl.mujoco_plant", "mmctrl.scenario"])
def test_an_old_path_gives_the_new_module_with_a_deprecation_warning(old: str) -> None:
    new = importlib.import_module(MOVED[old])
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=re.escape(MOVED[old])):
        module = importlib.import_module(old)
    assert module is new


def test_every_old_path_names_an_existing_module() -> None:
    for new in MOVED.values():
        importlib.import_module(new)


def test_at_most_eight_modules_at_the_top() -> None:
    root = Path(__file__).resolve().parents[1] / "mmctrl"
    top = sorted(p.name for p in root.glob("*.py"))
    assert len(top) <= 8, top


def test_an_unknown_path_is_still_an_import_error() -> None:
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("mmctrl.no_such_module")
