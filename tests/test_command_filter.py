"""Commands within reach: the command filter (mmctrl.controllers.command, issue 24).

* from rest onto a 0.4 m/s circle, a robot nobody tuned for (the Fetch-like robot of
  :mod:`untuned_robots`, 8.85 N m wheels from its URDF): with the filter CTC's and BSC's
  commanded wheel torque in the first 0.5 s stays within the effort limit, without it it
  does not (CTC asks about 36 N m);
* below the limits the filter is the linear critically damped low-pass: a ramp is followed
  with the lag ``2 zeta / omega_n``, a sinusoid with the continuous filter's gain; in closed
  loop on Case B (no limits) ``V_cd`` follows the raw command;
* the compiled and interpreted ticks agree bit for bit with the filter on, the numpy path
  to rounding; the limits come from the actuators as documented; bad values are one line.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cases import run_built
from untuned_robots import fetch_like_scenario, fetch_like_urdf

from mmctrl.controllers import CONTROLLERS
from mmctrl.controllers.command import CF_ZETA, command_limits, filter_start, filter_step
from mmctrl.kernels.family import numba_available
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.plants.reduced import TruePlant
from mmctrl.signals.log import SimulationLog
from mmctrl.studies import assembly
from mmctrl.studies.experiment import run_controller
from mmctrl.studies.scenario import Scenario, load_scenario

WHEEL_EFFORT = 8.85  # [N m] the Fetch-like robot's wheels (its URDF)
TICKS = tuple(name for name, (cls, _) in CONTROLLERS.items() if cls.has_tick)


@functools.cache
def fetch_like(folder: str) -> Scenario:
    path = Path(folder)
    return load_scenario(fetch_like_scenario(path, fetch_like_urdf(path), duration=0.5))


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    return fetch_like(str(tmp_path_factory.mktemp("fetch_like")))


@functools.cache
def _run(sc: Scenario, name: str, on: bool) -> SimulationLog:
    return run_controller(sc.with_value("command_filter", on), name).log


@pytest.mark.parametrize("name", ["ctc", "bsc", "qp"])
def test_a_start_from_rest_asks_only_what_the_wheels_can_give(
    scenario: Scenario, name: str
) -> None:
    on, off = _run(scenario, name, True), _run(scenario, name, False)
    peak_on = float(np.max(np.abs(on.commanded[:, :2])))
    peak_off = float(np.max(np.abs(off.commanded[:, :2])))
    assert peak_on <= WHEEL_EFFORT, peak_on
    if name != "qp":  # the QP clips its own command at the limits
        assert peak_off > WHEEL_EFFORT, peak_off
    assert "V_raw" in on.signals and "V_raw" not in off.signals
    # the command starts at the measured rest and rises no faster than the limits allow
    parts = assembly.assemble(scenario, name)
    limits = parts.controller.command_limits
    assert limits is not None  # a scenario turns the filter on by default
    M, R = limits
    np.testing.assert_array_equal(on.signals["V_cd"][0], np.zeros(len(M)))
    assert np.all(np.abs(on.signals["V_cd_dot"]) <= R)
    assert np.all(np.abs(on.signals["V_cd"][:, :2]) <= M[:2] * (1 + 1e-9))


def test_the_limits_follow_from_the_actuators(scenario: Scenario) -> None:
    """Speed: a wheel pair's ``r V / 2`` for v (the box of v and omega within the wheels'
    speed), the arm joints' rates unlimited unless ``command_filter_joint_speed``, then each
    joint's own URDF velocity; acceleration: the box's demand on every actuator at most
    ``fraction E`` at the nominal inertia; unlimited actuators: no limit."""
    parts = assembly.assemble(scenario, "ctc")
    ctrl, nominal = parts.controller, parts.nominal
    M, R = ctrl.command_limits
    p = ctrl.params
    assert M[0] == pytest.approx(0.0613 * 17.4 / 2)  # r V / 2 [m/s]
    assert np.all(np.isinf(M[2:]))
    robot = ctrl.robot
    A = np.linalg.solve(
        nominal.Bbar, nominal.mass(robot.configuration(robot.neutral_coordinates()))
    )
    demand = np.abs(A) @ R
    E = np.array(p.effort_limit, dtype=float)
    assert np.all(demand <= p.command_filter_fraction * E * (1 + 1e-12))
    assert np.any(demand >= p.command_filter_fraction * E * (1 - 1e-12))  # a row is tight
    arms, _ = command_limits(nominal, p.effort_limit, p.velocity_limit, 0.8, joint_speed=True)
    np.testing.assert_array_equal(arms[:2], M[:2])
    np.testing.assert_allclose(arms[2:], p.velocity_limit[2:])  # each joint's own motor
    speeds = np.abs(np.asarray(nominal.Bbar).T) @ arms
    assert np.all(speeds <= np.array(p.velocity_limit) * (1 + 1e-12))
    free_M, free_R = command_limits(nominal, None, None, 0.8)
    assert np.all(np.isinf(free_M)) and np.all(np.isinf(free_R))


def test_below_the_limits_the_filter_follows_with_its_lag() -> None:
    wn, h = 30.0, 1e-3
    inf = np.full(1, math.inf)
    x1, x2 = filter_start(np.zeros(1), inf)
    c = 0.5  # a ramp u = c t
    for k in range(1, 2001):
        x1, x2 = filter_step(x1, x2, np.array([c * k * h]), inf, inf, wn, h)
    lag = (c * 2000 * h - x1[0]) / c
    assert lag == pytest.approx(2 * CF_ZETA / wn, rel=0.05)
    assert x2[0] == pytest.approx(c, rel=1e-6)
    # a sinusoid at 5 rad/s: the gain of wn^2 / (s + wn)^2
    w = 5.0
    x1, x2 = filter_start(np.zeros(1), inf)
    out = []
    for k in range(1, 6001):
        x1, x2 = filter_step(x1, x2, np.array([math.sin(w * k * h)]), inf, inf, wn, h)
        out.append(x1[0])
    gain = max(out[3000:])
    assert gain == pytest.approx(1.0 / (1.0 + (w / wn) ** 2), rel=0.01)


def test_the_rate_limit_holds_exactly_and_the_magnitude_is_reached() -> None:
    M, R = np.array([0.4]), np.array([0.6])
    x1, x2 = filter_start(np.zeros(1), M)
    for _ in range(3000):
        x1, x2 = filter_step(x1, x2, np.array([5.0]), M, R, 30.0, 1e-3)
        assert abs(x2[0]) <= R[0]
    assert x1[0] == pytest.approx(0.4, abs=1e-6)


def test_in_closed_loop_below_the_limits_vcd_follows_the_raw_command() -> None:
    """Case B (no actuator limits: the linear filter only), CTC from its start on the line:
    after the first 0.3 s ``V_cd`` stays within the ramp lag of the raw command."""
    sc = load_scenario("case-b").with_value("duration", 2.0).with_value("command_filter", True)
    log = run_controller(sc, "ctc").log
    raw, vcd, t = log.signals["V_raw"], log.signals["V_cd"], np.asarray(log.t)
    wn = 30.0
    rate = np.max(np.abs(np.gradient(raw, t, axis=0)[t > 0.2]), axis=0)
    late = t > 0.3
    gap = np.max(np.abs(vcd[late] - raw[late]), axis=0)
    assert np.all(gap <= 1.5 * (2 * CF_ZETA / wn) * rate + 1e-6), (gap, rate)
    off = run_controller(sc.with_value("command_filter", False), "ctc")
    on = run_controller(sc, "ctc")
    assert on.metrics["final_position_error"] < 2 * off.metrics["final_position_error"] + 0.01


def _paths(sc: Scenario, name: str, path: str) -> SimulationLog:
    sc = sc.with_value("duration", 0.3)
    built = assembly.build(sc)
    nominal = ReducedDynamics(built.robot)
    made = assembly.make_controller(sc, name, nominal)
    ctrl = type(made)(nominal, made.params, path=path)
    assert ctrl.path == path and ctrl.command_limits is not None
    plant = TruePlant(built.robot, built.events, joint_ranges=sc.joint_ranges)
    parts = assembly.assemble(sc, name, built=built)
    return run_built(sc, built, plant, ctrl, actuators=parts.actuators)


@pytest.mark.skipif(not numba_available(), reason="numba is not installed")
@pytest.mark.parametrize("name", TICKS)
def test_compiled_and_interpreted_agree_bit_for_bit_with_the_filter(
    scenario: Scenario, name: str
) -> None:
    a, b = _paths(scenario, name, "compiled"), _paths(scenario, name, "interpreted")
    for field in ("coords", "eta", "tau"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert list(a.signals) == list(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)
    if name in ("ctc", "bsc", "qp"):  # no adaptation to amplify rounding: numpy is close
        c = _paths(scenario, name, "numpy")
        tol = 1e-6 if name == "qp" else 1e-9  # qp's numpy path: proxsuite at eps_abs 1e-7
        np.testing.assert_allclose(c.eta, a.eta, rtol=0, atol=tol)
        np.testing.assert_allclose(c.signals["V_cd"], a.signals["V_cd"], rtol=0, atol=tol)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--set", "command_filter=3"), "command_filter=3: must be true or false"),
        (("--set", "controllers.ctc.command_filter_wn=-1"), "command_filter_wn"),
        (("--set", "controllers.ctc.command_filter_fraction=1.5"), "command_filter_fraction"),
        (("--set", "controllers.ctc.command_filter=yes"), "command_filter"),
    ],
)
def test_bad_values_are_one_line(
    mmctrl_cli: Any, tmp_path: Path, args: tuple[str, ...], words: str
) -> None:
    run = ("run", "case-b", "--controller", "ctc", "--duration", "0.01", "--quiet")
    result = mmctrl_cli(*run, "--no-figures", "--out", str(tmp_path / "out"), *args)
    assert result.returncode == 2, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], result.stderr
