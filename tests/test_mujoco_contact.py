"""The MuJoCo plant's contacts against closed forms (docs/plants.md section 7): static load
sharing (equal and declared stiffness), a pure turn beyond traction, the wheelie threshold,
the static tip-over angle and the steepest slope (the tip-over's onset), on Case B's base,
the Case A robot and TIAGo."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mmctrl.errors import ParameterError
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


def equal_springs(
    points: dict[str, np.ndarray],
    com: np.ndarray,
    weight: float,
    stiffness: dict[str, float] | None = None,
) -> dict:
    """The normal loads of a rigid base on springs at ``points`` (equal ones, or of the
    relative ``stiffness`` ``k_i``): the base's deflection is a plane, ``p_i = a + b x_i +
    c y_i``, the loads ``f_i = k_i p_i`` balance the weight's force and both its moments (on
    three points: statics alone, whatever the springs)."""
    xy = np.array(list(points.values()))
    k = np.array([(stiffness or {}).get(n, 1.0) for n in points])
    rows = np.column_stack([np.ones(len(xy)), xy])
    plane = np.linalg.solve(rows.T @ (k[:, None] * rows), weight * np.array([1.0, *com[:2]]))
    return dict(zip(points, (k * (rows @ plane)).tolist()))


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


UNEQUAL = [
    ("case-b base", {"stiffness": {"wheel_right": 0.3, "wheel_left": 0.3}}),
    ("case-b base", {"stiffness": {"support_0": 0.3}}),
    ("tiago_dual", {"stiffness": {"wheel_right": 0.3, "wheel_left": 0.3}}),
    ("tiago_dual", {"stiffness": {"support_0": 0.2, "support_3": 3.0}}),
    ("case-a robot", {"stiffness": {"support_0": 0.2}}),
    ("case-a robot", {"supports": [[-0.5, 0.0, 0.5]]}),
]


@pytest.mark.parametrize(("name", "declared"), UNEQUAL)
def test_unequal_contact_stiffness_shares_the_weight_as_unequal_springs(
    name: str, declared: dict[str, Any], robots: dict[str, Robot]
) -> None:
    """(a) with declared stiffness (``[robot] contact_stiffness``, a third entry of
    ``[robot] supports``): softer tyres on Case B's base and TIAGo, a soft caster, a stiff
    one; the Case A robot's three points keep the loads of statics whatever their
    stiffness, and a soft fourth support behind its axle takes its share. Each load within
    5 % of the springs' (measured: within 0.01 %)."""
    plant = _plant(robots[name], **declared)
    _settle(plant)
    loads = plant.contact_loads()
    points, com, weight = _points(plant)
    assert plant.stiffness == {n: plant.stiffness[n] for n in points}
    expected = equal_springs(points, com, weight, plant.stiffness)
    if "support_0" in declared.get("stiffness", {}) and name == "case-a robot":
        assert expected == pytest.approx(equal_springs(points, com, weight), rel=1e-12)
    assert loads.pop("chassis") == 0.0
    for key, want in expected.items():
        assert loads[key] == pytest.approx(want, rel=0.05), (key, loads, expected)
    equal = equal_springs(points, com, weight)
    if name != "case-a robot" or "supports" in declared:  # the springs decide: equal
        # ones would fail the check above
        assert any(abs(expected[k] - equal[k]) > 0.05 * expected[k] for k in equal)


def test_a_stiffness_given_twice_unknown_or_with_solref_is_refused(base_only: Robot) -> None:
    """One-line errors naming the key (the CLI's exit 2: tests/test_mujoco_loop.py)."""
    with pytest.raises(ParameterError, match=r"support_0 is given twice, here and as "):
        _plant(base_only, supports=[[0.3, 0.0, 0.5]], stiffness={"support_0": 2.0})
    with pytest.raises(ParameterError, match=r"chassis_0: not a ground contact of"):
        _plant(base_only, stiffness={"chassis_0": 2.0})
    with pytest.raises(ParameterError, match=r"needs \[plant.mujoco\] solref unset"):
        MujocoPlant(
            base_only, settings=MujocoSettings(solref=(0.02, 1.0)), stiffness={"wheel_left": 2}
        )
    with pytest.raises(
        ParameterError, match=r"wheel_left: must be a finite number >= 0.01 and <= 100"
    ):
        _plant(base_only, stiffness={"wheel_left": float("nan")})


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


def wheelie(plant: MujocoPlant) -> tuple[float, list[str], Any]:
    """The wheelie threshold of equal forward torques ``T`` on both wheels (per wheel [N
    m]), the contacts that lift beyond it, and their total load [N] below it as a function
    of ``T``, by the moment balance about the pivot line (the weight ``W`` at ``x_c``,
    height ``h``; the wheels on the line ``x = 0``, radius ``r``, sliding: their friction
    ``mu N_w`` accelerates the robot, whose rate of angular momentum about the pivot,
    ``2 (T - r F) + h F`` with ``F = mu N_w``, the weight's and the loads' moments balance):

    * supports behind the axle (Case B's base, TIAGo): the robot pivots about the rearmost,
      at ``x_p``, and the wheels (the supports ahead unloaded) carry ``N_w = (W (x_c - x_p)
      - 2 T) / (-x_p + mu (h - r))``: the threshold ``2 T = W (x_c - x_p)``, no friction
      left at it;
    * none (the Case A robot): it pivots about the axle, the caster at ``x_s`` carrying
      ``N_s = (W (x_c - mu (h - r)) - 2 T) / (x_s - mu (h - r))``: the threshold ``2 T = W
      (x_c - mu (h - r))``, the friction's share of the load transfer included."""
    points, com, weight = _points(plant)
    mu, r, h = plant.settings.wheel_friction, plant.robot.radius, float(com[2])
    supports = list(plant.supports())
    x_p = min(points[n][0] for n in supports)
    if x_p < 0.0:
        rear = [n for n in supports if points[n][0] < x_p + 1e-9]
        lifting = [n for n in points if n not in rear]
        return (
            weight * (com[0] - x_p) / 2,
            lifting,
            lambda t: (weight * (com[0] - x_p) - 2 * t) / (-x_p + mu * (h - r)),
        )
    (x_s,) = {float(points[n][0]) for n in supports}  # one line of supports ahead
    lever = mu * (h - r)
    return (
        weight * (com[0] - lever) / 2,
        supports,
        lambda t: (weight * (com[0] - lever) - 2 * t) / (x_s - lever),
    )


@pytest.mark.parametrize("factor", [0.9, 1.1])
@pytest.mark.parametrize("name", ["case-b base", "case-a robot", "tiago_dual"])
def test_equal_wheel_torques_lift_the_base_only_beyond_the_wheelie_threshold(
    name: str, factor: float, robots: dict[str, Robot]
) -> None:
    """(c) Equal torques ``T`` on both wheels, forward: the motors' reaction pitches the
    robot nose-up (:func:`wheelie`; Case B's base 19.3 N m per wheel, the Case A robot
    66.2, TIAGo 83.6). At 0.9 of the threshold the pitch stays below 0.01 rad for 0.3 s,
    both wheels sliding, and the contacts that would lift carry the load of the moment
    balance (within 1 % of the weight); at 1.1 they leave the ground and the pitch passes
    0.01 rad. (Before the Coulomb force's normal force took its own load transfer into
    account, Case A's caster kept 114 instead of 15 N at 0.9: its threshold was 14 % too
    high.)"""
    plant = _plant(robots[name])
    _settle(plant, 0.1)
    threshold, lifting, load = wheelie(plant)
    _, _, weight = _points(plant)
    tau = np.zeros(plant.robot.n)
    tau[:2] = factor * threshold
    pitch = []
    for _ in range(300):
        assert plant.advance(_held(plant, tau), 1e-3) == OK
        pitch.append(abs(plant.validity()["pitch"]))
    loads = plant.contact_loads()
    lifted = sum(loads[n] for n in lifting)
    if factor < 1:
        assert max(pitch) < 0.01
        assert min(plant.validity()[f"slip_{side}"] for side in ("right", "left")) > 0.02
        assert lifted == pytest.approx(load(tau[0]), abs=0.01 * weight), (lifted, loads)
    else:
        assert pitch[-1] > 0.01 and lifted == 0.0, loads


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


def steepest_slope(plant: MujocoPlant) -> tuple[float, str, np.ndarray, np.ndarray]:
    """The steepest slope the resting robot stands on: ``(angle [rad], edge, the foot of the
    perpendicular from the centre of mass to the edge's line on the ground, the unit
    horizontal direction from the centre of mass to it)``, the edge the one of the support
    polygon it tips over first.

    On a slope the robot stays where it rests on it, and it tips over an edge when the
    vertical through its centre of mass passes the line through the edge's two contact
    points on the ground: ``tan(angle) = s / h``, ``s`` the centre of mass's horizontal
    distance from that line at rest, ``h`` its height. The normal forces act at the contact
    points and every tangential force (wheel friction, the holding force of the test) in the
    ground plane: none has a moment about a line in it."""
    points, com, _ = _points(plant)
    best: tuple[float, str, np.ndarray, np.ndarray] | None = None
    for edge in plant.static_tip_angles():
        a, b = (points[n] for n in edge.split("-"))
        u = (b - a) / np.linalg.norm(b - a)
        along = float((com[:2] - a) @ u)
        assert 0.0 < along < float(np.linalg.norm(b - a))  # the foot lies on the edge
        foot = a + along * u
        s = float(np.linalg.norm(foot - com[:2]))
        angle = math.atan2(s, float(com[2]))
        if best is None or angle < best[0]:
            best = (angle, edge, foot, (foot - com[:2]) / s)
    assert best is not None
    return best


@pytest.mark.parametrize("factor", [0.95, 1.05])
@pytest.mark.parametrize("name", ["case-b base", "case-a robot", "tiago_dual"])
def test_the_steepest_slope_the_robot_stands_on_is_the_geometrys(
    name: str, factor: float, robots: dict[str, Robot]
) -> None:
    """(d) on a slope, the tip-over's onset: MuJoCo's gravity turned about the weakest
    edge's direction (the same as tilting the ground) to ``factor`` times
    :func:`steepest_slope`'s angle (Case B's base 1.120 rad, the Case A robot 0.754, TIAGo
    0.461) over 0.3 s, held 0.1 s, the robot held against sliding at the foot of the edge
    (a stiff horizontal spring on the ground: friction's job, which TIAGo's frictionless
    casters cannot do at the edge; no moment about it). At 0.95 the contacts off the edge
    still carry a load (Case B's far support unloads: its base rests on the other three)
    and the base does not turn (< 1e-4 rad); at 1.05 they all leave the
    ground and the base turns about the edge (> 2 mrad after 0.1 s). No chassis lands
    first: on the slope the robot rests as on the level. (The Case A robot tilted about its
    polygon's edge lands on its chassis box long before 0.95 of the tilt angle.)"""
    robot = robots[name]
    plant = _plant(robot)
    _settle(plant, 0.1)
    angle, edge, foot, downhill = steepest_slope(plant)
    m, d = plant.model, plant.data
    base = int(m.jnt_bodyid[m.joint("mmctrl_root").id])
    R, origin = np.array(d.xmat[base]).reshape(3, 3), np.array(d.xpos[base])
    anchor = np.array([foot[0], foot[1], 0.0])
    held_point = R.T @ (anchor - origin)  # the foot, in the base's frame
    mass = float(np.sum(m.body_mass))
    stiffness = 2e5  # [N/m]: the anchor moves about 1 mm
    damping = 2.0 * math.sqrt(stiffness * mass)
    off = [n for n in _points(plant)[0] if n not in edge.split("-")]
    before, tilt = anchor.copy(), []
    for k in range(400):
        slope = factor * angle * (0.5 - 0.5 * math.cos(math.pi * min(k / 300, 1.0)))
        m.opt.gravity[:] = G * np.array(
            [math.sin(slope) * downhill[0], math.sin(slope) * downhill[1], -math.cos(slope)]
        )
        R, origin = np.array(d.xmat[base]).reshape(3, 3), np.array(d.xpos[base])
        point = R @ held_point + origin
        force = -stiffness * (point - anchor) - damping * (point - before) / 1e-3
        force[2], before = 0.0, point
        d.xfrc_applied[base, :3] = force
        d.xfrc_applied[base, 3:] = np.cross(point - np.array(d.xipos[base]), force)
        assert plant.advance(_held(plant, np.zeros(robot.n)), 1e-3) == OK
        tilt.append(math.acos(min(1.0, float(d.xmat[base][8]))))
    loads = plant.contact_loads()
    assert loads["chassis"] == 0.0
    if factor < 1:
        assert max(loads[n] for n in off) > 0.01 * mass * G and max(tilt) < 1e-4, (loads, tilt)
    else:
        assert max(loads[n] for n in off) == 0.0 and tilt[-1] > 2e-3, (loads, tilt[-1])
        assert tilt[-1] > tilt[-50] > tilt[-100]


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


class _FrictionPower:
    """MuJoCo's module with ``mj_step`` wrapped: the power [W] of the plant's Coulomb
    forces (``qfrc . qvel``) at the end of each step they were held over."""

    def __init__(self, plant: MujocoPlant) -> None:
        self._plant, self._mj, self.power = plant, plant._mj, []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._mj, name)

    def mj_step(self, m: Any, d: Any, *steps: int) -> None:
        held = self._plant._friction_qfrc.copy() if self._plant._coulomb else None
        self._mj.mj_step(m, d, *steps)
        if held is not None and any(self._plant._sliding):
            self.power.append(float(held @ d.qvel))


def test_coulomb_friction_never_does_positive_work_and_a_bouncing_base_stays_bounded(
    robots: dict[str, Robot],
) -> None:
    """TIAGo's wheels driven by a +-20 N m square wave (three times their traction,
    reversing every 10 ms, one wheel against the other half the time): they slide, stop,
    reverse and bounce. A Coulomb force held over a step may stop a slip, never reverse it:
    its power at each step's end is <= 0 (within 1 mW per newton of the weight, the
    prediction's first-order error), and the state stays bounded. (Before the plant capped
    the force, a landing wheel's impact load reversed the slip by 2 m/s in one step, +25 kW,
    and the normal-force solve returned 2e8 N: the NN run of tiago-dual-realistic diverged
    at t = 2.11 s.)"""
    plant = _plant(robots["tiago_dual"])
    _settle(plant, 0.1)
    probe = _FrictionPower(plant)
    plant._mj = probe
    tau = np.zeros(plant.robot.n)
    for tick in range(400):
        sign = 1.0 if (tick // 10) % 2 else -1.0
        tau[:2] = (20.0 * sign, 20.0 * sign * (1.0 if (tick // 20) % 2 else -1.0))
        assert plant.advance(_held(plant, tau), 1e-3) == OK, plant.problem
        assert np.max(np.abs(plant.state()[1])) < 100.0
    assert len(probe.power) > 100  # the wheels slid
    assert max(probe.power) <= 1e-3 * plant._weight, max(probe.power)
