"""A real robot's description in one try (issue 26): a ROS-style package built in the test
(``package.xml``, ``robots/NAME.urdf``, ``package://`` meshes) and the command line a new
user reaches for: tuned gains that act, inertia repair, joint sorting, no ``--package-dir``
for physics, figures and messages that read right."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mmctrl.cli import main

PLAIN = """\
name = "plain"
duration = 0.3
dt = 0.001

[robot]
urdf = "diff-drive-base"

[reference.base]
type = "line"
start = [0.0, 0.0]
heading_deg = 0.0
speed = 0.5

[initial]
pose = [0.0, 0.1, 0.0]

[controllers.ctc]
"""


def test_compare_gains_acts_without_claims(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Point 1: ``compare --gains`` on a scenario with no ``[report] claims`` runs the tuned
    gains, prints their metrics and lists them (``K4 = 7.0``) in the report."""
    scenario = tmp_path / "plain.toml"
    scenario.write_text(PLAIN, encoding="utf-8")
    gains = tmp_path / "best.toml"
    gains.write_text("[controllers.ctc]\nK4 = 7.0\n", encoding="utf-8")
    out = tmp_path / "out"
    argv = ["compare", str(scenario), "--controllers", "ctc", "--no-figures", "--quiet"]
    assert main([*argv, "--json", "--out", str(out), "--gains", str(gains)]) == 0
    data = json.loads(capsys.readouterr().out)
    default, tuned = data["controllers"]["ctc"], data["tuned"]["ctc"]
    assert tuned["sse_velocity"] != default["sse_velocity"]
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "With the tuned gains" in report and "K4 = 7.0" in report
    assert main([*argv, "--out", str(out), "--force", "--gains", str(gains)]) == 0
    text = capsys.readouterr().out
    assert f"with the gains of {gains}:" in text
