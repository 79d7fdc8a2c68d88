"""Other mobile manipulators from their URDFs: TIAGo, locked joints, generic reduction."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import MmctrlCli, edit_urdf
from lxml import etree

from mmctrl.errors import RobotDescriptionError
from mmctrl.model.dynamics import ReducedDynamics, invariant_checks
from mmctrl.model.robot import Robot, bundled_urdf, load_robot
from mmctrl.model.robots_erd import example_robot, example_robot_names

pytest.importorskip("example_robot_data")


def _wheeled_candidates() -> list[str]:
    """example-robot-data robots whose URDF has at least two continuous *wheel* joints."""
    out = []
    for name in example_robot_names():
        found = example_robot(name)
        if found is None:
            continue
        root = etree.parse(str(found.urdf)).getroot()
        wheels = [
            j
            for j in root.iter("joint")
            if j.get("type") == "continuous" and "wheel" in j.get("name", "")
        ]
        if len(wheels) >= 2:
            out.append(name)
    return out


CANDIDATES = _wheeled_candidates()


@pytest.fixture(scope="module")
def tiago_dual() -> Robot:
    return load_robot("tiago_dual", visuals=False)


def test_tiago_dual_inspect_json_with_no_flags(mmctrl_cli: MmctrlCli) -> None:
    result = mmctrl_cli("inspect", "tiago_dual", "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["wheels"]["right"] == "wheel_right_joint"
    assert info["wheels"]["radius"] == pytest.approx(0.0985)
    assert info["wheels"]["half_track"] == pytest.approx(0.2022)
    # torso lift and two 7-DoF arms: 2 + 1 + 14
    assert info["reduced_dim"] == 17 and len(info["arm_joints"]) == 15
    assert info["checks"]["AS_max_abs"] < 1e-14 and info["checks"]["Mbar_spd"]
    assert info["checks"]["passivity_max_abs"] < 1e-6


def test_tiago_dual_base_block_matches_a_hand_check(tiago_dual: Robot) -> None:
    """Mbar's base block from first principles: total mass, yaw inertia about P0, wheels."""
    robot = tiago_dual
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(robot.neutral_coordinates())
    pin.forwardKinematics(model, data, q)
    total = pin.Inertia.Zero()
    for j in range(1, model.njoints):
        total = total + data.oMi[j].act(model.inertias[j])
    m, c = total.mass, total.lever
    wheel_terms = []
    for wheel in (robot.right_wheel, robot.left_wheel):
        body = model.inertias[wheel.joint_id]  # in the wheel joint frame
        axis = model.jointPlacements[wheel.joint_id].rotation.T @ np.array([0.0, 1.0, 0.0])
        spin = axis @ body.inertia @ axis + body.mass * np.sum(np.cross(axis, body.lever) ** 2)
        wheel_terms.append(spin)
    r, b = robot.radius, robot.half_track
    yaw = total.inertia[2, 2] + m * (c[0] ** 2 + c[1] ** 2)  # about the vertical through P0
    expected = np.array(
        [
            [m + sum(wheel_terms) / r**2, -m * c[1] + b * (wheel_terms[0] - wheel_terms[1]) / r**2],
            [0.0, yaw + sum(wheel_terms) * b**2 / r**2],
        ]
    )
    expected[1, 0] = expected[0, 1]
    Mbar = ReducedDynamics(robot).mass(q)
    assert np.max(np.abs(Mbar[:2, :2] - expected)) < 1e-9 * np.max(np.abs(expected)), (
        Mbar[:2, :2] - expected
    )
    # the locked casters, suspension, hands and head keep their mass on the base
    full = pin.buildModelFromUrdf(str(robot.source), pin.JointModelPlanar())
    assert m == pytest.approx(sum(i.mass for i in full.inertias), rel=1e-12)


@pytest.mark.parametrize("name", CANDIDATES)
def test_invariants_on_wheeled_example_robots(name: str) -> None:
    try:
        robot = load_robot(name, visuals=False)
    except RobotDescriptionError as exc:
        # e.g. four driving wheels (skid steer) is not a differential drive: a clear refusal
        assert "wheel" in str(exc) and "\n" not in str(exc)
        pytest.skip(f"{name} has no differential-drive base: {exc}")
    if not robot.arm_joints:
        pytest.skip(f"{name} has no arm")
    dyn = ReducedDynamics(robot)
    rng = np.random.default_rng(1)
    for _ in range(3):
        coords = robot.coordinates(tuple(rng.uniform(-1, 1, 3)))
        coords[robot.arm_coordinate_indices()] = rng.uniform(-0.5, 0.5, len(robot.arm_joints))
        # prismatic torso: stay inside its stroke
        q = robot.configuration(coords)
        q = np.clip(q, robot.model.lowerPositionLimit, robot.model.upperPositionLimit)
        checks = invariant_checks(dyn, q, rng.uniform(-1, 1, robot.n))
        assert checks["AS_max_abs"] < 1e-14
        assert checks["Mbar_spd"]
        assert checks["passivity_max_abs"] < 1e-5
        assert checks["nle_max_abs"] < 1e-8


def test_generic_reduction_single_arm_and_long_arms(tmp_path: Path) -> None:
    """One arm, or a 7-joint arm: nothing assumes two 2-link arms."""

    def one_arm(root: etree._Element) -> None:
        for element in list(root):
            if "left_arm" in (element.get("name") or ""):
                root.remove(element)

    robot = load_robot(edit_urdf(bundled_urdf("dual-arm"), tmp_path / "one.urdf", one_arm))
    assert robot.n == 4 and list(robot.arms) == ["right_arm"]
    checks = invariant_checks(
        ReducedDynamics(robot), robot.configuration(robot.neutral_coordinates()), np.ones(4)
    )
    assert checks["Mbar_spd"] and checks["AS_max_abs"] < 1e-14

    def long_arm(root: etree._Element) -> None:
        parent = "right_arm_link2"
        for k in range(3, 8):
            link = etree.SubElement(root, "link", name=f"right_arm_link{k}")
            inertial = etree.SubElement(link, "inertial")
            etree.SubElement(inertial, "origin", xyz="0.1 0 0", rpy="0 0 0")
            etree.SubElement(inertial, "mass", value="1")
            etree.SubElement(
                inertial, "inertia", ixx="0.01", ixy="0", ixz="0", iyy="0.01", iyz="0", izz="0.01"
            )
            joint = etree.SubElement(root, "joint", name=f"right_arm_joint{k}", type="revolute")
            etree.SubElement(joint, "parent", link=parent)
            etree.SubElement(joint, "child", link=f"right_arm_link{k}")
            etree.SubElement(joint, "origin", xyz="0.2 0 0", rpy="0 0 0")
            etree.SubElement(joint, "axis", xyz="0 0 1" if k % 2 else "0 1 0")
            etree.SubElement(joint, "limit", lower="-3", upper="3", effort="10", velocity="5")
            parent = f"right_arm_link{k}"

    robot = load_robot(edit_urdf(bundled_urdf("dual-arm"), tmp_path / "long.urdf", long_arm))
    assert robot.n == 2 + 2 + 7
    assert len(robot.arms["right_arm"]) == 7
    dyn = ReducedDynamics(robot)
    checks = invariant_checks(dyn, robot.configuration(robot.neutral_coordinates()), np.ones(11))
    assert checks["Mbar_spd"] and checks["passivity_max_abs"] < 1e-6


def test_locked_joint_keeps_its_mass_on_the_parent(dual_arm: Robot) -> None:
    locked = load_robot("dual-arm", lock={"right_arm_joint1": 0.0, "right_arm_joint2": 0.0})
    assert locked.n == 4 and "right" not in locked.arms
    q_full = dual_arm.configuration(dual_arm.neutral_coordinates())
    q_locked = locked.configuration(locked.neutral_coordinates())
    M_full = ReducedDynamics(dual_arm).mass(q_full)
    M_locked = ReducedDynamics(locked).mass(q_locked)
    # the base block is the same: the locked arm's 10 kg still ride on the platform
    assert np.allclose(M_full[:2, :2], M_locked[:2, :2], atol=1e-12)


def test_arm_and_wheel_names_that_do_not_exist_list_the_ones_that_do() -> None:
    with pytest.raises(
        RobotDescriptionError, match="joint 'elbow' does not exist.*right_arm_joint1"
    ):
        load_robot("dual-arm", arms={"right": ["elbow"]})
    with pytest.raises(RobotDescriptionError, match="neither wheels, arm joints nor locked"):
        load_robot("dual-arm", arms={"right": ["right_arm_joint1", "right_arm_joint2"]})


def test_tiago_dual_circle_scenario_runs_with_hsmnn_and_ctc() -> None:
    """The built-in TIAGo scenario, shortened to 3 s (the payload step is at 2 s)."""
    from mmctrl.studies.experiment import run_scenario
    from mmctrl.studies.scenario import load_scenario

    limited = load_scenario("tiago-dual-circle").with_value("duration", 3.0)
    scenario = limited.with_value("plant.actuators.limits", "none")
    results = run_scenario(scenario, ["hsmnn", "ctc"])
    for name, result in results.items():
        assert result.status == "ok", name
        assert result.log.eta.shape[1] == 17
    # unlimited, HSMNN has pulled the large initial error in and keeps it after the payload
    assert results["hsmnn"].metrics["final_position_error"] < 0.2
    assert results["hsmnn"].metrics["sse_position"] < results["ctc"].metrics["sse_position"]
    # under the URDF's limits (the default) the 6 N m wheels saturate: the saturation-aware
    # HSMNN commands within them (no wind-up: the paper's law ends metres off) but its SSE
    # stays above CTC's; no applied torque passes a limit
    urdf = run_scenario(limited, ["hsmnn", "ctc"])
    assert urdf["hsmnn"].metrics["sse_position"] > urdf["ctc"].metrics["sse_position"]
    assert urdf["hsmnn"].metrics["final_position_error"] < 1.0  # the paper's law: metres off
    for name, result in urdf.items():
        limits = np.array(result.log.meta["effort_limits"], dtype=float)
        assert limits[:2].tolist() == [6.0, 6.0]
        assert np.all(np.abs(result.log.tau) <= limits)
        peak = np.max(np.abs(result.log.tau_cmd[:, :2]))
        assert peak == 6.0 if name == "hsmnn" else peak > 6.0  # the limit acted


def test_wheel_radius_from_the_mesh_when_no_cylinder(tmp_path: Path) -> None:
    """TIAGo's wheels without their collision spheres: the radius comes from wheel.stl."""
    found = example_robot("tiago_no_hand")
    assert found is not None

    def drop_wheel_collisions(root: etree._Element) -> None:
        for link in root.iter("link"):
            if link.get("name") in ("wheel_right_link", "wheel_left_link"):
                for collision in link.findall("collision"):
                    link.remove(collision)

    path = edit_urdf(found.urdf, tmp_path / "tiago_mesh_wheels.urdf", drop_wheel_collisions)
    defaults = found.defaults()
    robot = load_robot(
        path,
        lock=defaults["lock"],
        wheels=defaults["wheels"],
        package_dirs=found.package_dirs,
        repair_inertia=True,
        visuals=False,
    )
    assert robot.radius == pytest.approx(0.0985, abs=1e-3)
