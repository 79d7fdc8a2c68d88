"""``mmctrl replay`` of logs from different scenarios: refused with one line, exit 2 (the
command in this process, ``mmctrl_cli``: stderr as a subprocess sees it)."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import MmctrlCli

from mmctrl.cli import main
from mmctrl.signals.log import SimulationLog

pytest.importorskip("meshcat")


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    args = ["run", "case-b", "--controller", "ctc", "--duration", "0.2", "--out", str(out)]
    assert main([*args, "--quiet", "--no-figures"]) == 0
    log = SimulationLog.load(out / "ctc.npz")
    for name, scenario in (("other.npz", "case-a"), ("odd.npz", "x\nTraceback (fake)")):
        log.meta["scenario"] = scenario
        log.save(out / name)
    del log.meta["scenario"]
    log.save(out / "bare.npz")
    return out


@pytest.mark.parametrize(
    ("second", "named"),
    [
        ("other.npz", "other.npz: case-a"),
        ("odd.npz", "odd.npz: x?Traceback (fake)"),
        ("bare.npz", "bare.npz: (no scenario recorded)"),
    ],
)
def test_logs_of_different_scenarios_are_refused(
    logs: Path, second: str, named: str, mmctrl_cli: MmctrlCli
) -> None:
    page = logs / "mixed.html"
    run = mmctrl_cli("replay", str(logs / "ctc.npz"), str(logs / second), "-o", str(page))
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "different scenarios" in lines[0] and "ctc.npz: case-b" in lines[0]
    assert named in lines[0]
    assert not page.exists()


def test_logs_of_one_scenario_replay_titled_after_it(logs: Path) -> None:
    page = logs / "same.html"
    assert main(["replay", str(logs / "ctc.npz"), str(logs / "ctc.npz"), "-o", str(page)]) == 0
    text = page.read_text(encoding="utf-8")
    assert "<title>mmctrl: case-b (ctc, ctc&#x27;)</title>" in text
