"""The MuJoCo plant against the reduced model (docs/plants.md): inertia, bias, open loop,
events, and the physical-validity signals on a case built to trip them."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mmctrl.errors import DimensionError, ParameterError
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot, load_robot
from mmctrl.plants.reduced import TruePlant, UncertaintyEvent
from mmctrl.signals.reference import ArmSinusoids, Circle, Reference
from mmctrl.sim.simulate import OpenLoop, simulate

mujoco = pytest.importorskip("mujoco")

from mmctrl.plants.mujoco import MASSLESS_LINK_FLOOR, MujocoPlant, MujocoSettings, support_points  # noqa: E402

#: TIAGo's arms at a minimum of the potential energy (found with BFGS on Pinocchio's
#: potential energy; the Hessian's nonzero eigenvalues are positive): at the neutral
#: configuration the arms stand at an unstable equilibrium, from which both plants drift
#: apart exponentially
TIAGO_HANGING = dict(
    zip(
        [f"arm_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 8)],
        [0.191, 1.5273, 2.9736, 0.1514, -1.48, -0.1294, -0.6063]
        + [0.191, 1.5273, 2.9736, 0.1514, 1.6693, 0.1394, 2.2634],
    )
)


@pytest.fixture(scope="module")
def tiago() -> Robot:
    return load_robot("tiago_dual", visuals=False)


@pytest.fixture(scope="module")
def plants(dual_arm: Robot, base_only: Robot, tiago: Robot) -> dict[str, MujocoPlant]:
    """The pure model: massless wheels keep MuJoCo's floor (``wheel_mass = 0``, the default),
    and no joint limits (the reduced plants compared with these have no stops either: the
    open loops swing TIAGo's arms into their stops at 10 rad/s, where the two plants' stop
    models give different impacts, docs/plants.md, Joint ranges)."""
    pure = MujocoSettings(wheel_mass=0.0, joint_limits=False)
    robots = _robots(dual_arm, base_only, tiago)
    return {name: MujocoPlant(robot, settings=pure) for name, robot in robots.items()}


def _robots(dual_arm: Robot, base_only: Robot, tiago: Robot) -> dict[str, Robot]:
    return {"dual-arm": dual_arm, "diff-drive-base": base_only, "tiago_dual": tiago}


def _shift_axle(root: Any) -> None:
    """Put the wheel axle 0.2 m behind and 0.1 m below base_link's origin."""
    for joint in root.iter("joint"):
        if joint.get("name", "").startswith("wheel_"):
            origin = joint.find("origin")
            y = origin.get("xyz").split()[1]
            origin.set("xyz", f"-0.2 {y} -0.1")


@pytest.fixture(scope="module")
def offset_root(tmp_path_factory: pytest.TempPathFactory) -> MujocoPlant:
    """A user's URDF whose root link origin is not above P0 (offset in x and z)."""
    from conftest import edit_urdf

    from mmctrl.model.robot import bundled_urdf

    path = tmp_path_factory.mktemp("offset") / "offset_root.urdf"
    return MujocoPlant(load_robot(edit_urdf(bundled_urdf("dual-arm"), path, _shift_axle)))


def _joint_space(plant: MujocoPlant, coords: np.ndarray, eta: np.ndarray) -> tuple[Any, Any]:
    """MuJoCo's ``M`` and ``qfrc_bias`` at ``(coords, eta)`` with the base level on the ground."""
    m, d = plant.model, plant.data
    plant._set_pose(coords, 0.0, 0.0, 0.0)
    d.qvel[:] = plant.velocity_map(float(coords[2])) @ eta
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M, np.array(d.qfrc_bias)


def _floored(robot: Robot) -> pin.Model:
    """The nominal model with the MuJoCo plant's floor on massless moving links."""
    model = pin.Model(robot.model)
    for j in range(2, model.njoints):
        if model.inertias[j].mass <= 0:
            floor = MASSLESS_LINK_FLOOR
            model.inertias[j] = pin.Inertia(floor, np.zeros(3), floor * np.eye(3))
    return model


def _random_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    coords = robot.neutral_coordinates()
    coords[:3] = rng.uniform(-3.0, 3.0, 3)
    coords[3:] = rng.uniform(-1.5, 1.5, robot.nv - 3)
    return coords, rng.uniform(-1.0, 1.0, robot.n)


@pytest.mark.parametrize("name", ["dual-arm", "diff-drive-base", "tiago_dual", "offset-root"])
def test_mass_matrix_through_S_equals_Mbar(
    name: str, plants: dict[str, MujocoPlant], offset_root: MujocoPlant
) -> None:
    """``T^T M_mujoco T = Mbar`` (T: the free joint's rows of S) and the bias terms agree."""
    plant = offset_root if name == "offset-root" else plants[name]
    robot = plant.robot
    dyn = ReducedDynamics(robot, _floored(robot))
    nominal = ReducedDynamics(robot)
    rng = np.random.default_rng(15)
    for _ in range(4):
        coords, eta = _random_state(robot, rng)
        M, bias = _joint_space(plant, coords, eta)
        T = plant.velocity_map(float(coords[2]))
        Mbar, h = dyn.mass_and_bias(robot.configuration(coords), eta)
        assert np.max(np.abs(T.T @ M @ T - Mbar)) < 1e-10
        # the floor on massless links (the base robot's wheels): 2 I / r^2 on v at most
        floor = 3 * MASSLESS_LINK_FLOOR / robot.radius**2
        assert np.max(np.abs(Mbar - nominal.mass(robot.configuration(coords)))) <= floor
        # q'' = T eta' + T' eta with T' = omega dT/dth (the free joint is world-framed)
        step = 1e-6
        dT = (plant.velocity_map(coords[2] + step) - plant.velocity_map(coords[2] - step)) / (
            2 * step
        )
        h_mj = T.T @ (bias + M @ (eta[1] * dT) @ eta)
        assert np.max(np.abs(h_mj - h)) < 1e-6 * max(1.0, float(np.max(np.abs(h))))


@pytest.mark.parametrize("name", ["dual-arm", "diff-drive-base", "tiago_dual", "offset-root"])
def test_state_round_trips_through_reset(
    name: str, plants: dict[str, MujocoPlant], offset_root: MujocoPlant
) -> None:
    plant = offset_root if name == "offset-root" else plants[name]
    robot = plant.robot
    coords, eta = _random_state(robot, np.random.default_rng(3))
    coords[2] = 7.0  # beyond pi: the heading is unwrapped from its reset value
    plant.reset(coords, eta)
    back_coords, back_eta = plant.state()
    assert np.max(np.abs(back_coords - coords)) < 1e-6  # the settled penetration only
    assert np.max(np.abs(back_eta - eta)) < 1e-6
    signals = plant.validity()
    assert signals["lift_off"] == 0.0 and signals["tipped"] == 0.0
    assert abs(signals["pitch"]) < 1e-4 and abs(signals["roll"]) < 1e-4


def _open_loop_case(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start, initial eta and a constant torque: gravity held, wheels driven unequally."""
    joints = TIAGO_HANGING if robot.name == "tiago_dual" else {}
    coords = robot.coordinates((0.5, -0.3, 0.4), {k: v for k, v in joints.items()})
    dyn = ReducedDynamics(robot)
    gravity = dyn.terms(robot.configuration(coords), np.zeros(robot.n)).Gbar
    tau = np.linalg.solve(dyn.Bbar, gravity)
    tau[0] += 3.0 * robot.radius
    tau[1] += 1.0 * robot.radius
    if robot.name == "dual-arm":
        tau[2:] += 0.5
    eta0 = np.zeros(robot.n)
    eta0[:2] = (0.3, 0.2)
    return coords, eta0, tau


@pytest.mark.parametrize("name", ["dual-arm", "diff-drive-base", "tiago_dual", "offset-root"])
def test_open_loop_follows_the_reduced_plant(
    name: str, plants: dict[str, MujocoPlant], offset_root: MujocoPlant
) -> None:
    """2 s of constant torques: pose within 1 mm / 1 mrad, arm joints within 1 mrad."""
    plant = offset_root if name == "offset-root" else plants[name]
    robot = plant.robot
    coords0, eta0, tau = _open_loop_case(robot)
    ref = Reference(Circle((0.0, 0.0), 1.0, 1.0), ArmSinusoids.zeros(len(robot.arm_joints)))
    log = simulate(
        TruePlant(robot, joint_ranges="none"),
        OpenLoop(ReducedDynamics(robot), tau=tau),
        ref,
        coords0,
        eta0,
        duration=2.0,
    )
    plant.reset(coords0, eta0)
    coords = np.empty((2000, robot.nv))
    for k in range(2000):
        plant.advance(tau, 1e-3)
        coords[k] = plant.state()[0]
    reduced = log.coords[1:]
    position = np.max(np.hypot(*(coords[:, :2] - reduced[:, :2]).T))
    heading = np.max(np.abs(coords[:, 2] - reduced[:, 2]))
    arms = robot.arm_coordinate_indices()
    arm = np.max(np.abs(coords[:, arms] - reduced[:, arms])) if arms.size else 0.0
    assert position < 1e-3 and heading < 1e-3 and arm < 1e-3, (position, heading, arm)
    assert np.hypot(*(reduced[-1, :2] - reduced[0, :2])) > 0.3  # it did move


@pytest.mark.parametrize("controller", ["ctc", "hsmnn"])
def test_a_closed_loop_that_starts_on_its_reference_stays_on_it(
    controller: str, plants: dict[str, MujocoPlant]
) -> None:
    """Case A's circle (2 m/s, 1 rad/s), nominal, from the reference: 3 s within 5 mm.

    A plain loop over the plant's methods (zero-order hold at 1 ms), as the simulator will
    drive it; the wheels keep their contact all along.
    """
    from cases import case_a

    from mmctrl.controllers import make_controller
    from mmctrl.controllers.base import Measurement

    plant = plants["dual-arm"]
    robot = plant.robot
    ref = case_a(duration=3.0, uncertain=False).reference
    start = ref.sample(0.0)
    coords = robot.coordinates(tuple(start.base.pose), dict(zip(robot.arm_joints, start.q_d)))
    ctrl = make_controller(controller, ReducedDynamics(robot))
    ctrl.reset()
    plant.reset(coords, np.concatenate([[start.base.v, start.base.omega], start.dq_d]))
    worst = 0.0
    for k in range(3001):
        t = k * 1e-3
        coords, eta = plant.state()
        sample = ref.sample(t)
        worst = max(worst, float(np.hypot(*(coords[:2] - sample.base.pose[:2]))))
        if k == 3000:
            break
        tau = ctrl.compute(t, Measurement(t, coords, robot.configuration(coords), eta), sample).tau
        plant.advance(tau, 1e-3)
        if k % 100 == 0:
            assert plant.validity()["lift_off"] == 0.0, t
    assert worst < 5e-3, worst


def test_events_edit_the_model_like_the_reduced_plant(plants: dict[str, MujocoPlant]) -> None:
    plant = plants["dual-arm"]
    robot = plant.robot
    event = UncertaintyEvent(
        time=0.5,
        link_mass={"base_link": 50.0, "right_arm_link2": 20.0},
        link_inertia={"base_link": 15.0, "right_arm_link2": 10.0},
        friction=[4.0] * 6,
        disturbance=[-5, 10, 10, 10, 10, 10],
    )
    true = TruePlant(robot, [event], joint_ranges="none")
    true.advance_to(0.5)
    coords, _ = _random_state(robot, np.random.default_rng(7))
    q = robot.configuration(coords)
    T = plant.velocity_map(float(coords[2]))
    plant.apply_event(event)
    M, _ = _joint_space(plant, coords, np.zeros(robot.n))
    assert np.max(np.abs(T.T @ M @ T - true.dynamics.mass(q))) < 1e-9
    assert np.allclose(plant.friction, 4.0) and plant.disturbance[0] == -5.0
    plant.reset(robot.neutral_coordinates(), np.zeros(robot.n))  # back to nominal
    M, _ = _joint_space(plant, coords, np.zeros(robot.n))
    assert np.max(np.abs(T.T @ M @ T - ReducedDynamics(robot).mass(q))) < 1e-10
    assert not np.any(plant.friction) and not np.any(plant.disturbance)


def test_an_event_mid_run_leaves_the_state_where_it_is(plants: dict[str, MujocoPlant]) -> None:
    """Recomputing the model's constants after an event must not move the robot: MuJoCo's
    ``mj_setConst`` leaves the MjData it works in at ``qpos0``, so it must not be the live one
    (a bug that teleported TIAGo to the origin at its payload event)."""
    plant = plants["dual-arm"]
    robot = plant.robot
    start = robot.neutral_coordinates()
    start[:3] = [0.8, 0.1, 0.5]
    plant.reset(start, np.zeros(robot.n))
    tau = np.zeros(robot.n)
    tau[:2] = 5.0
    for _ in range(200):
        plant.advance(tau, 1e-3)
    before = [np.array(a) for a in plant.state()]
    qpos, qvel = np.array(plant.data.qpos), np.array(plant.data.qvel)
    assert np.linalg.norm(before[0][:2]) > 0.5  # far from the origin (qpos0)
    plant.apply_event(UncertaintyEvent(0.2, link_mass={"base_link": 50.0}))
    assert np.array_equal(plant.data.qpos, qpos) and np.array_equal(plant.data.qvel, qvel)
    after = plant.state()
    assert np.array_equal(after[0], before[0]) and np.array_equal(after[1], before[1])
    plant.advance(tau, 1e-3)  # and the next period moves on smoothly from there
    assert np.max(np.abs(plant.state()[0][:3] - before[0][:3])) < 0.01
    moved = np.array(plant.data.qpos)
    plant.reset()  # back to nominal, the state kept
    assert np.array_equal(plant.data.qpos, moved)


def test_held_generalized_forces_act_in_reduced_coordinates(
    plants: dict[str, MujocoPlant],
) -> None:
    """A disturbance ``tau_d`` gives the acceleration ``-Mbar^-1 tau_d`` at rest (``Mbar
    eta_dot + ... + tau_d = Bbar tau``), ``Mbar`` MuJoCo's own, with wheels of mass
    (``wheel_mass``, as case-b sets) and a force well within the wheels' traction (Case B's
    own event, (-25, 50), is near it: a wheel then hops off the ground now and then)."""
    robot = plants["diff-drive-base"].robot
    plant = MujocoPlant(robot, settings=MujocoSettings(wheel_mass=0.25))
    coords = robot.neutral_coordinates()
    T = plant.velocity_map(float(coords[2]))
    M, _ = _joint_space(plant, coords, np.zeros(robot.n))
    f = np.array([-5.0, 10.0])
    expected = -np.linalg.solve(T.T @ M @ T, f)
    assert abs(expected[0] + f[0] / 10.0) > 0.01  # the wheels' mass counts
    plant.reset(coords, np.zeros(robot.n))
    plant.apply_event(UncertaintyEvent(0.0, disturbance=f))
    for k in range(1, 51):
        plant.advance(np.zeros(2), 0.001)
        assert plant.validity()["lift_off"] == 0.0, k
        if k % 10 == 0:
            assert np.allclose(plant.state()[1], expected * k * 1e-3, rtol=0.02), k


def test_a_huge_wheel_torque_step_lifts_the_wheels_and_tips_the_base(
    plants: dict[str, MujocoPlant],
) -> None:
    """Case A's start asks about 2,770 N m of each wheel (HSMNN): far beyond traction."""
    plant = plants["dual-arm"]
    robot = plant.robot
    plant.reset(robot.neutral_coordinates(), np.zeros(robot.n))
    tau = np.zeros(robot.n)
    tau[:2] = 2770.0
    first: dict[str, int] = {}
    for k in range(1, 201):
        plant.advance(tau, 1e-3)
        signals = plant.validity()
        for key in ("lift_off", "tipped"):
            if signals[key] and key not in first:
                first[key] = k
        if len(first) == 2:
            break
    assert first.get("lift_off", 999) <= 20 and first.get("tipped", 999) <= 200, first
    assert signals["slip_right"] > 10.0  # the wheels spin


def test_a_free_spinning_massless_wheel_is_an_error_not_a_silent_reset(
    plants: dict[str, MujocoPlant], tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT here
    plant = plants["diff-drive-base"]
    plant.reset(plant.robot.neutral_coordinates(), np.zeros(2))
    from mmctrl.plants.reduced import OK, STATE_NONFINITE

    # 5e9 rad/s^2 (Coulomb friction on the sliding wheel is about 1 N m of the 50): its
    # angle passes MuJoCo's 1e10 bound after about 2 s
    for _ in range(5000):
        status = plant.advance(np.array([50.0, -50.0]), 1e-3)
        if status != OK:
            break
    assert status == STATE_NONFINITE
    assert plant.problem.startswith("MuJoCo's step went unstable between t = ")
    assert "a non-finite or huge position at joint wheel_" in plant.problem
    assert plant.problem.endswith("give them a mass with [plant.mujoco] wheel_mass")
    assert np.all(np.isnan(plant.state()[0]))  # not MuJoCo's silently reset state
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # MuJoCo's warning is not written


def test_supports_are_where_the_casters_are(
    dual_arm: Robot, base_only: Robot, tiago: Robot
) -> None:
    # TIAGo: four casters, each sphere touching the ground under its caster wheel
    points = support_points(tiago)
    assert len(points) == 4
    assert all(abs(centre[2] - radius) < 1e-12 for centre, radius in points)
    assert sorted(np.sign(c[0]) for c, _ in points) == [-1, -1, 1, 1]
    # the dual-arm URDF's front caster: a visual sphere touching the ground at x = 1.1 m
    ((centre, radius),) = support_points(dual_arm)
    assert centre == pytest.approx([1.1, 0.0, 0.05]) and radius == pytest.approx(0.05)
    # none modelled: front and rear ends of the chassis box, on the centre line
    assert [c[0] for c, _ in support_points(base_only)] == pytest.approx([0.375, -0.375])
    # declared ([robot] supports, --support): spheres of r / 2 touching the ground there
    declared = support_points(base_only, [(0.3, 0.1), (-0.3, -0.1)])
    assert [c.tolist() for c, _ in declared] == [[0.3, 0.1, 0.025], [-0.3, -0.1, 0.025]]


def test_bad_settings_and_inputs_are_clear_errors(plants: dict[str, MujocoPlant]) -> None:
    with pytest.raises(ParameterError, match="integrator"):
        MujocoSettings(integrator="rk45")
    with pytest.raises(ParameterError, match="timestep"):
        MujocoSettings(timestep=0.0)
    with pytest.raises(ParameterError, match="solimp"):
        MujocoSettings(solimp=(0.9, 0.5, 0.001, 0.5, 2.0))
    table = {"timestep": 5e-4, "solref": [0.004, 1.0], "joint_limits": True}
    settings = MujocoSettings.from_table(table)
    assert settings.solref == (0.004, 1.0) and settings.contact_solref == (0.004, 1.0)
    assert MujocoSettings.from_table({"timestep": 5e-4}).contact_solref == (1e-3, 1.0)
    with pytest.raises(ParameterError, match="unknown key 'tip_angel'.*did you mean 'tip_angle'"):
        MujocoSettings.from_table({"tip_angel": 0.3})
    with pytest.raises(ParameterError, match="settle_time must be a number"):
        MujocoSettings.from_table({"settle_time": "0.1"})
    with pytest.raises(ParameterError, match="iterations must be an integer"):
        MujocoSettings.from_table({"iterations": 1.5})
    plant = plants["diff-drive-base"]
    with pytest.raises(ParameterError, match="whole number of MuJoCo timesteps"):
        plant.advance(np.zeros(2), 1.5e-3)
    with pytest.raises(DimensionError, match="coords need 5 entries"):
        plant.reset(np.zeros(3), np.zeros(2))
    with pytest.raises(ParameterError, match="no_such_link"):
        plant.apply_event(UncertaintyEvent(0.0, link_mass={"no_such_link": 1.0}))


def test_the_reduced_plant_never_imports_mujoco() -> None:
    import subprocess
    import sys

    code = (
        "import sys, mmctrl, mmctrl.simulate, mmctrl.plants.reduced, mmctrl.plants.mujoco; "
        "assert 'mujoco' not in sys.modules, 'mujoco imported'"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]


def test_an_event_that_makes_a_mass_negative_is_refused(plants: dict[str, MujocoPlant]) -> None:
    with pytest.raises(ParameterError, match="mass 30 kg \\+ -40 kg < 0"):
        plants["dual-arm"].apply_event(UncertaintyEvent(0.0, link_mass={"base_link": -40.0}))


@pytest.fixture(scope="module")
def massive_wheels(base_only: Robot) -> MujocoPlant:
    """The base robot with 0.25 kg thin-disc wheels (case-b.toml's ``wheel_mass``)."""
    return MujocoPlant(base_only, settings=MujocoSettings(wheel_mass=0.25))


def test_wheel_mass_gives_the_massless_wheels_a_thin_disc(massive_wheels: MujocoPlant) -> None:
    """``wheel_mass = m``: each wheel a thin disc of radius r, ``m r^2 / 2`` about the axle,
    ``m r^2 / 4`` across. Through T the mass matrix is the closed form ``diag(m_b + 3 m,
    I_b + 3 m b^2 + m r^2 / 2)`` (the wheels' mass, their spin ``2 (m r^2 / 2) / r^2`` on v
    and ``b^2`` times it on omega, their diametral moment on omega)."""
    plant = massive_wheels
    robot = plant.robot
    m, r, b = 0.25, robot.radius, robot.half_track
    for body in plant._wheel_bodies:
        assert plant.model.body_mass[body] == m
        assert sorted(plant.model.body_inertia[body]) == pytest.approx(
            [m * r**2 / 4, m * r**2 / 4, m * r**2 / 2], rel=1e-12
        )
    expected = np.diag([10.0 + 3 * m, 5.0 + 3 * m * b**2 + m * r**2 / 2])
    rng = np.random.default_rng(4)
    for _ in range(3):
        coords, eta = _random_state(robot, rng)
        M, _ = _joint_space(plant, coords, eta)
        T = plant.velocity_map(float(coords[2]))
        assert np.max(np.abs(T.T @ M @ T - expected)) < 1e-10


def test_a_wheel_with_mass_spins_up_beyond_traction_without_blowing_up(
    massive_wheels: MujocoPlant,
) -> None:
    """20 N m per wheel, about ten times the traction: the wheels slip and spin up, bounded
    by the torque's impulse ``tau t / I`` (the ground only brakes them), and MuJoCo stays
    stable where the floored wheel blows up within milliseconds."""
    from mmctrl.plants.reduced import OK

    plant = massive_wheels
    robot = plant.robot
    plant.reset(robot.neutral_coordinates(), np.zeros(2))
    tau, steps = 20.0, 50
    for _ in range(steps):
        status = plant.advance(np.array([tau, tau]), 1e-3)
        assert status == OK, plant.problem
    spin = 0.25 * robot.radius**2 / 2
    rate = float(plant.data.qvel[plant._tau_dofs[0]])
    impulse = tau * steps * 1e-3 / spin
    assert 0.8 * impulse < rate <= impulse, (rate, impulse)
    assert plant.validity()["slip_right"] > 100.0


def test_wheel_mass_is_refused_for_wheels_with_a_mass(dual_arm: Robot) -> None:
    with pytest.raises(ParameterError, match="gives the wheel of wheel_right_joint 1 kg"):
        MujocoPlant(dual_arm, settings=MujocoSettings(wheel_mass=0.3))
    with pytest.raises(ParameterError, match="wheel_mass must be a finite number >= 0"):
        MujocoSettings(wheel_mass=-1.0)


def test_bounds_a_non_finite_state_and_the_attitude_of_a_tilted_base(
    plants: dict[str, MujocoPlant],
) -> None:
    """The status of ``advance``: beyond the configured bounds, not finite; ``roll`` and
    ``pitch`` of a tilted base against Pinocchio's ZYX angles of its rotation."""
    from mmctrl.plants.reduced import OK, STATE_BEYOND_BOUNDS, STATE_NONFINITE, STATE_TIPPED

    plant = plants["dual-arm"]
    robot = plant.robot
    eta = np.zeros(robot.n)
    eta[0] = 0.3
    try:
        plant.configure(bounds=(100.0, 0.25))
        plant.reset(robot.neutral_coordinates(), eta)
        assert plant.advance(np.zeros(robot.n), 1e-3) == STATE_BEYOND_BOUNDS
        plant.configure(bounds=(100.0, 0.35))
        plant.reset(robot.neutral_coordinates(), eta)
        assert plant.advance(np.zeros(robot.n), 1e-3) == OK
    finally:
        plant.configure()
    coords = robot.neutral_coordinates()
    plant._set_pose(coords, 0.5, 0.2, -0.3)  # 0.5 m up, roll 0.2, pitch -0.3 rad
    plant.data.qvel[:] = 0.0
    assert plant._update() == OK
    quat = plant.data.qpos[plant._free_q + 3 : plant._free_q + 7]
    R = pin.Quaternion(quat[0], *quat[1:]).toRotationMatrix()
    roll, pitch, _ = pin.rpy.matrixToRpy(R)
    signals = plant.validity()
    assert signals["roll"] == pytest.approx(roll, abs=1e-12) and roll == pytest.approx(0.2)
    assert signals["pitch"] == pytest.approx(pitch, abs=1e-12) and pitch == pytest.approx(-0.3)
    assert signals["lift_off"] == 1.0 and signals["tipped"] == 0.0  # in the air
    plant._set_pose(coords, 0.5, 0.0, -1.3)  # the centre of mass behind the axle
    assert plant._update() == STATE_TIPPED and "pitch -1.3 rad" in plant.problem
    assert "outside the support polygon, over the edge wheel_left-wheel_right" in plant.problem
    plant.data.qvel[plant._arm_dofs[0]] = np.nan
    assert plant._update() == STATE_NONFINITE
    assert np.all(np.isnan(plant.state()[1]))
    plant.reset(robot.neutral_coordinates(), np.zeros(robot.n))


def test_the_state_read_is_the_same_bits_on_both_kernel_paths_and_the_slips_mujocos(
    dual_arm: Robot,
) -> None:
    """``mmctrl.kernels.mujoco.read_state`` compiled and interpreted: the same states and
    signals bit for bit over 300 ticks that slip (wheels driven unequally while turning);
    the slip speeds equal those from MuJoCo's ``mj_objectVelocity`` of the wheel bodies."""
    pytest.importorskip("numba")
    coords0, eta0, tau = _open_loop_case(dual_arm)
    tau = tau.copy()
    tau[:2] += (150.0, -150.0)  # beyond traction: the wheels slip
    runs = []
    for path in ("compiled", "interpreted"):
        plant = MujocoPlant(dual_arm, path=path)
        plant.reset(coords0, eta0)
        rows = []
        for _ in range(300):
            plant.advance(tau, 1e-3)
            coords, eta = plant.state()
            rows.append(np.concatenate([coords, eta, list(plant.validity().values())]))
        runs.append(np.array(rows))
    np.testing.assert_array_equal(runs[0], runs[1])
    m, d, r = plant.model, plant.data, dual_arm.radius
    velocity = np.zeros(6)
    signals = plant.validity()
    for side, body in zip(("right", "left"), plant._wheel_bodies):
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
        wx, wy, _, vx, vy, _ = velocity  # at the body origin, the sphere's centre
        expected = np.hypot(vx - r * wy, vy + r * wx)
        assert signals[f"slip_{side}"] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert expected > 0.1
