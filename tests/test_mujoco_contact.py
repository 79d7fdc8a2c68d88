"""The MuJoCo plant's contacts against closed forms (docs/plants.md section 7): static load
sharing, a pure turn beyond traction, the wheelie threshold, the static tip-over angle, on
Case B's base, the Case A robot and TIAGo."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mmctrl.model.robot import Robot, load_robot
from mmctrl.plants.reduced import OK, STATE_TIPPED

mujoco = pytest.importorskip("mujoco")

from mmctrl.plants.mujoco import MujocoPlant, MujocoSettings  # noqa: E402

G = 9.81


@pytest.fixture(scope="module")
def robots(base_only: Robot) -> dict[str, Robot]:
    """The three robots, the arms locked at the neutral configuration: the contacts are
    the subject, and an arm held by torques takes part in the motion (TIAGo's first arm
    joints turn about the vertical: holding them against the bias forces of a turning base
    speeds the turn up fourfold)."""
    locked = {"*arm*": 0.0}
    return {
        "case-b base": base_only,
        "case-a robot": load_robot("dual-arm", visuals=False, lock=locked),
        "tiago_dual": load_robot("tiago_dual", visuals=False, lock=locked),
    }


def _plant(robot: Robot, **kwargs: Any) -> MujocoPlant:
    """Case B's base with case-b.toml's 0.25 kg wheels; the others as they are."""
    settings = MujocoSettings(wheel_mass=0.25) if robot.name == "diff-drive-base" else None
    return MujocoPlant(robot, settings=settings, **kwargs)


def _held(plant: MujocoPlant, tau: np.ndarray) -> np.ndarray:
    """``tau`` with the arms held against gravity (MuJoCo's bias forces at their joints)."""
    dofs = [int(plant.model.jnt_dofadr[plant.model.joint(n).id]) for n in plant.robot.tau_names]
    out = np.array(tau, dtype=float)
    out[2:] = plant.data.qfrc_bias[dofs[2:]]
    return out


def _settle(plant: MujocoPlant, seconds: float = 0.2) -> None:
    plant.reset(plant.robot.neutral_coordinates(), np.zeros(plant.robot.n))
    for _ in range(round(seconds / 1e-3)):
        plant.advance(_held(plant, np.zeros(plant.robot.n)), 1e-3)


def _points(plant: MujocoPlant) -> tuple[dict[str, np.ndarray], np.ndarray, float]:
    """Ground points of the wheels and supports (below the spheres' centres), the centre of
    mass and the weight [N], the base at rest at the origin."""
    m, d = plant.model, plant.data
    names = ["wheel_right", "wheel_left", *plant.supports()]
    points = {n: np.array(d.geom_xpos[m.geom("mmctrl_" + n).id][:2]) for n in names}
    base = int(m.jnt_bodyid[m.joint("mmctrl_root").id])
    return points, np.array(d.subtree_com[base]), float(np.sum(m.body_mass)) * G


def equal_springs(points: dict[str, np.ndarray], com: np.ndarray, weight: float) -> dict:
    """The normal loads of a rigid base on equal springs at ``points``: ``f_i = a + b x_i +
    c y_i`` with the force and both moments balanced (on three points: statics alone)."""
    xy = np.array(list(points.values()))
    rows = np.column_stack([np.ones(len(xy)), xy])
    f = rows @ np.linalg.solve(rows.T @ rows, weight * np.array([1.0, com[0], com[1]]))
    return dict(zip(points, f.tolist()))


@pytest.mark.parametrize("name", ["case-b base", "case-a robot", "tiago_dual"])
def test_the_weight_is_shared_as_statics_and_equal_springs_say(
    name: str, robots: dict[str, Robot]
) -> None:
    """(a) Case A (two wheels and its URDF's front caster: three points) by statics alone,
    Case B's base (four) and TIAGo (six) by equal contact stiffness: each load within 5 %."""
    plant = _plant(robots[name])
    _settle(plant)
    loads = plant.contact_loads()
    expected = equal_springs(*_points(plant))
    assert loads.pop("chassis") == 0.0 and set(loads) == set(expected)
    for key, want in expected.items():
        assert loads[key] == pytest.approx(want, rel=0.05), (key, loads, expected)


def _yaw_inertia_about_com(plant: MujocoPlant) -> float:
    """The robot's yaw inertia [kg m^2] about the vertical through its centre of mass, the
    wheels free to spin (MuJoCo's mass matrix on a yaw of the whole robot)."""
    m, d = plant.model, plant.data
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    base = int(m.jnt_bodyid[m.joint("mmctrl_root").id])
    t = np.zeros(m.nv)
    origin, com = np.array(d.xpos[base]), np.array(d.subtree_com[base])
    i = int(m.jnt_dofadr[m.joint("mmctrl_root").id])
    t[i : i + 3] = np.cross([0.0, 0.0, 1.0], origin - com)
    t[i + 5] = 1.0
    return float(t @ M @ t)


@pytest.mark.parametrize(
    ("name", "torque"), [("case-b base", 10.0), ("case-a robot", 60.0), ("tiago_dual", 40.0)]
)
def test_a_pure_turn_beyond_traction_yaws_at_the_coulomb_rate_on_the_ground(
    name: str, torque: float, robots: dict[str, Robot]
) -> None:
    """(b) ``+T / -T`` on the wheels, about three times their traction ``mu N r``: both
    slide, the yaw rate grows at ``mu (N_R b_R + N_L b_L) / I_c`` (Coulomb friction at the
    loads of the equal springs, ``I_c`` about the centre of mass) within 5 % over 0.5 s, the
    base stays within 1 mm of its height and each wheel on the ground in >= 99 % of ticks.
    (MuJoCo's own friction, ``sliding_friction = "mujoco"``: 5.5 instead of 3 rad/s at
    0.25 s, airborne in 99 % of ticks.)"""
    plant = _plant(robots[name])
    _settle(plant, 0.1)
    points, com, weight = _points(plant)
    loads = equal_springs(points, com, weight)
    mu = plant.settings.wheel_friction
    assert torque > 2.5 * mu * max(loads["wheel_right"], loads["wheel_left"]) * plant.robot.radius
    moment = mu * sum(loads[w] * abs(points[w][1] - com[1]) for w in ("wheel_right", "wheel_left"))
    rate = moment / _yaw_inertia_about_com(plant)
    _settle(plant, 0.1)
    z0 = float(plant.data.qpos[2])
    tau = np.zeros(plant.robot.n)
    tau[:2] = (torque, -torque)
    heights, on_ground = [], []
    for _ in range(500):
        assert plant.advance(_held(plant, tau), 1e-3) == OK
        heights.append(float(plant.data.qpos[2]) - z0)
        signals = plant.validity()
        on_ground.append((1 - signals["lift_off_right"], 1 - signals["lift_off_left"]))
    omega = plant.state()[1][1]
    assert omega == pytest.approx(rate * 0.5, rel=0.05), (omega, rate * 0.5)
    assert max(abs(h) for h in heights) < 1e-3
    assert np.min(np.mean(on_ground, axis=0)) >= 0.99


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_equal_wheel_torques_lift_the_base_only_beyond_the_wheelie_threshold(
    factor: float, base_only: Robot
) -> None:
    """(c) Case B's base: the motors' reaction ``2 T`` pitches it about its rear support,
    against the weight's moment ``m g x_s`` (x_s = 0.375 m). At 0.9 of it the pitch stays
    below 0.01 rad for 0.3 s; at 1.1 the front support and the wheels leave the ground."""
    plant = _plant(base_only)
    _settle(plant, 0.1)
    x_s = plant.supports()["support_0"][0]
    threshold = float(np.sum(plant.model.body_mass)) * G * x_s
    tau = np.full(2, factor * threshold / 2)
    pitch = []
    for _ in range(300):
        plant.advance(tau, 1e-3)
        pitch.append(abs(plant.validity()["pitch"]))
    if factor < 1:
        assert max(pitch) < 0.01
    else:
        assert pitch[-1] > 0.01 and plant.contact_loads()["support_0"] == 0.0
        assert plant.validity()["lift_off"] == 1.0


def _tilt(plant: MujocoPlant, edge: str, angle: float) -> None:
    """Turn the resting robot by ``angle`` about the line through the centres of the edge's
    two spheres (each sphere keeps touching the ground), lifting the inside."""
    m, d = plant.model, plant.data
    a, b = (np.array(d.geom_xpos[m.geom("mmctrl_" + n).id]) for n in edge.split("-"))
    quat, turn = np.zeros(4), np.zeros(9)
    mujoco.mju_axisAngle2Quat(quat, (b - a) / np.linalg.norm(b - a), angle)
    mujoco.mju_quat2Mat(turn, quat)
    i = int(m.jnt_qposadr[m.joint("mmctrl_root").id])
    d.qpos[i : i + 3] = a + turn.reshape(3, 3) @ (d.qpos[i : i + 3] - a)
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, quat, np.array(d.qpos[i + 3 : i + 7]))
    d.qpos[i + 3 : i + 7] = out
    d.qvel[:] = 0.0


CORNERS = [[0.4, 0.4], [0.4, -0.4], [-0.4, 0.4], [-0.4, -0.4]]  # Case B box corners


def _tilt_now(plant: MujocoPlant) -> float:
    """The angle [rad] between the base's z axis and the vertical."""
    m, d = plant.model, plant.data
    return math.acos(float(d.xmat[int(m.jnt_bodyid[m.joint("mmctrl_root").id])][8]))


@pytest.mark.parametrize("factor", [0.95, 1.05])
@pytest.mark.parametrize("name", ["case-b base", "tiago_dual"])
def test_the_static_tip_over_angle_is_the_geometrys(
    name: str, factor: float, robots: dict[str, Robot]
) -> None:
    """(d) Tilted about the support polygon's weakest edge to 0.95 of its static tip-over
    angle (the centre of mass above the edge) and let go, the robot turns back (its tilt
    falls over 50 ms, nothing tipped); at 1.05 it turns on over, and the plant says it
    tipped. Case B's base as a box on casters at its corners (``supports``), so its box
    never lands first. (Case A's box reaches 0.7 m behind its axle and 0.2 m beyond its
    front caster: tilted, it lands on its box first, ``chassis_contact``.)"""
    robot = robots[name]
    plant = _plant(robot, supports=CORNERS if name == "case-b base" else None)
    angles = plant.static_tip_angles()
    edge = min(angles, key=angles.__getitem__)
    _settle(plant, 0.05)
    _tilt(plant, edge, factor * angles[edge])
    mujoco.mj_forward(plant.model, plant.data)
    start = _tilt_now(plant)
    assert start == pytest.approx(factor * angles[edge], rel=0.02)
    statuses = {plant.advance(np.zeros(robot.n), 1e-3) for _ in range(50)}
    if factor < 1:
        assert statuses == {OK} and _tilt_now(plant) < start
        assert plant.support_margin()[0] > 0.0
    else:
        assert STATE_TIPPED in statuses and _tilt_now(plant) > start
        assert "outside the support polygon, over the edge" in plant.problem


def test_a_chassis_on_the_ground_is_a_signal_not_a_tip_over(base_only: Robot) -> None:
    """Case B's base tilted 0.2 rad about a wheel-support edge of its diamond of supports:
    its box's corner (0.26 m outside the diamond, 50 mm up) touches the ground while the
    centre of mass is well inside: ``chassis_contact`` but not ``tipped``."""
    plant = _plant(base_only)
    _settle(plant, 0.05)
    edge = min(plant.static_tip_angles(), key=plant.static_tip_angles().__getitem__)
    _tilt(plant, edge, 0.2)
    seen = set()
    for _ in range(5):
        assert plant.advance(np.zeros(2), 1e-3) == OK
        seen.add(plant.validity()["chassis_contact"])
    assert 1.0 in seen and plant.support_margin()[0] > 0.0
    assert plant.settings.tip_angle is None  # no angle criterion by default
