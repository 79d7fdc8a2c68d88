"""Shared fixtures: the bundled robots and URDF variants written on the fly."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from lxml import etree

from mmctrl.robot import Robot, bundled_urdf, load_robot


@pytest.fixture(scope="session")
def dual_arm() -> Robot:
    return load_robot("dual-arm")


@pytest.fixture(scope="session")
def base_only() -> Robot:
    return load_robot("diff-drive-base")


def edit_urdf(source: Path, target: Path, edit: Callable[[etree._Element], None]) -> Path:
    """Copy a URDF with an edit applied to its XML tree."""
    root = etree.parse(str(source)).getroot()
    edit(root)
    target.write_bytes(etree.tostring(root, xml_declaration=True, encoding="utf-8"))
    return target


def strip_arms(root: etree._Element) -> None:
    """Remove every arm joint and link: the platform alone (docs/model.md 1.1 closed form)."""
    for element in list(root):
        name = element.get("name", "")
        if element.tag in ("joint", "link") and "arm" in name:
            root.remove(element)


@pytest.fixture(scope="session")
def platform_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("platform")
    return edit_urdf(bundled_urdf("dual-arm"), folder / "platform.urdf", strip_arms)
