"""A newcomer's robots: passive casters, glob locks, extra arm joints, four driving wheels,
did-you-mean suggestions and the small command-line points (issue 12, points 3 and 9)."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import edit_urdf
from lxml import etree

from mmctrl.cli import main
from mmctrl.errors import MmctrlError, ParameterError, RobotDescriptionError, RobotWarning
from mmctrl.model.robot import bundled_urdf, load_robot
from mmctrl.studies import assembly

E = etree.SubElement


def _inertial(link: etree._Element, mass: float, inertia: float) -> None:
    inertial = E(link, "inertial")
    E(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    E(inertial, "mass", value=str(mass))
    E(inertial, "inertia", ixx=str(inertia), ixy="0", ixz="0", iyy=str(inertia), iyz="0")
    inertial[-1].set("izz", str(inertia))


def _add_caster(root: etree._Element, where: str, x: float) -> None:
    """A swivel (vertical axis) on the base and a caster wheel (horizontal axis) below it."""
    swivel = E(root, "link", name=f"caster_{where}_swivel_link")
    _inertial(swivel, 0.1, 1e-4)
    wheel = E(root, "link", name=f"caster_{where}_wheel_link")
    _inertial(wheel, 0.2, 1e-4)
    for tag in ("visual", "collision"):
        shape = E(wheel, tag)
        E(shape, "origin", xyz="0 0 0", rpy=f"{math.pi / 2} 0 0")
        E(E(shape, "geometry"), "cylinder", radius="0.02", length="0.02")
    joint = E(root, "joint", name=f"caster_{where}_swivel", type="continuous")
    E(joint, "parent", link="base_link")
    E(joint, "child", link=f"caster_{where}_swivel_link")
    E(joint, "origin", xyz=f"{x} 0 -0.01", rpy="0 0 0")
    E(joint, "axis", xyz="0 0 1")
    joint = E(root, "joint", name=f"caster_{where}_wheel", type="continuous")
    E(joint, "parent", link=f"caster_{where}_swivel_link")
    E(joint, "child", link=f"caster_{where}_wheel_link")
    E(joint, "origin", xyz="-0.02 0 -0.02", rpy="0 0 0")
    E(joint, "axis", xyz="0 1 0")


def _with_casters(root: etree._Element) -> None:
    root.set("name", "base_with_casters")
    _add_caster(root, "front", 0.3)
    _add_caster(root, "back", -0.3)


@pytest.fixture(scope="module")
def caster_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("casters")
    return edit_urdf(bundled_urdf("diff-drive-base"), folder / "my_base.urdf", _with_casters)


CASTER_JOINTS = [
    "caster_back_swivel",
    "caster_back_wheel",
    "caster_front_swivel",
    "caster_front_wheel",
]


# ------------------------------------------------------------------ passive casters


def test_two_passive_casters_are_detected_and_locked(caster_urdf: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", RobotWarning)  # nothing to warn about
        robot = load_robot(caster_urdf, visuals=False)
    assert sorted(j for chain in robot.casters for j in chain) == CASTER_JOINTS
    assert all(robot.locked[j] == 0.0 for j in CASTER_JOINTS)
    assert robot.arm_joints == () and robot.n == 2
    # the casters' mass rides on the base
    assert sum(i.mass for i in robot.model.inertias) == pytest.approx(10.0 + 2 * 0.3)
    assert robot.name == "base_with_casters"  # the URDF's <robot name>, not "my_base"


def test_inspect_says_so_in_one_line(caster_urdf: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(caster_urdf)]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.strip().startswith("casters")]
    assert len(lines) == 1
    assert lines[0].strip().startswith("casters: 2 detected and locked (caster_back_swivel")
    assert out.startswith("base_with_casters:")


def test_casters_run_a_short_closed_loop_without_diverging(caster_urdf: Path) -> None:
    from mmctrl.studies.experiment import run_scenario
    from mmctrl.studies.scenario import load_scenario

    scenario = load_scenario("case-b").with_value("duration", 0.5)
    results = {}
    for urdf in ("diff-drive-base", str(caster_urdf)):
        result = run_scenario(scenario.with_value("robot.urdf", urdf), ["ctc"])["ctc"]
        assert result.status == "ok" and np.all(np.isfinite(result.log.eta))
        results[urdf] = result.metrics
    # 0.6 kg of locked casters on a 10 kg base: CTC tracks as it does without them
    plain, casters = results.values()
    for key in ("final_position_error", "sse_position"):
        assert casters[key] == pytest.approx(plain[key], rel=0.02)


def test_overriding_the_caster_rule(caster_urdf: Path) -> None:
    # naming a caster joint leaves that caster to the caller
    with pytest.warns(RobotWarning, match="1 joint becomes an arm joint.*caster_front_wheel"):
        robot = load_robot(caster_urdf, visuals=False, lock={"caster_front_swivel": 0.3})
    assert robot.casters == (("caster_back_swivel", "caster_back_wheel"),)
    assert robot.locked["caster_front_swivel"] == 0.3
    assert robot.arm_joints == ("caster_front_wheel",)
    # switched off: the casters become arm joints, and a warning lists them
    with pytest.warns(RobotWarning, match="4 joints become arm joints.*caster_back_swivel"):
        robot = load_robot(caster_urdf, visuals=False, auto_lock_casters=False)
    assert robot.casters == () and sorted(robot.arm_joints) == CASTER_JOINTS
    assert robot.extra_joints and set(robot.extra_joints) == set(CASTER_JOINTS)


def test_no_auto_lock_casters_flag(caster_urdf: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(caster_urdf), "--no-auto-lock-casters", "--json"]) == 0
    captured = capsys.readouterr()
    assert '"casters": []' in captured.out
    warning = [line for line in captured.err.splitlines() if line.startswith("mmctrl: warning:")]
    assert len(warning) == 1 and "caster_front_wheel" in warning[0]


def test_caster_rule_leaves_arms_and_driving_wheels_alone() -> None:
    robot = load_robot("dual-arm", visuals=False)
    assert robot.casters == () and robot.n == 6 and robot.extra_joints == ()


# ---------------------------------------------------------------------- glob locks


def test_lock_accepts_glob_patterns(caster_urdf: Path) -> None:
    robot = load_robot(caster_urdf, visuals=False, lock={"caster_*": 0.1, "caster_back_wheel": 0.2})
    assert robot.casters == ()  # named by the pattern: the caller's choice
    assert robot.locked == {
        "caster_back_swivel": 0.1,
        "caster_back_wheel": 0.2,  # an exact name wins over a pattern
        "caster_front_swivel": 0.1,
        "caster_front_wheel": 0.1,
    }
    robot = load_robot("dual-arm", visuals=False, lock={"right_arm_joint?": 0.0})
    assert list(robot.arms) == ["left"] and robot.n == 4


def test_a_pattern_that_matches_nothing_is_an_error_naming_close_joints(
    caster_urdf: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inspect", str(caster_urdf), "--lock", "castor_*=0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "'castor_*' matches no joint" in err and "close joint names: caster_" in err


def test_scenario_lock_table_takes_patterns(caster_urdf: Path, tmp_path: Path) -> None:
    from mmctrl.studies.scenario import load_scenario

    text = (Path(__file__).parents[1] / "mmctrl" / "scenarios" / "case-b.toml").read_text()
    text = text.replace(
        'urdf = "diff-drive-base"',
        f'urdf = "{caster_urdf.as_posix()}"\n'
        'auto_lock_casters = false\n[robot.lock]\n"caster_*_wheel" = 0.5',
    )
    path = tmp_path / "casters.toml"
    path.write_text(text)
    with pytest.warns(RobotWarning, match="caster_back_swivel"):
        robot = assembly.load_robot(load_scenario(path))
    assert robot.locked == {"caster_back_wheel": 0.5, "caster_front_wheel": 0.5}
    path.write_text(text.replace("auto_lock_casters = false", "auto_lock_casters = 1"))
    with pytest.raises(MmctrlError, match="auto_lock_casters: must be true or false"):
        load_scenario(path)


# --------------------------------------------------------------- extra arm joints


def _add_fingers(root: etree._Element) -> None:
    """Two fingers on the right arm's last link; the second mimics the first."""
    for k, side in enumerate(("a", "b")):
        link = E(root, "link", name=f"finger_{side}_link")
        _inertial(link, 0.05, 1e-5)
        joint = E(root, "joint", name=f"finger_{side}_joint", type="prismatic")
        E(joint, "parent", link="right_arm_link2")
        E(joint, "child", link=f"finger_{side}_link")
        E(joint, "origin", xyz=f"0.5 {0.02 if k else -0.02} 0", rpy="0 0 0")
        E(joint, "axis", xyz=f"0 {1 if k else -1} 0")
        E(joint, "limit", lower="0", upper="0.04", effort="10", velocity="1")
        if k:
            E(joint, "mimic", joint="finger_a_joint")


def test_joints_beyond_the_arm_chains_are_listed_and_can_be_excluded(tmp_path: Path) -> None:
    path = edit_urdf(bundled_urdf("dual-arm"), tmp_path / "fingers.urdf", _add_fingers)
    with pytest.warns(RobotWarning) as record:
        robot = load_robot(path, visuals=False)
    assert len(record) == 2
    mimic, message = (str(r.message) for r in record)
    # the <mimic> joint follows finger_a: locked, never an actuator of its own (issue 26)
    assert "locked 1 <mimic> joint" in mimic and "finger_b_joint (follows finger_a_joint)" in mimic
    assert robot.mimics == {"finger_b_joint": "finger_a_joint"}
    assert "\n" not in message and "1 joint becomes an arm joint" in message
    assert "finger_a_joint" in message and "finger_b_joint" not in message
    assert "--arm" in message and "--lock" in message
    assert robot.extra_joints == ("finger_a_joint",) and robot.n == 7
    arms = {
        "right": ["right_arm_joint1", "right_arm_joint2"],
        "left": ["left_arm_joint1", "left_arm_joint2"],
    }
    with pytest.warns(RobotWarning, match="locked 1 joint outside the named arms"):
        robot = load_robot(path, visuals=False, arms=arms)
    assert robot.n == 6 and robot.locked == {"finger_a_joint": 0.0, "finger_b_joint": 0.0}
    # an arm-like chain left out is still an error, not locked behind the caller's back
    with pytest.raises(RobotDescriptionError, match="neither wheels, arm joints nor locked"):
        load_robot(path, visuals=False, arms={"right": arms["right"]})


# --------------------------------------------------------- four driving wheels (tiago_pro)


def test_tiago_pro_is_refused_with_what_is_missing() -> None:
    pytest.importorskip("example_robot_data")
    with pytest.raises(RobotDescriptionError) as info:
        load_robot("tiago_pro", visuals=False)
    message = str(info.value)
    assert "\n" not in message
    assert "four-wheel (skid-steer) drive is not supported" in message
    assert "one differential pair on a common axle" in message
    assert "--wheels RIGHT,LEFT (or [robot] wheels in a scenario)" in message
    assert "wheels=(" not in message


def test_tiago_pro_with_one_pair_chosen_warns_about_its_fingers() -> None:
    pytest.importorskip("example_robot_data")
    kwargs = {
        "wheels": ("wheel_front_right_joint", "wheel_front_left_joint"),
        "visuals": False,
    }
    with pytest.warns(RobotWarning) as record:
        robot = load_robot("tiago_pro", **kwargs)  # type: ignore[arg-type]
    extra = set(robot.extra_joints)
    assert {"wheel_rear_left_joint", "wheel_rear_right_joint"} <= extra
    assert "gripper_left_finger_joint" in extra and "arm_left_7_joint" not in extra
    # its grippers' 10 <mimic> joints are locked (issue 26), the rest listed
    assert "locked 10 <mimic> joints" in str(record[0].message)
    assert robot.mimics["gripper_left_inner_finger_left_joint"] == "gripper_left_finger_joint"
    assert "4 joints become arm joints" in str(record[1].message)
    arms = {
        "torso": ["torso_lift_joint"],
        "left": [f"arm_left_{i}_joint" for i in range(1, 8)],
        "right": [f"arm_right_{i}_joint" for i in range(1, 8)],
    }
    with pytest.warns(RobotWarning, match="locked 4 joints outside the named arms"):
        robot = load_robot("tiago_pro", arms=arms, lock={"head_*": 0.0}, **kwargs)  # type: ignore[arg-type]
    assert robot.n == 2 + 15


# -------------------------------------------------------------------- did you mean


def test_did_you_mean_for_robots_controllers_scenarios_and_joints(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from mmctrl.controllers import make_controller
    from mmctrl.model.dynamics import ReducedDynamics

    assert main(["inspect", "dual_arm"]) == 2
    assert "did you mean 'dual-arm'" in capsys.readouterr().err
    assert main(["run", "case-b", "--controller", "hsmn", "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'hsmnn'" in err and len(err.strip().splitlines()) == 1
    assert main(["run", "case_b", "--quiet"]) == 2
    assert "did you mean 'case-b'" in capsys.readouterr().err
    assert main(["inspect", "dual-arm", "--joint", "rigt_arm_joint1=1"]) == 2
    assert "did you mean 'right_arm_joint1'" in capsys.readouterr().err
    robot = load_robot("dual-arm", visuals=False)
    with pytest.raises(ParameterError, match="did you mean 'hsmnn'"):
        make_controller("hsmn", ReducedDynamics(robot))


def test_messages_speak_plain_words(tmp_path: Path) -> None:
    with pytest.raises(RobotDescriptionError) as info:
        load_robot("dual-arm", wheels=("right_arm_joint1", "wheel_left_joint"))
    message = str(info.value)
    assert "revolute joint on the base" in message
    assert "JointModel" not in message and "root_joint" not in message

    def no_cylinders(root: etree._Element) -> None:
        for geometry in root.iter("geometry"):
            for shape in list(geometry):
                if shape.tag == "cylinder":
                    geometry.remove(shape)
                    E(geometry, "box", size="0.1 0.1 0.1")

    path = edit_urdf(bundled_urdf("diff-drive-base"), tmp_path / "b.urdf", no_cylinders)
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(path, visuals=False)
    message = str(info.value)
    assert "--wheels RIGHT,LEFT (or [robot] wheels in a scenario)" in message
    assert "wheels=(" not in message


# ------------------------------------------------------------------ small CLI points


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    import mmctrl

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"mmctrl {mmctrl.__version__}"


def test_list_shows_only_wheeled_example_robots_without_building_models(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    erd = pytest.importorskip("mmctrl.model.robots_erd")
    if not erd.example_robot_names():
        pytest.skip("example-robot-data is not installed")
    import pinocchio as pin

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("mmctrl list built a Pinocchio model")

    monkeypatch.setattr(pin, "buildModelFromUrdf", refuse)
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    wheeled = next(line for line in out.splitlines() if "example-robot-data, wheeled" in line)
    names = wheeled.split(":", 1)[1].replace(" ", "").split(",")
    assert "tiago_dual" in names
    for arm_only in ("ur5", "panda", "talos", "solo12", "pr2"):
        assert arm_only not in names
    assert "tiago_pro" in out.split(wheeled, 1)[1]  # listed apart: several driving axles


def test_inspect_title_names_the_joint_values(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "dual-arm", "--joint", "right_arm_joint1=0.5"]) == 0
    out = capsys.readouterr().out
    assert "Mbar at right_arm_joint1 = 0.5" in out and "neutral" not in out
    assert main(["inspect", "dual-arm"]) == 0
    assert "Mbar at the neutral configuration" in capsys.readouterr().out
