"""The actuator model (mmctrl.plants.actuators): each limit against its closed form, the URDF
limits and their overrides, and the kernel compiled against interpreted bit for bit."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from mmctrl.errors import ParameterError
from mmctrl.plants.actuators import (
    EFFORT,
    RATE,
    VELOCITY,
    Actuators,
    actuator_limits,
    actuator_step,
    joint_rates,
    per_joint,
    unlimited_joints,
    wheel_rows,
)
from mmctrl.studies import assembly

NAMES = ("wheel_r", "wheel_l", "arm_1", "arm_2")


def _run(act: Actuators, commands: np.ndarray, rates: np.ndarray | None = None) -> np.ndarray:
    rates = np.zeros_like(commands) if rates is None else rates
    return np.array([act.step(c, w) for c, w in zip(commands, rates)])


def test_nothing_configured_is_the_identity() -> None:
    act = Actuators(NAMES, 0.001)
    assert act.is_identity
    cmd = np.random.default_rng(0).normal(0.0, 1e3, (50, 4))
    assert _run(act, cmd).tobytes() == cmd.tobytes()  # bit for bit
    limited = Actuators(NAMES, 0.001, effort=1.0, lag=0.01, rate=1.0, velocity=1.0)
    assert math.isnan(limited.step(np.full(4, math.nan), np.zeros(4))[0])  # NaN passes


def test_saturation_is_never_exceeded() -> None:
    rng = np.random.default_rng(1)
    effort = [6.0, 6.0, 43.0, 0.5]
    act = Actuators(NAMES, 0.001, effort=effort, lag=[0.0, 0.003, 0.02, 1e-5], rate=2e4)
    cmd = rng.normal(0.0, 100.0, (2000, 4)) * rng.uniform(0.0, 3.0, (2000, 1))
    cmd[-300:] = 1e3  # held long enough for every lag to reach the limit
    out = _run(act, cmd)
    assert np.all(np.abs(out) <= np.array(effort))
    assert np.abs(out).max(axis=0).tolist() == pytest.approx(effort, rel=1e-3)  # reached
    clipped = np.abs(cmd[:, 0]) > effort[0]
    plain = Actuators(NAMES, 0.001, effort=effort)
    applied = _run(plain, cmd)
    assert np.array_equal(applied, np.clip(cmd, -np.array(effort), np.array(effort)))
    assert np.any(clipped)


def test_velocity_limit_cuts_only_torque_that_pushes_further() -> None:
    act = Actuators(NAMES, 0.001, velocity=[10.0, 10.0, 2.0, 2.0])
    cmd = np.array([5.0, -5.0, 3.0, -3.0])
    # below the limits: everything passes
    assert act.step(cmd, np.array([9.9, -9.9, 1.9, 1.9])).tolist() == cmd.tolist()
    # at/beyond the limit in the torque's direction: 0; against it (braking): passes
    out = act.step(cmd, np.array([10.0, -10.0, -2.5, 2.5]))
    assert out.tolist() == [0.0, 0.0, 3.0, -3.0]
    assert act.active.tolist() == [VELOCITY, VELOCITY, 0, 0]
    out = act.step(cmd, np.array([-10.0, 10.0, 2.0, -2.0]))
    assert out.tolist() == [5.0, -5.0, 0.0, 0.0]


def test_lag_step_reaches_63_percent_after_one_time_constant() -> None:
    dt, T = 0.001, 0.02
    m = round(T / dt)
    act = Actuators(NAMES, dt, lag=T)
    out = _run(act, np.ones((3 * m, 4)))
    j = np.arange(3 * m)
    closed = 1.0 - np.exp(-(j + 1) * dt / T)  # the lag's value at the end of tick j
    assert np.max(np.abs(out[:, 0] - closed)) < 1e-12
    assert abs(out[m - 1, 2] - (1.0 - math.exp(-1.0))) < 1e-12  # period ending at t = T
    # per joint, and 0 = no lag (the command itself, no period of delay)
    act = Actuators(NAMES, dt, lag={"wheel_*": 0.0, "arm_1": T})
    out = _run(act, np.ones((m, 4)))
    assert out[0].tolist() == [1.0, 1.0, -math.expm1(-dt / T), 1.0]


def test_rate_limit() -> None:
    dt, R = 0.001, 500.0
    act = Actuators(NAMES, dt, rate={"arm_*": R})
    rng = np.random.default_rng(2)
    cmd = rng.normal(0.0, 5.0, (500, 4))
    out = _run(act, cmd)
    steps = np.abs(np.diff(np.vstack([np.zeros(4), out]), axis=0))
    assert np.all(steps[:, 2:] <= R * dt * (1.0 + 1e-12))
    assert np.array_equal(out[:, :2], cmd[:, :2])  # wheels unlimited
    act = Actuators(NAMES, dt, rate=R)
    out = _run(act, np.full((30, 4), 10.0))  # a ramp of R dt per tick to the command
    assert out[:, 0].tolist() == pytest.approx(np.minimum(R * dt * np.arange(1, 31), 10.0))
    assert act.active[0] == 0 and out[-1, 0] == 10.0


@pytest.mark.parametrize("k", [0, 1, 3])
def test_latency_applies_the_command_of_k_ticks_before(k: int) -> None:
    act = Actuators(NAMES, 0.001, latency=k)
    cmd = np.random.default_rng(3).normal(0.0, 1.0, (40, 4))
    out = _run(act, cmd)
    assert np.all(out[:k] == 0.0)  # nothing commanded before the start
    assert np.array_equal(out[k:], cmd[: len(cmd) - k])
    act.reset()
    assert np.array_equal(_run(act, cmd), out)


def test_effort_flag_and_limits_in_order() -> None:
    act = Actuators(NAMES, 0.001, effort=2.0, latency=1)
    act.step(np.array([5.0, 1.0, -5.0, 0.0]), np.zeros(4))
    out = act.step(np.zeros(4), np.zeros(4))  # the delayed command, clipped
    assert out.tolist() == [2.0, 1.0, -2.0, 0.0]
    assert act.active.tolist() == [EFFORT, 0, EFFORT, 0]
    act = Actuators(NAMES, 0.001, rate=1.0)
    act.step(np.ones(4), np.zeros(4))
    assert act.active.tolist() == [RATE] * 4


def test_bad_parameters_are_refused() -> None:
    for kwargs in (
        {"effort": -1.0},
        {"effort": 0.0},
        {"velocity": math.nan},
        {"rate": [1.0, 2.0]},
        {"lag": -0.1},
        {"latency": -1},
        {"latency": 1.5},
        {"effort": {"nope": 1.0}},
        {"effort": {"x*": 1.0}},
    ):
        with pytest.raises(ParameterError):
            Actuators(NAMES, 0.001, **kwargs)
    with pytest.raises(ParameterError, match="4 commands"):
        Actuators(NAMES, 0.001).step(np.zeros(3), np.zeros(3))


def test_glob_overrides_exact_names_win() -> None:
    got = per_joint(NAMES, {"arm_1": 1.0, "arm_*": 2.0, "wheel_?": 3.0}, "effort")
    assert got == {"arm_1": 1.0, "arm_2": 2.0, "wheel_r": 3.0, "wheel_l": 3.0}


def test_urdf_limits_and_overrides(dual_arm) -> None:
    lim = actuator_limits(dual_arm)
    assert lim.names == dual_arm.tau_names
    # the bundled wheels have no <limit>: unlimited; the arm joints 500 N m, 10 rad/s
    assert lim.effort == (None, None, 500.0, 500.0, 500.0, 500.0)
    assert lim.velocity == (None, None, 10.0, 10.0, 10.0, 10.0)
    assert unlimited_joints(dual_arm) == {"effort": lim.names[:2], "velocity": lim.names[:2]}
    lim = actuator_limits(dual_arm, effort={"right_arm_*": 150.0, "wheel_right_joint": 60.0})
    assert lim.as_dict()["right_arm_joint2"] == {"effort": 150.0, "velocity": 10.0}
    assert lim.as_dict()["wheel_right_joint"]["effort"] == 60.0
    assert actuator_limits(dual_arm, "none").effort == (None,) * 6
    with pytest.raises(ParameterError, match="matches no actuated joint"):
        actuator_limits(dual_arm, velocity={"caster_*": 1.0})
    act = Actuators.for_robot(dual_arm, 0.001, velocity={"wheel_*": 20.0})
    assert act.velocity.tolist()[:3] == [20.0, 20.0, 10.0]
    assert act.effort.tolist()[:3] == [math.inf, math.inf, 500.0]


def test_joint_rates_are_the_wheel_spin_rates(dual_arm) -> None:
    from mmctrl.model.dynamics import selection_matrix

    S = selection_matrix(dual_arm)
    eta = np.random.default_rng(4).normal(size=dual_arm.n)
    qdot = S @ eta
    idx = [dual_arm.right_wheel.v_index, dual_arm.left_wheel.v_index, *dual_arm.arm_v_indices]
    out = np.empty(dual_arm.n)
    joint_rates(eta, wheel_rows(dual_arm), out)
    assert np.max(np.abs(out - qdot[idx])) < 1e-12


def test_compiled_kernel_is_bit_identical_to_interpreted() -> None:
    numba = pytest.importorskip("numba")
    step = numba.njit(error_model="numpy")(actuator_step)
    rates = numba.njit(error_model="numpy")(joint_rates)
    rng = np.random.default_rng(5)
    n = 6
    kwargs = {
        "effort": rng.uniform(1.0, 50.0, n).tolist(),
        "velocity": [None, 3.0, 1.0, 2.0, None, 0.5],
        "rate": [2e3, None, 5e2, 1e4, 3e3, 1e2],
        "lag": [0.0, 0.004, 0.013, 0.0011, 0.05, 0.0],
        "latency": 2,
    }
    a = Actuators([f"j{i}" for i in range(n)], 0.001, **kwargs)
    b = Actuators([f"j{i}" for i in range(n)], 0.001, **kwargs)
    wheel = rng.normal(size=4)
    seen = 0
    for _ in range(3000):
        cmd = rng.normal(0.0, 30.0, n)
        eta = rng.normal(0.0, 2.0, n)
        w1, w2 = np.empty(n), np.empty(n)
        joint_rates(eta, wheel, w1)
        rates(eta, wheel, w2)
        assert w1.tobytes() == w2.tobytes()
        y1 = a.step(cmd, w1)
        y2 = np.empty(n)
        step(cmd, w2, *b.kernel_args(), y2, b.active)
        assert y1.tobytes() == y2.tobytes()
        assert np.array_equal(a.active, b.active)
        seen |= int(np.bitwise_or.reduce(a.active))
    assert seen == EFFORT | RATE | VELOCITY  # every branch ran


def test_inspect_names_the_joints_without_limits(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from mmctrl.cli import main

    assert main(["inspect", "dual-arm", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    wheels = ["wheel_right_joint", "wheel_left_joint"]
    assert info["unlimited"] == {"effort": wheels, "velocity": wheels}
    assert main(["inspect", "dual-arm"]) == 0
    out = capsys.readouterr().out
    assert f"no URDF <limit> (unlimited actuator): effort of {', '.join(wheels)}; velocity" in out
    assert "    wheel_right_joint (continuous): effort none, velocity none" in out
    assert "    right_arm_joint1 (revolute): effort " in out


# ------------------------------------------------------------------ scenario tables

PLANT = {
    "actuators": {
        "limits": "urdf",
        "effort": {"wheel_right_joint": 60.0, "right_arm_*": 150.0},
        "velocity": {"wheel_*": 20.0},
        "rate": 5000.0,
        "lag": {"wheel_*": 0.01, "left_arm_joint1": 0.005},
        "latency": 1,
    },
    "sensors": {
        "seed": 1,
        "noise": {"pose": [0.001, 0.001, 0.002], "arms": 0.0005, "eta": 0.01},
        "encoder_counts": {"wheels": 4096, "arms": 65536},
        "latency": 2,
    },
}


def _case_a(plant=None):  # type: ignore[no-untyped-def]
    from mmctrl.studies.scenario import Scenario, load_scenario

    table = load_scenario("case-a").table
    if plant is not None:
        table = {**table, "plant": plant}
    return Scenario.from_dict(table, source="s.toml")


def test_scenario_tables_build_the_models(dual_arm) -> None:
    scenario = _case_a(PLANT)
    act = assembly.make_actuators(scenario, dual_arm)
    assert act.latency == 1 and act.dt == scenario.dt
    assert act.effort.tolist() == [60.0, math.inf, 500.0, 500.0, 150.0, 150.0]
    assert act.velocity.tolist() == [20.0, 20.0, 10.0, 10.0, 10.0, 10.0]
    assert act.rate.tolist() == [5000.0] * 6
    assert act.lag.tolist() == [0.01, 0.01, 0.005, 0.0, 0.0, 0.0]
    sen = assembly.make_sensors(scenario, dual_arm)
    assert sen.latency == 2 and sen.seed == 1 and not sen.is_identity
    assert sen.delta.tolist() == [2 * math.pi / 4096, 2 * math.pi / 65536]
    # case-a says limits = "none" (the paper's idealisation) ...
    assert assembly.make_actuators(_case_a(), dual_arm).is_identity
    # ... without [plant]: URDF limits, exact readings
    assert assembly.make_actuators(_case_a({}), dual_arm).effort.tolist()[2:] == [500.0] * 4
    assert assembly.make_sensors(_case_a({}), dual_arm).is_identity
    none = assembly.make_actuators(_case_a({"actuators": {"limits": "none"}}), dual_arm)
    assert none.is_identity


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("actuators.limits", "soft", "plant.actuators.limits: must be one of urdf, none"),
        ("actuators.effort", 5.0, "plant.actuators.effort: must be a table"),
        (
            "actuators.effort.wheel_right_joint",
            -1.0,
            "plant.actuators.effort.wheel_right_joint: must be",
        ),
        ("actuators.rate", [1.0], "plant.actuators.rate: must be a finite number"),
        ("actuators.lag.x", math.nan, "plant.actuators.lag.x: must be"),
        ("actuators.latency", -1, "plant.actuators.latency: must be an integer >= 0"),
        ("actuators.slew", 1.0, "plant.actuators.slew: unknown key"),
        ("sensors.noise.pose", [0.1, 0.1], "plant.sensors.noise.pose: must have 3 entries"),
        ("sensors.noise.eta", -0.1, "plant.sensors.noise.eta: must be"),
        ("sensors.noise.theta", 0.1, "plant.sensors.noise.theta: unknown key"),
        (
            "sensors.encoder_counts.wheels",
            0,
            "plant.sensors.encoder_counts.wheels: must be an integer",
        ),
        ("sensors.seed", 1.5, "plant.sensors.seed: must be an integer"),
    ],
)
def test_scenario_tables_are_validated(key: str, value: object, message: str) -> None:
    import copy

    from mmctrl.errors import ScenarioError

    plant = copy.deepcopy(PLANT)
    *path, last = key.split(".")
    node = plant
    for part in path:
        node = node[part]
    node[last] = value
    with pytest.raises(ScenarioError, match="^s.toml: " + re.escape(message)):
        _case_a(plant)


def test_scenario_joint_names_are_checked_against_the_robot(dual_arm) -> None:
    from mmctrl.errors import ScenarioError

    bad = {"actuators": {"effort": {"wheel_middle_joint": 1.0}}}
    with pytest.raises(ScenarioError, match="s.toml: plant.actuators: effort: no actuated joint"):
        assembly.make_actuators(_case_a(bad), dual_arm)
    with pytest.raises(ScenarioError, match="s.toml: plant.actuators: effort: no actuated joint"):
        assembly.build(_case_a(bad), dual_arm)  # build checks them too
    bad = {"sensors": {"noise": {"arms": [0.1, 0.2]}}}
    with pytest.raises(ScenarioError, match="s.toml: plant.sensors: noise arms must have 4"):
        assembly.make_sensors(_case_a(bad), dual_arm)
    assembly.build(_case_a(PLANT), dual_arm)
    long = {"sensors": {"latency": 10001}}
    with pytest.raises(ScenarioError, match=r"latency must be .*\[0, 10000\].*MAX_LATENCY"):
        assembly.build(_case_a(long), dual_arm)


def test_latency_limit_is_raisable_in_python(monkeypatch: pytest.MonkeyPatch) -> None:
    from mmctrl import limits

    with pytest.raises(ParameterError, match="MAX_LATENCY"):
        Actuators(NAMES, 0.001, latency=20_000)
    monkeypatch.setattr(limits, "MAX_LATENCY", 20_000)
    assert Actuators(NAMES, 0.001, latency=20_000).fifo.size == 20_000 * 4


def test_a_urdf_with_low_wheel_limits(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from conftest import edit_urdf
    from lxml import etree

    from mmctrl.model.robot import bundled_urdf, load_robot

    def edit(root) -> None:  # type: ignore[no-untyped-def]
        for joint in root.iter("joint"):
            name = joint.get("name")
            if name.startswith("wheel_"):
                etree.SubElement(joint, "limit", effort="20", velocity="15")
            elif name == "left_arm_joint2":
                joint.find("limit").set("effort", "0")  # 0: not specified, unlimited

    robot = load_robot(edit_urdf(bundled_urdf("dual-arm"), tmp_path / "low.urdf", edit))
    lim = actuator_limits(robot).as_dict()
    assert lim["wheel_right_joint"] == lim["wheel_left_joint"] == {"effort": 20.0, "velocity": 15.0}
    assert lim["left_arm_joint2"] == {"effort": None, "velocity": 10.0}
    assert unlimited_joints(robot) == {"effort": ("left_arm_joint2",), "velocity": ()}
    act = Actuators.for_robot(robot, 0.001, lag=0.002)
    cmd = np.random.default_rng(7).normal(0.0, 200.0, (500, robot.n))  # 24.4 N m and more
    out = _run(act, cmd)
    assert np.all(np.abs(out[:, :2]) <= 20.0) and np.abs(out[:, :2]).max() > 19.0
