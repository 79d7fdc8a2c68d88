"""Scenario files, runs, determinism, the run/compare/list CLI and the demos."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mmctrl.cli import main
from mmctrl.errors import ScenarioError
from mmctrl.studies import assembly
from mmctrl.studies.experiment import run_scenario
from mmctrl.studies.scenario import BUILTIN_SCENARIOS, Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_builtin_scenarios_load_and_build() -> None:
    assert {
        "case-a",
        "case-a-limited",
        "case-b",
        "tiago-dual-circle",
        "tiago-dual-realistic",
    } <= set(BUILTIN_SCENARIOS)
    a = assembly.build(load_scenario("case-a"))
    assert a.robot.n == 6 and len(a.events) == 1
    ev = a.events[0]
    assert ev.time == 0.5 and ev.link_mass["base_link"] == 50.0
    assert list(ev.disturbance) == [-5, 10, 10, 10, 10, 10] and list(ev.friction) == [4.0] * 6
    # the paper's arm reference (sin t, cos t) for both arms, and the initial arm angles
    sample = a.reference.sample(0.0)
    names = a.robot.eta_names[2:]
    for arm in ("right", "left"):
        j1, j2 = names.index(f"{arm}_arm_joint1"), names.index(f"{arm}_arm_joint2")
        assert sample.q_d[j1] == pytest.approx(0.0) and sample.q_d[j2] == pytest.approx(1.0)
    assert list(a.coords0[a.robot.arm_coordinate_indices()]) == [-1.0] * 4
    b = assembly.build(load_scenario("case-b"))
    e = b.reference.sample(0.0).base.pose - b.coords0[:3]
    assert b.robot.n == 2 and e[0] == pytest.approx(-1.0) and e[1] == pytest.approx(1.0)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


GOOD = (ROOT / "mmctrl" / "scenarios" / "case-b.toml").read_text()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace("duration = 10.0", "duraton = 10.0"), r"duraton: unknown key"),
        (
            lambda s: s.replace("duration = 10.0", 'duration = "ten"'),
            r"duration: must be a finite number > 0, got .ten.",
        ),
        (lambda s: s.replace("dt = 0.001", "dt = -0.001"), r"dt: must be a finite number > 0"),
        (
            lambda s: s.replace('type = "line"', 'type = "spiral"'),
            r"reference.base.type: must be one of",
        ),
        (lambda s: s.replace("speed = 0.5", ""), r"reference.base.speed: missing value"),
        (
            lambda s: s.replace("[initial]\n", "[initial]\nposes = 1\n"),
            r"initial.poses: unknown key",
        ),
        (
            lambda s: s.replace("friction = [10.0, 20.0]", "friction = [10.0]"),
            r"uncertainty.0.friction: must have 2",
        ),
        (
            lambda s: s.replace(
                "base_link = 30.0 }\nlink_inertia", "chassis = 30.0 }\nlink_inertia"
            ),
            "chassis",
        ),
        (lambda s: s + "\n[controllers.pid]\nkp = 1\n", "pid"),
        (lambda s: s.replace('kinematic = "kanayama"', "kinematic = 3", 1), "kinematic"),
        (lambda s: s + "\n[controllers.hsmnn]\n", "not valid TOML"),
    ],
)
def test_bad_scenarios_name_key_and_file(tmp_path: Path, edit, message: str) -> None:  # type: ignore[no-untyped-def]
    path = _write(tmp_path, edit(GOOD))
    with pytest.raises(ScenarioError, match=message) as info:
        scenario = load_scenario(path)
        assembly.build(scenario)
        for name in scenario.controller_names:
            from mmctrl.model.dynamics import ReducedDynamics

            built = assembly.build(scenario)
            assembly.make_controller(scenario, name, ReducedDynamics(built.robot))
    assert str(path) in str(info.value)


def test_with_value_addresses_nested_keys() -> None:
    base = load_scenario("case-a")
    changed = base.with_value("initial.pose.2", 45.0).with_value(
        "uncertainty.0.link_mass.base_link", 10
    )
    assert changed.value("initial.pose.2") == 45.0 and base.value("initial.pose.2") == 20.0
    assert changed.value("uncertainty.0.link_mass.base_link") == 10
    with pytest.raises(ScenarioError, match="no such key"):
        base.value("initial.nothing")
    with pytest.raises(ScenarioError, match="out of range"):
        base.with_value("initial.pose.7", 1.0)


def test_a_gain_of_an_unlisted_builtin_controller_can_be_set() -> None:
    """``--set controllers.qp.K4=40`` on case-b (which lists ctc, nn, smnn, hsmnn): the table
    is made, as ``tune --controllers qp`` and ``sweep`` need; a name that is no controller is
    one line naming the built-ins."""
    base = load_scenario("case-b")
    assert "qp" not in base.controller_names
    changed = base.with_value("controllers.qp.K4", 40.0, origin="--set controllers.qp.K4=40")
    assert changed.value("controllers.qp.K4") == 40.0 and "qp" in changed.controller_names
    assert changed.controller_params("qp") == {"K4": 40.0}
    assert base.controller_params("qp") == {}  # the original is left as it was
    with pytest.raises(ScenarioError, match=r"'qpx' is no controller .*did you mean 'qp'"):
        base.with_value("controllers.qpx.K4", 40.0)


def test_runs_are_deterministic() -> None:
    scenario = load_scenario("case-b").with_value("duration", 1.5)
    one = run_scenario(scenario, ["hsmnn", "nn"])
    two = run_scenario(scenario, ["hsmnn", "nn"])
    for name in one:
        assert one[name].metrics == two[name].metrics


def test_diverged_run_reports_and_keeps_its_log() -> None:
    scenario = load_scenario("case-b").with_value("duration", 2.0)
    scenario = scenario.with_value("uncertainty.0.disturbance", [-1e7, 1e7])
    result = run_scenario(scenario, ["ctc"])["ctc"]
    assert result.status == "diverged"
    assert 1000 < len(result.log) < 2001  # the log up to the divergence after the 1 s event


def test_run_json_and_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = main(
        ["run", "case-b", "--controller", "hsmnn", "--duration", "0.5", "--out", str(out), "--json"]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scenario"] == "case-b"
    m = data["controllers"]["hsmnn"]
    assert set(m) == {
        "sse_position",
        "sse_velocity",
        "effort",
        "final_position_error",
        "status",
        "t_end",
        "cause",
        "peak_tau_cmd",  # the actuator metrics (no actuators: tau_cmd is tau, no limits)
        "peak_tau",
        "saturation",
        "range_violation",  # the range metrics (a base alone: no arm joint, no range)
        "range_joint",
        "at_stop",
    }
    assert m["range_violation"] is None
    assert m["peak_tau_cmd"] == m["peak_tau"] > 0
    assert set(m["saturation"].values()) == {None}
    assert m["status"] == "ok"
    for name in ("hsmnn.npz", "hsmnn.csv", "metrics.json", "xy.png", "sse.png", "effort.png"):
        assert (out / name).is_file(), name
    note, header_line = (out / "hsmnn.csv").read_text().splitlines()[:2]
    assert note.startswith("# one row every 10 control ticks: 100 Hz (dt = 0.001 s)")
    header = header_line.split(",")
    assert header[:4] == ["t", "q.x", "q.y", "q.theta"] and "tau.wheel_right_joint" in header


def test_compare_writes_a_report_with_embedded_figures(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    assert (
        main(
            [
                "compare",
                "case-b",
                "--controllers",
                "ctc,hsmnn",
                "--duration",
                "0.5",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    assert "| ctc |" in md and "| hsmnn |" in md and "claims" in md
    assert html.count("data:image/png;base64,") >= 6 and "http://" not in html


def test_list_and_cli_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "case-a" in out and "hsmnn" in out and "dual-arm" in out
    assert main(["run", "no-such-scenario"]) == 2
    assert "no-such-scenario" in capsys.readouterr().err
    assert main(["run", "case-b", "--controller", "pid", "--duration", "0.1"]) == 2


def test_scenario_from_code_equals_the_file() -> None:
    path = ROOT / "mmctrl" / "scenarios" / "case-b.toml"
    from_file = load_scenario(path)
    from_dict = Scenario.from_dict(from_file.table, source="in code")
    assert assembly.build(from_dict).coords0.tolist() == assembly.build(from_file).coords0.tolist()


@pytest.mark.parametrize("script", sorted((ROOT / "demos").glob("*.py")), ids=lambda p: p.name)
def test_demo_scripts_run(script: Path, tmp_path: Path) -> None:
    args = [sys.executable, str(script), "--duration", "0.5"]
    if "case_a" in script.name:
        args += ["--out", str(tmp_path / "demo")]
    result = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip()


def test_replay_command_on_saved_logs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert (
        main(["run", "case-b", "--duration", "0.5", "--out", str(out), "--quiet", "--no-figures"])
        == 0
    )
    page = tmp_path / "replay.html"
    assert main(["replay", str(out / "ctc.npz"), str(out / "hsmnn.npz"), "-o", str(page)]) == 0
    text = page.read_text()
    assert "ctc" in text and "hsmnn" in text and page.stat().st_size < 5e6
    assert main(["replay", str(tmp_path / "missing.npz"), "-o", str(page)]) == 2


def test_the_scenario_is_data_and_assembly_builds_the_parts() -> None:
    """``Scenario`` holds and validates the table only; :mod:`mmctrl.studies.assembly` builds."""
    import ast
    from pathlib import Path

    from mmctrl.plants.reduced import TruePlant

    for method in ("build", "actuators", "sensors", "mujoco_settings", "make_controller"):
        assert not hasattr(Scenario, method), method
    for method in ("load_robot", "check_run_size"):
        assert not hasattr(Scenario, method), method
    source = Path(assembly.__file__).with_name("scenario.py").read_text(encoding="utf-8")
    imported = {
        node.module
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.ImportFrom) and node.module
    }
    # names and ranges only, no simulation objects (plants, references, the dynamics)
    assert not imported & {"plant", "reference", "dynamics", "simulate", "kernels"}, imported
    scenario = load_scenario("case-b")
    parts = assembly.assemble(scenario, "ctc")
    assert isinstance(parts.plant, TruePlant) and parts.sensors is None
    assert parts.controller.nominal is parts.nominal
    assert parts.built.robot is parts.nominal.robot
    assert parts.actuators.is_identity  # case-b says limits = "none"
