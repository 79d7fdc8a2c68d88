"""The constraint projection and the reduced model against closed forms and invariants."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import edit_urdf
from hypothesis import given, settings
from hypothesis import strategies as st

from mmctrl.model.dynamics import (
    ReducedDynamics,
    constraint_matrix,
    interaction,
    invariant_checks,
    mass_derivative,
)
from mmctrl.model.robot import Robot, bundled_urdf, load_robot


def rel_close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-9) -> bool:
    return bool(np.max(np.abs(np.asarray(a) - np.asarray(b))) <= rtol * max(1.0, np.max(np.abs(b))))


# ------------------------------------------------------------- closed forms (docs/model.md 1)


def test_platform_matches_closed_form_of_model_1_1(platform_urdf: Path) -> None:
    robot = load_robot(platform_urdf)
    assert robot.n == 2 and robot.radius == 0.15 and robot.half_track == 0.75
    dyn = ReducedDynamics(robot)
    q = robot.configuration(robot.coordinates((0.7, -1.2, 0.4)))
    m_c, d, m_w, b, r = 30.0, 0.3, 1.0, 0.75, 0.15
    I_c, I_w, I_m = 15.625, 0.005, 0.0025
    m = m_c + 2 * m_w
    inertia = I_c + m_c * d**2 + 2 * m_w * b**2 + 2 * I_m
    expected_M = np.diag([m + 2 * I_w / r**2, inertia + 2 * I_w * b**2 / r**2])
    assert np.allclose(np.diag(expected_M), [32.444444, 19.705], atol=1e-6)
    for omega in (-1.3, 0.0, 0.8):
        terms = dyn.terms(q, np.array([0.6, omega]))
        assert rel_close(terms.Mbar, expected_M)
        assert rel_close(terms.Cbar, [[0, -m_c * d * omega], [m_c * d * omega, 0]])
        assert rel_close(terms.Bbar, np.array([[1, 1], [b, -b]]) / r)
        assert rel_close(terms.Gbar, np.zeros(2))


def test_base_matches_closed_form_of_model_1_2(base_only: Robot) -> None:
    dyn = ReducedDynamics(base_only)
    q = base_only.configuration(base_only.coordinates((1.0, 2.0, -0.3)))
    terms = dyn.terms(q, np.array([0.5, 1.1]))
    assert rel_close(terms.Mbar, np.diag([10.0, 5.0]))
    assert rel_close(terms.Cbar, np.zeros((2, 2)))
    assert rel_close(terms.Bbar, [[20.0, 20.0], [10.0, -10.0]])


def test_eta_and_tau_conventions(dual_arm: Robot) -> None:
    assert dual_arm.eta_names[:2] == ("v", "omega")
    assert dual_arm.tau_names[:2] == ("wheel_right_joint", "wheel_left_joint")
    assert set(dual_arm.arm_joints) == {
        "right_arm_joint1",
        "right_arm_joint2",
        "left_arm_joint1",
        "left_arm_joint2",
    }
    # arm joints in Pinocchio's model order (velocity index increasing)
    assert list(dual_arm.arm_v_indices) == sorted(dual_arm.arm_v_indices)
    assert dual_arm.tau_names[2:] == dual_arm.eta_names[2:]
    subs = dual_arm.subsystems()
    assert [dual_arm.eta_names[i] for i in subs["right"]] == [
        "right_arm_joint1",
        "right_arm_joint2",
    ]


def _flip_left_wheel(root) -> None:  # type: ignore[no-untyped-def]
    for joint in root.iter("joint"):
        if joint.get("name") == "wheel_left_joint":
            joint.find("axis").set("xyz", "0 -1 0")


def _rotate_right_wheel(root) -> None:  # type: ignore[no-untyped-def]
    # axis along the joint's z, the joint frame rolled by -90 deg: z maps to +y
    for joint in root.iter("joint"):
        if joint.get("name") == "wheel_right_joint":
            joint.find("axis").set("xyz", "0 0 1")
            joint.find("origin").set("rpy", "-1.5707963267948966 0 0")
    for link in root.iter("link"):  # the same physical wheel: its spin axis is now local z
        if link.get("name") == "wheel_right_link":
            link.find("inertial/inertia").set("iyy", "0.0025")
            link.find("inertial/inertia").set("izz", "0.005")


def test_flipped_wheel_axis_is_handled(dual_arm: Robot, tmp_path: Path) -> None:
    flipped = load_robot(
        edit_urdf(bundled_urdf("dual-arm"), tmp_path / "flip.urdf", _flip_left_wheel),
        arms=dual_arm.arms,
    )
    assert flipped.left_wheel.axis_sign == -1.0 and flipped.right_wheel.axis_sign == 1.0
    a, b = ReducedDynamics(dual_arm), ReducedDynamics(flipped)
    assert np.max(np.abs(b.A @ b.S)) < 1e-15
    q = dual_arm.configuration(dual_arm.coordinates((0, 0, 0.2), {"left_arm_joint1": 0.3}))
    assert rel_close(a.mass(q), b.mass(q))
    # a positive torque about a flipped axis drives the robot the other way
    assert rel_close(b.Bbar[:, 1], -a.Bbar[:, 1])
    assert rel_close(b.Bbar[:, 0], a.Bbar[:, 0])
    # and rolling forward turns the flipped wheel backwards about its own axis
    assert b.S[flipped.left_wheel.v_index, 0] == pytest.approx(-1 / 0.15)


def test_wheel_axis_from_a_rotated_joint_frame(dual_arm: Robot, tmp_path: Path) -> None:
    rotated = load_robot(
        edit_urdf(bundled_urdf("dual-arm"), tmp_path / "rot.urdf", _rotate_right_wheel),
        arms=dual_arm.arms,
    )
    assert rotated.right_wheel.axis_sign == 1.0
    a, b = ReducedDynamics(dual_arm), ReducedDynamics(rotated)
    q = dual_arm.configuration(dual_arm.coordinates((0, 0, 0)))
    assert rel_close(a.mass(q), b.mass(q), 1e-9)
    assert rel_close(a.Bbar, b.Bbar)


def test_subsystem_blocks_and_interaction(dual_arm: Robot) -> None:
    dyn = ReducedDynamics(dual_arm)
    q = dual_arm.configuration(
        dual_arm.coordinates((0, 0, 0), {"right_arm_joint1": 0.4, "left_arm_joint2": -0.7})
    )
    eta = np.array([0.5, 0.9, 0.1, -0.2, 0.3, 0.4])
    eta_dot = np.array([0.1, -0.3, 1.0, 0.5, -0.5, 0.2])
    terms = dyn.terms(q, eta)
    assert terms.block("Mbar", "base", "base").shape == (2, 2)
    assert terms.block("Mbar", "right", "left").shape == (2, 2)
    # the arms are coupled only through the base
    assert np.allclose(terms.block("Mbar", "right", "left"), 0.0)
    # the subsystem equations add up to the full reduced model (eqs. 4-7)
    rhs = terms.Mbar @ eta_dot + terms.Cbar @ eta
    for name, idx in terms.subsystems.items():
        own = terms.Mbar[np.ix_(idx, idx)] @ eta_dot[idx] + terms.Cbar[np.ix_(idx, idx)] @ eta[idx]
        others = sum(
            interaction(terms, eta, eta_dot, of=name, by=other)
            for other in terms.subsystems
            if other != name
        )
        assert np.allclose(own + others, rhs[idx], atol=1e-12)


# -------------------------------------------------------------- invariants (docs/model.md 2)

angles = st.floats(-np.pi, np.pi, allow_nan=False)
rates = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(
    pose=st.tuples(st.floats(-5, 5), st.floats(-5, 5), angles),
    joints=st.lists(angles, min_size=6, max_size=6),
    eta=st.lists(rates, min_size=6, max_size=6),
)
def test_invariants_on_random_states(
    dual_arm: Robot, pose: tuple[float, float, float], joints: list[float], eta: list[float]
) -> None:
    dyn = ReducedDynamics(dual_arm)
    coords = dual_arm.coordinates(pose)
    coords[3:] = joints
    q = dual_arm.configuration(coords)
    e = np.array(eta)
    checks = invariant_checks(dyn, q, e)
    Mbar = dyn.mass(q)
    scale = max(1.0, float(np.max(np.abs(Mbar))) * max(1.0, float(np.max(np.abs(e)))))
    assert checks["AS_max_abs"] < 1e-14
    assert checks["Mbar_spd"]
    assert checks["passivity_max_abs"] < 1e-6 * scale
    assert checks["nle_max_abs"] < 1e-10 * scale
    # bias = Cbar eta + Gbar
    assert np.allclose(dyn.bias(q, e), dyn.coriolis(q, e) @ e + dyn.gravity(q), atol=1e-10)


def test_mass_derivative_matches_christoffel_identity(dual_arm: Robot) -> None:
    dyn = ReducedDynamics(dual_arm)
    q = dual_arm.configuration(dual_arm.coordinates((0, 0, 0), {"right_arm_joint2": 1.0}))
    eta = np.array([0.2, 0.5, 1.0, -1.0, 0.5, 2.0])
    C = dyn.coriolis(q, eta)
    assert np.allclose(mass_derivative(dyn, q, eta), C + C.T, atol=1e-6)


def test_constraint_rows_are_no_slip_and_rolling(dual_arm: Robot) -> None:
    A = constraint_matrix(dual_arm)
    assert A.shape == (3, dual_arm.nv)
    v = ReducedDynamics(dual_arm).velocity(np.array([1.0, 0, 0, 0, 0, 0]))
    assert v[1] == 0.0  # no side slip
    assert v[dual_arm.right_wheel.v_index] == pytest.approx(1 / 0.15)
    assert np.allclose(A @ v, 0.0)
    # and Pinocchio's own kinematics of that velocity: the base moves at 1 m/s along its
    # heading, without side slip or rotation (the root joint's velocity in its frame)
    data = dual_arm.model.createData()
    q = dual_arm.configuration(dual_arm.neutral_coordinates())
    pin.forwardKinematics(dual_arm.model, data, q, v)
    assert dual_arm.model.names[1] == "root_joint"
    assert np.allclose(data.v[1].linear, [1.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(data.v[1].angular, 0.0, atol=1e-12)
