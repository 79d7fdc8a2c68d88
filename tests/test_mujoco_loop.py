"""The MuJoCo plant driven by the simulator (docs/plants.md): closed loops, the validity
signals and metrics, ``tipped``, engine selection (``[plant] engine``, ``--plant``,
``compare --plants``), actuators and sensors on both plants, sweeps and tuning."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mmctrl import load_scenario, run_controller
from mmctrl.cli import main
from mmctrl.controllers.base import ControlOutput
from mmctrl.errors import SimulationTipped
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.plants.actuators import Actuators
from mmctrl.plants.reduced import TruePlant
from mmctrl.plants.sensors import Sensors
from mmctrl.signals.reference import ArmSinusoids, Circle, Reference
from mmctrl.sim.simulate import OpenLoop, simulate

pytest.importorskip("mujoco")

from mmctrl.plants.mujoco import VALIDITY_SIGNALS, MujocoPlant, MujocoSettings  # noqa: E402
from mmctrl.studies import assembly  # noqa: E402


def _on_reference(robot: Robot, reference: Any) -> tuple[np.ndarray, np.ndarray]:
    start = reference.sample(0.0)
    coords = robot.coordinates(tuple(start.base.pose), dict(zip(robot.arm_joints, start.q_d)))
    return coords, np.concatenate([[start.base.v, start.base.omega], start.dq_d])


@pytest.mark.parametrize("controller", ["ctc", "hsmnn"])
def test_a_closed_loop_from_its_reference_through_simulate_stays_within_5_mm(
    controller: str, dual_arm: Robot
) -> None:
    """Case A's circle, nominal, 3 s from the reference: MuJoCo within 5 mm of the reference
    and of the reduced plant, no wheel off the ground, nothing tipped."""
    from cases import case_a

    reference = case_a(duration=3.0, uncertain=False).reference
    coords0, eta0 = _on_reference(dual_arm, reference)
    logs = {}
    for name, plant in (("mujoco", MujocoPlant(dual_arm)), ("reduced", TruePlant(dual_arm))):
        from mmctrl.controllers import make_controller

        ctrl = make_controller(controller, ReducedDynamics(dual_arm))
        logs[name] = simulate(plant, ctrl, reference, coords0, eta0, duration=3.0)
    mj, red = logs["mujoco"], logs["reduced"]
    to_reference = np.max(np.hypot(*(mj.coords[:, :2] - mj.ref_pose[:, :2]).T))
    to_reduced = np.max(np.hypot(*(mj.coords[:, :2] - red.coords[:, :2]).T))
    assert to_reference < 5e-3 and to_reduced < 5e-3, (to_reference, to_reduced)
    assert set(VALIDITY_SIGNALS) <= set(mj.signals) and not set(VALIDITY_SIGNALS) & set(red.signals)
    assert np.all(mj.signals["lift_off"] == 0.0) and np.all(mj.signals["tipped"] == 0.0)
    # the residual sideways slip of a turning base, |v omega| h / 2 = 1 mm/s here
    assert 1e-4 < np.max(mj.signals["slip_right"]) < 1e-2
    from mmctrl.sim.metrics import metrics

    m = metrics(mj)
    assert m["status"] == "ok" and m["liftoff_time"] == 0.0
    assert m["max_slip"] == pytest.approx(
        max(np.max(mj.signals["slip_right"]), np.max(mj.signals["slip_left"]))
    )
    assert "max_slip" not in metrics(red)  # the reduced plant has no validity signals


def test_case_a_start_lifts_a_wheel_then_tips_the_base_and_the_run_ends_tipped() -> None:
    """Case A's start (HSMNN asks about 2,770 N m of each wheel) on MuJoCo."""
    scenario = load_scenario("case-a").with_value("plant.engine", "mujoco")
    scenario = scenario.with_value("duration", 0.4)
    result = run_controller(scenario, "hsmnn")
    log, m = result.log, result.metrics
    assert result.status == "tipped" and log.meta["plant"] == "mujoco"
    first_lift = float(log.t[np.argmax(log.signals["lift_off"] > 0.5)])
    assert log.signals["lift_off"][0] == 0.0 and 0.0 < first_lift <= 0.02, first_lift
    # the log is kept up to and including the tipped state: the centre of mass behind the
    # axle (the wheels' edge of the support polygon, the base pitched back over 1 rad)
    margin = log.signals["support_margin"]
    assert margin[-1] < 0.0 and np.all(margin[:-1] >= 0.0) and log.signals["tipped"][-1] == 1.0
    tilt = np.maximum(np.abs(log.signals["roll"]), np.abs(log.signals["pitch"]))
    assert tilt[-1] > 1.0 and m["t_end"] == pytest.approx(log.t[-1]) and m["t_end"] < 0.4
    assert all(m[k] is None for k in ("sse_position", "sse_velocity", "effort"))
    assert m["max_tilt"] == pytest.approx(np.max(tilt)) and m["liftoff_time"] > 0.1
    assert "outside the support polygon, over the edge wheel_left-wheel_right" in m["cause"]
    from mmctrl.reports.claims import check_claims

    claims = check_claims(
        ["hsmnn.sse_position < bsc.sse_position"], {"hsmnn": result, "bsc": result}
    )
    assert claims[0]["holds"] is None and claims[0]["why"].startswith(
        "not comparable (hsmnn tipped at t = "
    )


def test_a_tip_over_raises_simulation_tipped_with_its_log(base_only: Robot) -> None:
    """60 N m on both wheels of the base robot at rest pitches it over its support sphere
    past a 0.2 rad tip angle: the run stops there, status tipped, its log kept."""
    tau = np.array([60.0, 60.0])
    reference = _still_reference(base_only)
    plant = MujocoPlant(base_only, settings=MujocoSettings(tip_angle=0.2))
    with pytest.raises(SimulationTipped) as info:
        simulate(
            plant,
            OpenLoop(ReducedDynamics(base_only), tau=tau),
            reference,
            base_only.neutral_coordinates(),
            duration=2.0,
        )
    log = info.value.log
    assert log.meta["status"] == "tipped" and len(log.t) < 2001
    assert abs(log.signals["pitch"][-1]) > 0.2 >= np.max(np.abs(log.signals["pitch"][:-1]))


def _still_reference(robot: Robot) -> Any:
    from mmctrl.signals.reference import ArmSinusoids, Line, Reference

    return Reference(Line((0.0, 0.0), 0.0, 0.1), ArmSinusoids.zeros(len(robot.arm_joints)))


def test_an_actuator_limit_holds_on_the_mujoco_plant(dual_arm: Robot) -> None:
    """Case A's HSMNN from its large initial error with the wheels limited to 30 N m: the
    applied torque (logged, and what MuJoCo got) never exceeds it."""
    from cases import case_a

    case = case_a(duration=0.05, uncertain=False)
    built = assembly.build(load_scenario("case-a"), dual_arm)
    actuators = Actuators.for_robot(dual_arm, 1e-3, limits="none", effort={"wheel_*": 30.0})
    plant = MujocoPlant(dual_arm)
    log = simulate(
        plant,
        case.controller("hsmnn"),
        case.reference,
        built.coords0,
        duration=0.05,
        actuators=actuators,
    )
    assert np.max(np.abs(log.tau_cmd[:, :2])) > 1000.0  # the command asks far more
    assert np.max(np.abs(log.tau[:, :2])) <= 30.0
    assert np.array_equal(plant.data.ctrl, log.tau[-2])  # the last applied row reached MuJoCo


def test_velocity_limits_read_the_wheels_real_spin_on_mujoco() -> None:
    """Case B's CTC with the wheels limited to 20 rad/s: its first torques (up to 39 N m)
    break traction, and a slipping wheel spins faster than the rolling constraint's
    ``s (v - y_w omega) / r`` says. The limit reads MuJoCo's joint speed, so a wheel stays
    within 20 rad/s plus what one period's torque can add, ``max |tau| dt / I`` (I = m r^2
    / 2 of case-b's 0.25 kg wheels); read from the no-slip rate it spun to 5,320 rad/s."""
    scenario = load_scenario("case-b").with_value("plant.engine", "mujoco")
    scenario = scenario.with_value("duration", 0.5)
    scenario = scenario.with_value("plant.actuators.velocity", {"wheel_*": 20.0})
    log = run_controller(scenario, "ctc").log
    spin = np.diff(log.coords[:, 3:5], axis=0) / np.diff(log.t)[:, None]  # mean per period
    inertia = 0.5 * 0.25 * 0.05**2
    bound = 20.0 + np.max(np.abs(log.tau[:, :2])) * 1e-3 / inertia
    assert np.max(np.abs(log.signals["slip_right"])) > 1.0  # the wheels do slip
    assert 20.0 < np.max(np.abs(spin)) <= bound, (np.max(np.abs(spin)), bound)


class _Recording(OpenLoop):
    """A constant torque; records the measurement it is given."""

    def __init__(self, nominal: Any, tau: np.ndarray) -> None:
        super().__init__(nominal, tau)
        self.seen: list[np.ndarray] = []

    def compute(self, t: float, state: Any, ref: Any) -> ControlOutput:
        self.seen.append(np.concatenate([state.coords, state.eta]))
        return ControlOutput(self.tau)

    def packed(self) -> None:
        return None


def test_wheel_encoders_read_mujocos_wheel_angles_on_a_slipping_wheel(base_only: Robot) -> None:
    """Wheel encoders on MuJoCo read the wheels' own joint angles: 8 N m on each wheel of
    the base breaks traction, so the encoder velocity ``r s (dQ(theta)) / dt`` runs ahead
    of the base's true v, and each reading is MuJoCo's wheel angle quantised."""
    counts = 4096
    sensors = Sensors.for_robot(base_only, 1e-3, counts_wheels=counts)
    plant = MujocoPlant(base_only, settings=MujocoSettings(wheel_mass=0.25))
    ctrl = _Recording(ReducedDynamics(base_only), np.array([8.0, 8.0]))
    reference = Reference(Circle((0.0, 0.0), 1.0, 1.0), ArmSinusoids.zeros(0))  # not read
    coords0 = base_only.neutral_coordinates()
    log = simulate(plant, ctrl, reference, coords0, duration=0.1, sensors=sensors)
    seen = np.array(ctrl.seen)
    delta = 2 * np.pi / counts
    assert len(seen) == len(log.t)
    assert np.max(np.abs(seen[:, 3:5] - log.coords[:, 3:5])) <= delta / 2 + 1e-12
    assert seen[-1, 5] > 2.0 * log.eta[-1, 0] > 0.0  # the encoders' v: the wheels' spin


def test_sensor_noise_with_one_seed_is_the_same_on_both_plants(dual_arm: Robot) -> None:
    """The same sensor model and seed: the measured minus the true state (the noise) is the
    same sequence on the reduced and the MuJoCo plant, whose true states differ."""
    dyn = ReducedDynamics(dual_arm)
    coords0 = dual_arm.neutral_coordinates()
    gravity = dyn.terms(dual_arm.configuration(coords0), np.zeros(dual_arm.n)).Gbar
    tau = np.linalg.solve(dyn.Bbar, gravity) + 2.0
    noise: dict[str, Any] = {"noise_pose": [0.01, 0.01, 0.02], "noise_arms": 0.003}
    noise["noise_eta"] = 0.05
    errors, trues = [], []
    for plant in (TruePlant(dual_arm), MujocoPlant(dual_arm)):
        ctrl = _Recording(dyn, tau)
        sensors = Sensors.for_robot(dual_arm, 1e-3, seed=11, **noise)
        log = simulate(
            plant, ctrl, _still_reference(dual_arm), coords0, duration=0.3, sensors=sensors
        )
        true = np.column_stack([log.coords, log.eta])
        errors.append(np.array(ctrl.seen) - true)
        trues.append(true)
    assert np.max(np.abs(trues[0] - trues[1])) > 1e-6  # two different true trajectories
    assert np.max(np.abs(errors[0])) > 1e-3  # noise there is
    assert np.max(np.abs(errors[0] - errors[1])) < 1e-12


def test_engine_selection_by_key_and_by_plant_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = load_scenario("case-a")
    assert scenario.plant_engine == "reduced"
    assert scenario.with_value("plant.engine", "mujoco").plant_engine == "mujoco"
    statuses = {}
    for how in (["--plant", "mujoco"], ["--set", "plant.engine=mujoco"], []):
        out = tmp_path / str(len(statuses))
        argv = ["run", "case-a", "--controller", "hsmnn", "--duration", "0.15", "--json"]
        code = main([*argv, "--out", str(out), "--no-figures", "--quiet", *how])
        data = json.loads(capsys.readouterr().out)["controllers"]["hsmnn"]
        statuses[" ".join(how) or "default"] = (code, data["status"], "max_tilt" in data)
        with np.load(out / "hsmnn.npz", allow_pickle=False) as saved:
            assert ("signal__lift_off" in saved.files) == bool(how), saved.files
    assert statuses == {
        "--plant mujoco": (3, "tipped", True),
        "--set plant.engine=mujoco": (3, "tipped", True),
        "default": (0, "ok", False),
    }


@pytest.mark.parametrize(
    "item, message",
    [
        ("plant.mujoco.timestep=0", "plant.mujoco.timestep=0: must be a finite number > 0"),
        ("plant.mujoco.tip_angle=4", "must be a finite number > 0 and <= 3.14159, got 4"),
        ("plant.mujoco.iterations=2.5", "must be an integer in [1, 100000], got 2.5"),
        ("plant.mujoco.integrator='rk45'", "must be one of RK4, implicitfast, implicit, Euler"),
        ("plant.mujoco.solref=[0.01]", "must have 2 entries, got 1"),
        ("plant.mujoco.solimp=[0.9,0.5,0.001,0.5,2]", "0 < dmin <= dmax < 1"),
        ("plant.mujoco.timestep=0.0007", "dt = 0.001 s must be a whole number of MuJoCo"),
        ("plant.mujoco.tip_angel=0.3", "unknown key; allowed: timestep"),
        ("plant.mujoco.joint_limits=1", "joint_limits=1: must be true or false"),
        ("plant.engine='bullet'", "must be one of reduced, mujoco, got 'bullet'"),
        ("plant.mujoco.wheel_mass=-1", "wheel_mass=-1: must be a finite number >= 0 and <="),
        ("plant.mujoco.sliding_friction='ice'", "must be one of coulomb, mujoco, got 'ice'"),
        ("robot.supports=[[0.3]]", "supports[0]: must be [x, y] [m] or [x, y, stiffness], got"),
        (
            "robot.supports=[[0.3, 0, 0]]",
            "supports[0][2]: must be a finite number >= 0.01 and <= 100",
        ),
        (
            "robot.supports=[[0.3, 0, 0.01], [-0.3, 0, 2]]",
            "the stiffest contact (2) is more than 100 times as stiff as the softest (0.01,",
        ),
        ("robot.contact_stiffness={support_0 = 200}", "must be a finite number >= 0.01 and <= 100"),
        ("robot.contact_stiffness=0.5", "contact_stiffness=0.5: must be a table, got float"),
        ("robot.supports=[[0.3, 500]]", "supports[0][1]: must be a finite number in [-100, 100]"),
        ("robot.supports=0.3", "must be a list of [x, y] points [m]"),
    ],
)
def test_bad_mujoco_settings_exit_2_with_one_line(
    item: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(["run", "case-b", "--plant", "mujoco", "--set", item, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_wheel_mass_on_a_robot_whose_wheels_have_mass_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "case-a", "--plant", "mujoco", "--set", "plant.mujoco.wheel_mass=0.3"]
    code = main([*argv, "--out", str(tmp_path / "out"), "--duration", "0.01"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.endswith(
        "plant.mujoco.wheel_mass=0.3: the URDF of dual-arm gives the wheel of "
        "wheel_right_joint 1 kg; wheel_mass is for massless wheels only (leave it 0)"
    ), err


def test_case_b_on_mujoco_gives_its_wheels_mass_and_an_unstable_step_says_so() -> None:
    """case-b.toml's ``[plant.mujoco] wheel_mass``: HSMNN's first torques (20-40 N m per
    wheel, about ten times the traction) break traction and the wheels slip, but the run
    goes on (it tips over later); with the massless floor instead MuJoCo's step blows up at
    once and the run's cause says so."""
    scenario = load_scenario("case-b").with_value("plant.engine", "mujoco")
    scenario = scenario.with_value("duration", 0.1)
    assert assembly.mujoco_settings(scenario).wheel_mass == 0.25
    result = run_controller(scenario, "hsmnn")
    assert result.status == "ok" and result.metrics["max_slip"] > 10.0
    floored = run_controller(scenario.with_value("plant.mujoco.wheel_mass", 0.0), "hsmnn")
    cause = floored.metrics["cause"]
    assert floored.status == "diverged" and floored.metrics["t_end"] < 0.01, cause
    assert "MuJoCo's step went unstable between t = " in cause and "wheel_mass" in cause


def test_declared_supports_by_key_and_option_and_inspect_prints_the_shares(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``[robot] supports`` and ``--support X,Y`` put support spheres where they say (in
    place of Case B's two default ones); ``inspect`` prints the supports and each contact's
    share of the weight at rest: Case A's three points (its URDF's front caster at x = 1.1 m)
    by statics, its centre of mass 0.284 m ahead of the axle."""
    from mmctrl.studies.assembly import build, make_plant

    scenario = load_scenario("case-b").with_value("plant.engine", "mujoco")
    declared = scenario.with_value("robot.supports", [[0.3, 0.1], [-0.3, -0.1]])
    assert declared.supports() == [(0.3, 0.1), (-0.3, -0.1)]
    plant = make_plant(declared, build(declared))
    assert plant.supports() == {
        "support_0": pytest.approx((0.3, 0.1, 0.025)),
        "support_1": pytest.approx((-0.3, -0.1, 0.025)),
    }
    assert main(["inspect", "dual-arm"]) == 0
    out = capsys.readouterr().out
    assert "supports on the MuJoCo plant (x, y from P0 [m]): support_0 (1.1, 0; r 0.05)" in out
    assert "support_0 25.8 %, wheel_right 37.1 %, wheel_left 37.1 %" in out
    assert main(["inspect", "diff-drive-base", "--support=-0.3,0", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["supports"] == {"support_0": [-0.3, 0.0, 0.025]}
    assert info["rest_loads"]["support_0"] < 0.1  # of 98 N: the centre of mass is at x = 0
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", "diff-drive-base", "--support", "1,2,3,4"])
    assert exit_info.value.code == 2 and "must be X,Y" in capsys.readouterr().err
    # a support's stiffness as a third number: inspect prints it and the shares it gives
    assert main(["inspect", "dual-arm", "--support=-0.5,0,0.5"]) == 0
    out = capsys.readouterr().out
    assert "contact stiffness (relative to the default 1): support_0 1, support_1 0.5, " in out
    assert "support_0 29.5 %, support_1 8.3 %, wheel_right 31.1 %, wheel_left 31.1 %" in out
    with pytest.raises(SystemExit) as exit_info:
        main(["inspect", "dual-arm", "--support=-0.5,0,0"])
    assert exit_info.value.code == 2 and "must be a finite number >= 0.01 and <= 100" in (
        capsys.readouterr().err
    )
    code = main(
        ["run", "case-b", "--plant", "mujoco", "--set", "robot.contact_stiffness={suport_1 = 0.5}"]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.endswith(
        "contact_stiffness.suport_1: not a ground contact of diff-drive-base on the MuJoCo "
        "plant; its contacts: wheel_right, wheel_left, support_0, support_1; did you mean "
        "'support_1' or 'support_0'?"
    ), err
    declared = scenario.with_value("robot.contact_stiffness", {"wheel_left": 0.5})
    assert make_plant(declared, build(declared)).stiffness["wheel_left"] == 0.5


def test_engine_mujoco_without_mujoco_is_one_line_exit_2(tmp_path: Path) -> None:
    code = (
        "import sys; sys.modules['mujoco'] = None\n"
        "from mmctrl.cli import main\n"
        f"sys.exit(main(['run', 'case-b', '--plant', 'mujoco', '--out', {str(tmp_path)!r}]))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (
        'mmctrl: error: --plant mujoco: "mujoco" needs the mujoco package, which does not '
        "import here (pip install 'mujoco>=4.1')"
    )


def test_compare_plants_side_by_side(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "case-a", "--plants", "reduced,mujoco", "--duration", "0.25"]
    code = main([*argv, "--out", str(out), "--no-figures", "--no-studies", "--quiet"])
    capsys.readouterr()
    assert code == 3  # on MuJoCo both controllers tip over
    for plant in ("reduced", "mujoco"):
        assert (out / plant / "report.md").is_file() and (out / plant / "hsmnn.npz").is_file()
    md = (out / "plants.md").read_text()
    assert "| hsmnn | reduced |" in md and "| hsmnn | mujoco |" in md
    reduced_section, mujoco_section = md.split("### reduced")[1].split("### mujoco")
    assert "not comparable" not in reduced_section and "holds" in reduced_section
    assert "not comparable (hsmnn tipped at t = " in mujoco_section
    assert (out / "plants.html").is_file()
    code = main([*argv, "--out", str(out), "--plant", "mujoco"])
    assert code == 2 and "--plant and --plants" in capsys.readouterr().err


def test_a_sweep_and_a_tuning_on_the_mujoco_plant(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Local workers build the MuJoCo plant from the scenario they are sent."""
    common = ["case-a", "--plant", "mujoco", "--duration", "0.03", "--quiet"]
    vary = ["--vary", "controllers.hsmnn.k_v=uniform(2,20)"]
    out = tmp_path / "sweep"
    code = main(
        ["sweep", *common, *vary, "--samples", "2", "--controllers", "hsmnn"]
        + ["--workers", "1", "--out", str(out), "--no-figures"]
    )
    assert code == 0, capsys.readouterr().err
    rows = (out / "runs.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",ok," in row for row in rows[1:]), rows
    spec = json.loads((out / "summary.json").read_text())
    assert spec["overrides"]["plant.engine"] == "mujoco"
    out = tmp_path / "tune"
    code = main(
        ["tune", *common, "--controllers", "hsmnn", "--trials", "1", "--objective"]
        + ["sse_position", "--out", str(out), "--no-figures"]
    )
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["hsmnn"]["trials"] == 1


def test_replay_of_mujoco_logs_a_tipped_one_included(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``mmctrl replay`` on MuJoCo logs (validity signals among their signals): two runs
    that tipped at different times, each animation ending where its log does."""
    pytest.importorskip("meshcat")
    import re

    from mmctrl.signals.log import SimulationLog

    out = tmp_path / "run"
    argv = ["run", "case-a", "--plant", "mujoco", "--duration", "0.3", "--out", str(out)]
    assert main([*argv, "--quiet", "--no-figures"]) == 3  # hsmnn and bsc tip over
    capsys.readouterr()
    tipped = SimulationLog.load(out / "hsmnn.npz")
    later = SimulationLog.load(out / "bsc.npz")
    assert tipped.meta["status"] == "tipped" and later.meta["status"] == "tipped"
    assert "slip_right" in tipped.signals and tipped.signals["tipped"][-1] == 1.0

    def duration(*logs: str) -> float:
        page = tmp_path / f"replay_{len(logs)}.html"
        assert main(["replay", *(str(out / name) for name in logs), "-o", str(page)]) == 0
        text = page.read_text(encoding="utf-8")
        config = re.search(r'id="mmctrl-config">(.*?)</script>', text, re.S)
        assert config is not None
        return float(json.loads(config.group(1))["duration"])

    end, last = float(tipped.t[-1]), float(later.t[-1])
    assert 0.1 < end < last - 1 / 30 < 0.3
    # frames at 30 per second: the last within one frame of the log's end
    assert abs(duration("hsmnn.npz") - end) < 1 / 30
    assert abs(duration("bsc.npz", "hsmnn.npz") - last) < 1 / 30


def test_a_sweep_counts_tipped_runs_in_its_table_and_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Case A's start tips the base over within 0.3 s on MuJoCo: the sweep's report table
    has a tipped column, its terminal line and summary count them, none is scored."""
    out = tmp_path / "sweep"
    argv = ["sweep", "case-a", "--plant", "mujoco", "--duration", "0.3", "--samples", "2"]
    argv += ["--vary", "controllers.hsmnn.k_v=uniform(2,20)", "--controllers", "hsmnn"]
    code = main([*argv, "--workers", "1", "--out", str(out), "--no-figures"])
    printed = capsys.readouterr().out
    assert code == 0, code  # a sweep counts its tipped runs, it does not fail on them
    assert "hsmnn: 0 ok, 0 diverged, 2 tipped, 0 error; 2 skipped" in printed, printed
    summary = json.loads((out / "summary.json").read_text())["controllers"]["hsmnn"]
    assert (summary["ok"], summary["tipped"], summary["skipped"]) == (0, 2, 2)
    report = (out / "report.md").read_text()
    assert "| controller | ok | diverged | tipped | error |" in report
    assert "| hsmnn | 0 | 0 | 2 | 0 | - |" in report
    assert "diverged, tipped (the base tipped over on the MuJoCo plant) and failed" in report


def test_a_dask_sweep_on_the_mujoco_plant_equals_the_local_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Dask workers build the MuJoCo plant from the scenario they are sent, as local ones do:
    the same rows, tipped runs included (Case A's start tips the base at 0.14-0.2 s)."""
    import csv

    distributed = pytest.importorskip("distributed")
    common = ["case-a", "--plant", "mujoco", "--duration", "0.3", "--quiet", "--no-figures"]
    common += ["--vary", "controllers.hsmnn.k_v=uniform(2,20)", "--samples", "2"]
    common += ["--controllers", "hsmnn,bsc"]
    codes = [main(["sweep", *common, "--workers", "1", "--out", str(tmp_path / "local")])]
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        where = ["--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "dask")]
        codes.append(main(["sweep", *common, *where]))
    err = capsys.readouterr().err
    assert codes[0] == codes[1], err

    def rows(folder: str) -> list[dict[str, str]]:
        with (tmp_path / folder / "runs.csv").open(newline="") as f:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]

    local, dask = rows("local"), rows("dask")
    assert len(local) == 4 and local == dask
    assert {r["status"] for r in local} == {"tipped"}


def test_tiago_realistic_nn_on_mujoco_stays_bounded_through_its_wheels_bouncing() -> None:
    """tiago-dual-realistic's NN on MuJoCo to 2.2 s: its saturated wheels bounce (a wheel
    off the ground about half the time) and slide. Every torque within TIAGo's URDF limits,
    the state stays bounded and the slip physical. (Before the plant capped a sliding
    wheel's Coulomb force at what stops the slip within a step, a landing wheel's impact
    load reversed its slip each step and the run diverged at t = 2.11 s, |eta| ~ 1e8.)"""
    scenario = load_scenario("tiago-dual-realistic").with_value("plant.engine", "mujoco")
    result = run_controller(scenario.with_value("duration", 2.2), "nn")
    assert result.status == "ok", result.metrics["cause"]
    assert result.metrics["max_slip"] < 2.0, result.metrics["max_slip"]
    assert np.all(np.isfinite(result.log.eta)) and np.max(np.abs(result.log.eta)) < 50.0
