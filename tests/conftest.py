"""Shared fixtures: the bundled robots and URDF variants written on the fly; the markers'
behaviour (declared in pyproject.toml, ``--strict-markers``).

``@pytest.mark.needs_numba`` (or ``needs_numba`` below, the one definition) skips a test
when numba is not installed: without it only the interpreted path exists.

``mmctrl_cli`` runs the command line in this process (:func:`mmctrl.cli.main`) and reports
what a subprocess test would see; tests that need the real process (the ``python -m`` entry
point, signals, Ctrl-C, resource limits, another environment) keep ``subprocess``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from collections.abc import Callable
from pathlib import Path

import pytest
from lxml import etree

from mmctrl.model.robot import Robot, bundled_urdf, load_robot

HAS_NUMBA = importlib.util.find_spec("numba") is not None
#: the compiled fast path is needed: skipped when numba is not installed
needs_numba = pytest.mark.needs_numba


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker("needs_numba") is not None and not HAS_NUMBA:
        pytest.skip("numba is not installed: only the interpreted path exists")


@pytest.fixture(scope="session")
def dual_arm() -> Robot:
    return load_robot("dual-arm")


@pytest.fixture(scope="session")
def base_only() -> Robot:
    return load_robot("diff-drive-base")


@dataclasses.dataclass(frozen=True)
class CliResult:
    """What ``mmctrl ARGS`` did: the fields of :class:`subprocess.CompletedProcess`."""

    returncode: int
    stdout: str
    stderr: str


#: the ``mmctrl_cli`` fixture's type: ``mmctrl_cli("inspect", "dual-arm")``
MmctrlCli = Callable[..., CliResult]


@pytest.fixture
def mmctrl_cli(capfd: pytest.CaptureFixture[str]) -> MmctrlCli:
    """``mmctrl ARGS`` in this process: the exit code (argparse's ``SystemExit`` too), and
    stdout and stderr captured at the file descriptors, so a library writing to fd 2 shows
    as it would in a subprocess. A subprocess pays the interpreter start and numba's cache
    load (about 2 s of CPU each); this pays neither."""
    from mmctrl.cli import main

    def run(*argv: str) -> CliResult:
        capfd.readouterr()  # what the test printed before is not the command's
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse: usage errors and --help
            code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
        out, err = capfd.readouterr()
        return CliResult(code, out, err)

    return run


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
