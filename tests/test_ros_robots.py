"""A real robot's description in one try (issue 26): a ROS-style package built in the test
(``package.xml``, ``robots/NAME.urdf``, ``package://`` meshes) and the command line a new
user reaches for: tuned gains that act, inertia repair, joint sorting, no ``--package-dir``
for physics, figures and messages that read right."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mmctrl.cli import main
from mmctrl.studies import assembly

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


@pytest.fixture()
def package(tmp_path: Path) -> Path:
    """The Fetch-like package's URDF (tests/ros_package.py), made in ``tmp_path``."""
    from ros_package import make_package

    return make_package(tmp_path / "ws")


def test_repair_inertia_from_the_command_line(
    package: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Point 2: the refusal names the way past it; ``inspect --repair-inertia`` loads the
    robot and prints the repair (link, old and new inertia); a scenario's ``[robot]
    repair_inertia = true`` loads it too."""
    argv = ["inspect", str(package), "--package-dir", str(package.parents[1])]
    argv += ["--wheels", "r_wheel_joint,l_wheel_joint"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'gripper_finger_link'" in err
    assert "--repair-inertia" in err and "repair_inertia = true" in err
    assert main([*argv, "--repair-inertia"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "repaired" in x)
    assert "'gripper_finger_link'" in line and "ixx 0.002" in line and "->" in line
    assert main([*argv, "--repair-inertia", "--json"]) == 0
    (repair,) = json.loads(capsys.readouterr().out)["inertia_repairs"]
    assert repair["link"] == "gripper_finger_link" and repair["original"][0] == 0.002

    from mmctrl.studies.scenario import load_scenario

    scenario = tmp_path / "s.toml"
    robot = (
        f'[robot]\nurdf = "{package}"\npackage_dirs = ["{package.parents[1]}"]\n'
        'wheels = ["r_wheel_joint", "l_wheel_joint"]\n'
    )
    body = PLAIN.replace('[robot]\nurdf = "diff-drive-base"\n', robot)
    scenario.write_text(body, encoding="utf-8")
    with pytest.raises(Exception, match="repair_inertia = true"):
        assembly.build(load_scenario(scenario))
    scenario.write_text(body.replace("[robot]\n", "[robot]\nrepair_inertia = true\n"), "utf-8")
    built = assembly.build(load_scenario(scenario))
    assert [r.link for r in built.robot.inertia_repairs] == ["gripper_finger_link"]


def test_physics_needs_no_package_dir(package: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Point 4: a URDF in ``NAME/robots/`` beside ``NAME/package.xml`` resolves
    ``package://NAME/...`` in its own package (the wheel mesh's radius read there); a mesh
    that is only drawn (here one of an unknown package) is not opened by ``inspect``."""
    from ros_package import NAME, WHEEL_RADIUS

    from mmctrl.model.resources import asset_roots, resolve_mesh

    roots = asset_roots(package)
    assert roots.own == (NAME, package.parents[1].resolve())
    assert resolve_mesh(f"package://{NAME}/meshes/wheel.stl", roots).is_file()
    with pytest.raises(Exception, match=f"the URDF's own package is '{NAME}'"):
        resolve_mesh("package://other/meshes/wheel.stl", roots)
    text = package.read_text(encoding="utf-8")
    drawn_only = text.replace(
        f"package://{NAME}/meshes/box.stl", "package://elsewhere_description/meshes/box.stl"
    )
    package.write_text(drawn_only, encoding="utf-8")
    argv = ["inspect", str(package), "--repair-inertia", "--json"]
    assert main([*argv, "--wheels", "r_wheel_joint,l_wheel_joint"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["wheels"]["radius"] == pytest.approx(WHEEL_RADIUS, rel=1e-6)


def test_joints_sorted_as_a_user_would(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Point 3: mesh-only wheels detected (radius from their mesh, said so); the ``<mimic>``
    cover is locked with a warning, never an actuator; chains named ``torso``, ``head``,
    ``arm``; every joint's limits printed in its units; without ``<mimic>`` (Fetch's own
    URDF) the cover is named in a warning as following the torso."""
    from ros_package import WHEEL_RADIUS, make_package

    from mmctrl.errors import RobotWarning
    from mmctrl.model.robot import load_robot

    urdf = make_package(tmp_path / "mimic")
    with pytest.warns(RobotWarning, match=r"locked 1 <mimic> joint.*bellows_joint \(follows "):
        robot = load_robot(urdf, repair_inertia=True, visuals=False)
    assert (robot.right_wheel.joint, robot.left_wheel.joint) == ("r_wheel_joint", "l_wheel_joint")
    assert robot.radius == pytest.approx(WHEEL_RADIUS, rel=1e-6) and "meshes" in robot.radius_from
    assert "bellows_joint" not in robot.tau_names and robot.mimics == {
        "bellows_joint": "torso_lift_joint"
    }
    assert robot.arms == {
        "torso": ("torso_lift_joint",),
        "head": ("head_pan_joint", "head_tilt_joint"),
        "arm": ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_flex_joint"),
    }
    assert main(["inspect", str(urdf), "--repair-inertia"]) == 0
    out = capsys.readouterr().out
    assert "wheel radius r = 0.06 m from the wheels' meshes" in out
    assert "every actuated joint has a URDF effort and velocity limit" in out
    assert "unlimited (no URDF <limit>)" not in out
    assert (
        "torso_lift_joint (prismatic): effort 450 N, velocity 0.1 m/s, position [0, 0.386] m" in out
    )
    assert "head_pan_joint (revolute): effort 0.32 N m, velocity 1.57 rad/s" in out
    assert "bellows_joint: a <mimic> joint following torso_lift_joint, locked" in out

    plain = make_package(tmp_path / "plain", mimic=False)
    with pytest.warns(
        RobotWarning, match="bellows_joint looks like a cover that follows torso_lift_joint"
    ) as record:
        robot = load_robot(plain, repair_inertia=True, visuals=False)
    assert len(record) == 1 and robot.extra_joints == ("bellows_joint",)
    with pytest.raises(Exception, match="is a <mimic> joint"):
        load_robot(urdf, repair_inertia=True, visuals=False, arms={"torso": ["bellows_joint"]})


WALK_SCENARIO = """\
name = "fetchlike-line"
duration = 0.2
dt = 0.002

[robot]
urdf = "fetchlike_description/robots/fetchlike.urdf"
repair_inertia = true

[reference.base]
type = "line"
start = [0.0, 0.0]
heading_deg = 0.0
speed = 0.3

[reference.arms.arm]
amplitude = 0.2
frequency = 1.0

[initial]
pose = [0.0, 0.05, 0.0]

[controllers.ctc]
[controllers.bsc]
"""


@pytest.mark.slow
def test_walk_through_a_ros_package(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Must show (issue 26): a ROS-style package made here (package.xml, robots/NAME.urdf,
    package:// STL collision meshes and COLLADA visuals, mesh-only wheels, a mimic cover, a
    degenerate inertia, a head and an arm) through inspect (no --package-dir), run with a
    replay, tune (default objective) then compare --gains, and replay, with documented
    flags only."""
    from ros_package import make_package

    urdf = make_package(tmp_path)
    package = urdf.parents[1]
    (tmp_path / "fetchlike.toml").write_text(WALK_SCENARIO, encoding="utf-8")
    scenario, out = str(tmp_path / "fetchlike.toml"), tmp_path / "out"

    assert main(["inspect", str(urdf), "--repair-inertia"]) == 0
    text = capsys.readouterr().out
    assert "arms torso: torso_lift_joint; head: head_pan_joint, head_tilt_joint; arm:" in text
    assert "from the wheels' meshes" in text and "'gripper_finger_link' repaired" in text

    run = ["run", scenario, "--out", str(out / "run"), "--no-figures", "--quiet"]
    assert main([*run, "--replay", str(out / "run.html")]) == 0
    capsys.readouterr()
    metrics = json.loads((out / "run" / "metrics.json").read_text(encoding="utf-8"))
    assert set(metrics["controllers"]) == {"ctc", "bsc"}
    assert (out / "run.html").stat().st_size > 10_000
    # what the replay draws: the package's COLLADA visuals, found without --package-dir
    from mmctrl.model.robot import load_robot

    with pytest.warns(UserWarning, match="mimic"):
        robot = load_robot(urdf, repair_inertia=True)
    assert robot.visual_model is not None
    paths = {Path(o.meshPath) for o in robot.visual_model.geometryObjects if o.meshPath}
    assert {p.suffix for p in paths} == {".dae"} and all(
        package.resolve() in p.parents for p in paths
    )

    tune = ["tune", scenario, "--controllers", "ctc", "--trials", "2", "--quiet", "--json"]
    assert main([*tune, "--out", str(out / "tune"), "--no-figures"]) == 0
    tuned = json.loads(capsys.readouterr().out)
    assert tuned["objective"] == "sse_position + sse_velocity"  # the documented default
    best = out / "tune" / "best.toml"
    assert best.is_file()

    compare = ["compare", scenario, "--controllers", "ctc", "--gains", str(best)]
    assert main([*compare, "--out", str(out / "cmp"), "--no-figures", "--quiet"]) == 0
    assert "with the gains of" in capsys.readouterr().out
    report = (out / "cmp" / "report.md").read_text(encoding="utf-8")
    assert "With the tuned gains" in report
    assert "peak tau [N m; N if prismatic]" in report  # the torso's force is in N (point 5)

    replay = ["replay", str(out / "run" / "ctc.npz"), "-o", str(out / "replay.html")]
    assert main([*replay, "--package-dir", str(package)]) == 0
    assert (out / "replay.html").stat().st_size > 10_000


def test_any_builtin_controller_on_any_scenario_in_any_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Points 6 and 8: ``run case-b --controller BSC`` runs BSC with its defaults (case-b
    has no BSC table), names in capitals are accepted, an unknown name is refused with a
    suggestion, and every ``--help`` footer lists exit codes 1 and 4."""
    argv = ["run", "case-b", "--duration", "0.05", "--no-figures", "--quiet", "--json"]
    assert main([*argv, "--controller", "BSC", "--out", str(tmp_path / "a")]) == 0
    assert list(json.loads(capsys.readouterr().out)["controllers"]) == ["bsc"]
    assert main([*argv, "--controller", "HSMN", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'hsmnn'" in err and err.count("\n") == 1
    compare = ["compare", "case-b", "--controllers", "CTC,Bsc", "--duration", "0.05"]
    compare += ["--no-figures", "--no-studies", "--quiet", "--json", "--out", str(tmp_path / "c")]
    assert main(compare) == 0
    assert list(json.loads(capsys.readouterr().out)["controllers"]) == ["ctc", "bsc"]
    for command in ("run", "compare", "sweep", "tune", "inspect", "replay"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "1 a bug in mmctrl" in text and "4 (sweep)" in text, command


def test_figures_read_right(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Point 5: the wheel torques carry their effort limits and plain tick labels (no symlog
    when nothing spikes), the tuning curve counts whole trials, and parameters are printed
    by their scenario key with sizes left to the robot said so."""
    import matplotlib.pyplot as plt

    from mmctrl.reports import plotting
    from mmctrl.reports.report import parameter_text
    from mmctrl.studies.experiment import run_scenario
    from mmctrl.studies.scenario import apply_overrides, load_scenario
    from mmctrl.studies.tune import _curve_figure, parse_objective

    scenario = apply_overrides(load_scenario("case-a-limited"), [], 0.05)
    results = run_scenario(scenario, ["ctc"])
    figures: list[object] = []
    monkeypatch.setattr(plotting, "_save", lambda fig, path: figures.append(fig) or path)
    plotting.figure_torques(results, tmp_path / "torques.png")
    limits = results["ctc"].log.meta["effort_limits"]
    for k, ax in enumerate(figures[-1].axes):  # type: ignore[attr-defined]
        flat = {
            float(line.get_ydata()[0]) for line in ax.get_lines() if len(set(line.get_ydata())) == 1
        }
        assert {limits[k], -limits[k]} <= flat
        assert ax.get_yscale() == "linear"
    spiky = plt.figure().add_subplot()
    plotting._symlog_if_spiky(spiky, [np.r_[np.full(99, 1.0), 500.0]])
    spiky.figure.canvas.draw()
    labels = [t.get_text() for t in spiky.get_yticklabels() if t.get_text()]
    assert spiky.get_yscale() == "symlog" and "e" not in "".join(labels), labels

    kept: list[object] = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    _curve_figure({"ctc": [3.0, 2.0, 2.5]}, parse_objective("sse_total"), tmp_path)
    ticks = kept[-1].axes[0].get_xticks()  # type: ignore[attr-defined]
    assert all(float(t).is_integer() for t in ticks), ticks

    assert parameter_text("lambda_", 2.0) == "lambda = 2.0"
    assert parameter_text("n_inputs", None) == "n_inputs = from the robot"


def test_scenario_traps(tmp_path: Path) -> None:
    """Point 7: a scalar friction or disturbance beyond a joint's effort limit is warned
    about (naming the joint), and an arm without a reference holds its initial pose."""
    from ros_package import make_package

    from mmctrl.errors import ScenarioWarning
    from mmctrl.studies.scenario import load_scenario

    make_package(tmp_path)
    body = WALK_SCENARIO.replace(
        "pose = [0.0, 0.05, 0.0]",
        "pose = [0.0, 0.05, 0.0]\narms = { head = [0.3, -0.2], arm = 0.1 }",
    )
    path = tmp_path / "s.toml"
    path.write_text(body + "\n[[uncertainty]]\ntime = 0.1\nfriction = 2.0\n", encoding="utf-8")
    with pytest.warns(
        ScenarioWarning, match=r"uncertainty.0.friction: .*head_pan_joint \(3.14 > 0.32\)"
    ):
        built = assembly.build(load_scenario(path))
    q_d = np.asarray(built.reference.arms.sample(0.0)[0])  # arm joints, eta order
    joints = built.robot.arm_joints
    head = [joints.index(j) for j in ("head_pan_joint", "head_tilt_joint")]
    assert q_d[head].tolist() == [0.3, -0.2]  # no [reference.arms.head]: its initial pose
    assert q_d[joints.index("torso_lift_joint")] == 0.0  # nor torso's: initial 0
    assert q_d[joints.index("shoulder_pan_joint")] == 0.0  # a table given: offset 0 as before
    path.write_text(body + "\n[[uncertainty]]\ntime = 0.1\ndisturbance = 1.0\n", "utf-8")
    with pytest.warns(ScenarioWarning, match=r"disturbance: .*head_pan_joint \(1 > 0.32\)"):
        assembly.build(load_scenario(path))


def test_base_path_from_a_waypoint_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Point 9 (base): ``type = "waypoints"`` reads ``t, x, y`` (or ``x, y`` with a speed)
    from a CSV beside the scenario, a C2 spline the cart follows exactly; a file outside
    the scenario's folder, too short a path or a stop is refused in one line."""
    from mmctrl.signals.reference import Waypoints
    from mmctrl.studies.scenario import load_scenario

    (tmp_path / "path.csv").write_text("t,x,y\n0,0,0\n1,1,0.2\n2,2,0\n3,3,-0.2\n", "utf-8")
    body = PLAIN.replace(
        'type = "line"\nstart = [0.0, 0.0]\nheading_deg = 0.0\nspeed = 0.5\n',
        'type = "waypoints"\nfile = "path.csv"\n',
    )
    path = tmp_path / "w.toml"
    path.write_text(body, encoding="utf-8")
    built = assembly.build(load_scenario(path))
    base = built.reference.base
    assert isinstance(base, Waypoints)
    t = np.linspace(0.0, 3.0, 30001)
    table = base.table(t)
    x, y, th, v, w = (table[:, k] for k in range(5))
    # the unicycle kinematics hold (derivatives by central differences)
    assert np.max(np.abs(np.gradient(x, t) - v * np.cos(th))[10:-10]) < 1e-6
    assert np.max(np.abs(np.gradient(y, t) - v * np.sin(th))[10:-10]) < 1e-6
    assert np.max(np.abs(np.gradient(th, t) - w)[10:-10]) < 1e-5
    assert table[10000, 0] == pytest.approx(1.0) and table[10000, 1] == pytest.approx(0.2)
    argv = ["run", str(path), "--out", str(tmp_path / "o"), "--no-figures", "--quiet"]
    assert main(argv) == 0
    (tmp_path / "xy.csv").write_text("x,y\n0,0\n1,0.2\n2,0\n", "utf-8")
    path.write_text(body.replace('"path.csv"', '"xy.csv"\nspeed = 1.0'), "utf-8")
    end = assembly.build(load_scenario(path)).reference.base.end
    assert end == pytest.approx(2 * np.hypot(1, 0.2))
    outside = tmp_path.parent / f"{tmp_path.name}-outside.csv"
    outside.write_text("0,0,0\n1,1,0\n", "utf-8")
    for file, word in [
        (f"../{outside.name}", "outside the scenario's folder"),
        ("missing.csv", "no such file"),
        ("xy.csv", "expected 3 columns"),
    ]:
        path.write_text(body.replace('"path.csv"', f'"{file}"'), "utf-8")
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and word in err, err
    # out and back along a line: the speed passes through 0 where it turns
    (tmp_path / "stop.csv").write_text("0,0,0\n1,1,0\n2,0,0\n3,-1,0\n", "utf-8")
    path.write_text(body.replace('"path.csv"', '"stop.csv"'), "utf-8")
    assert main(argv) == 2 and "speed falls to" in capsys.readouterr().err
    path.write_text(
        body.replace('"path.csv"', '"path.csv"').replace("duration = 0.3", "duration = 5.0"),
        "utf-8",
    )
    assert main(argv) == 2 and "the path ends at t = 3 s" in capsys.readouterr().err


def test_arm_references_from_a_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Point 9 (arms): ``[reference] arms_file`` names arm joints in its first line; each
    follows a C2 spline through its samples, the others keep their reference."""
    from ros_package import make_package

    from mmctrl.studies.scenario import load_scenario

    make_package(tmp_path)
    t = np.linspace(0.0, 0.4, 9)
    rows = "\n".join(f"{a:g},{0.3 * np.sin(5 * a):.12g},{0.1 * a:.12g}" for a in t)
    (tmp_path / "arms.csv").write_text(f"t,head_pan_joint,elbow_flex_joint\n{rows}\n", "utf-8")
    body = WALK_SCENARIO.replace(
        "[reference.base]", '[reference]\narms_file = "arms.csv"\n\n[reference.base]'
    )
    path = tmp_path / "s.toml"
    path.write_text(body, encoding="utf-8")
    with pytest.warns(UserWarning):
        built = assembly.build(load_scenario(path))
    joints = built.robot.arm_joints
    pan, elbow, lift = (
        joints.index(j) for j in ("head_pan_joint", "elbow_flex_joint", "shoulder_lift_joint")
    )
    q, dq, ddq = built.reference.arms.sample(0.125)
    assert q[pan] == pytest.approx(0.3 * np.sin(0.625), abs=1e-4)
    assert dq[pan] == pytest.approx(1.5 * np.cos(0.625), abs=5e-3)
    assert q[elbow] == pytest.approx(0.0125) and dq[elbow] == pytest.approx(0.1)
    assert ddq[elbow] == pytest.approx(0.0, abs=1e-9)
    assert q[lift] == pytest.approx(0.2 * np.sin(0.125))  # [reference.arms.arm] unchanged
    table = built.reference.table(np.array([0.125]))
    assert np.allclose(table[0, 7:], np.concatenate([q, dq, ddq]))
    (tmp_path / "arms.csv").write_text("t,nose_joint\n0,0\n1,1\n", "utf-8")
    argv = ["run", str(path), "--out", str(tmp_path / "o"), "--no-figures", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()[-1]  # after the robot's mimic warning
    assert err.startswith("mmctrl: error:") and "unknown: nose_joint" in err
