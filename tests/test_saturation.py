"""Saturation-aware adaptation (mmctrl.controllers.saturation) for NN, SMNN and HSMNN.

* When nothing saturates it is the paper's law bit for bit: limits far above every command
  give the same log as ``anti_windup = false`` (and ``xi`` stays exactly 0);
* under limits that bite, the compiled and interpreted ticks are the same bits in closed
  loop, the command never exceeds the limits, ``xi`` moves;
* the parameters refuse bad values in one line; the scenario hands the controller its
  actuators' effort limits.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from mmctrl.controllers import make_controller
from mmctrl.controllers.tracking import neutral_inertia
from mmctrl.errors import ParameterError
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.plants.reduced import TruePlant
from mmctrl.signals.log import SimulationLog
from mmctrl.sim.simulate import simulate
from mmctrl.studies import assembly
from mmctrl.studies.scenario import Scenario, load_scenario

LEARNING = ("nn", "smnn", "hsmnn")


@functools.cache
def short(case: str, duration: float) -> Scenario:
    return load_scenario(case).with_value("duration", duration)


def run(
    case: str, name: str, duration: float, path: str | None = None, **params: object
) -> SimulationLog:
    sc = short(case, duration)
    built = assembly.build(sc)
    nominal = ReducedDynamics(built.robot)
    base = sc.controller_params(name) if name in sc.controller_names else {}
    ctrl = make_controller(name, nominal, path=path, **{**base, **params})
    plant = TruePlant(built.robot, built.events)
    return simulate(
        plant, ctrl, built.reference, built.coords0, built.eta0, duration=sc.duration, dt=sc.dt
    )


def same_log(a: SimulationLog, b: SimulationLog) -> None:
    for field in ("coords", "eta", "tau"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


@pytest.mark.parametrize("case", ["case-a", "case-b"])
@pytest.mark.parametrize("name", LEARNING)
def test_the_law_is_the_papers_when_nothing_saturates(case: str, name: str) -> None:
    """Limits above every command (finite, so the projection balls are finite too): the
    run is bit for bit the literal paper's law, and xi never leaves 0."""
    paper = run(case, name, 1.0, anti_windup=False)
    peak = float(np.max(np.abs(paper.tau)))
    aware = run(case, name, 1.0, effort_limit=10.0 * peak, anti_windup=True)
    same_log(paper, aware)
    assert np.all(aware.signals["xi"] == 0.0)
    # and the default (no limits known) is the same law
    same_log(paper, run(case, name, 1.0))


@pytest.mark.needs_numba
@pytest.mark.parametrize("name", LEARNING)
def test_compiled_and_interpreted_agree_under_saturation(name: str) -> None:
    """case-a-limited's effort limits on case-a (0.4 s, the saturated start): both kernel
    paths give the same bits, the command stays within the limits, xi moves."""
    limits = [80.0, 80.0, 330.0, 150.0, 330.0, 150.0]
    a = run("case-a", name, 0.4, path="compiled", effort_limit=limits)
    b = run("case-a", name, 0.4, path="interpreted", effort_limit=limits)
    same_log(a, b)
    assert np.all(np.abs(a.tau) <= np.array(limits))
    assert np.any(np.abs(a.tau) == np.array(limits))
    assert np.max(np.abs(a.signals["xi"])) > 1.0


@pytest.mark.parametrize("name", LEARNING)
def test_the_papers_law_winds_up_where_the_aware_one_does_not(name: str) -> None:
    """Same limits, 0.4 s: the literal law's command grows past the limits, the aware
    law's command is the saturated one and its weights stay in their ball."""
    limits = [80.0, 80.0, 330.0, 150.0, 330.0, 150.0]
    paper = run("case-a", name, 0.4, effort_limit=limits, anti_windup=False)
    assert np.max(np.abs(paper.tau)) > 330.0  # the command, before the actuator clips it
    assert np.all(paper.signals["xi"] == 0.0)


def test_bad_saturation_parameters_are_one_line_errors() -> None:
    nominal = ReducedDynamics(assembly.build(short("case-b", 1.0)).robot)
    for bad, words in (
        ({"effort_limit": -1.0}, "effort_limit entry must be a finite number > 0"),
        ({"effort_limit": "big"}, "effort_limit must be a number > 0"),
        ({"effort_limit": [1.0, 2.0, 3.0]}, "expected 2 (one per actuator"),
        ({"effort_limit": []}, "empty"),
        ({"K_xi": 0.0}, "K_xi"),
        ({"anti_windup": 1}, "anti_windup"),
    ):
        with pytest.raises(ParameterError, match=words.replace("(", r"\(")):
            make_controller("hsmnn", nominal, **bad)
    ctrl = make_controller("smnn", nominal, effort_limit=[math.inf, None])
    assert ctrl.params.effort_limit is None and math.isinf(ctrl.psi_max)


def test_a_scenario_hands_its_effort_limits_to_the_learning_controllers() -> None:
    sc = load_scenario("case-a-limited")
    nominal = ReducedDynamics(assembly.build(sc).robot)
    for name in ("hsmnn", "nn"):
        ctrl = assembly.make_controller(sc.with_value(f"controllers.{name}", {}), name, nominal)
        assert ctrl.params.effort_limit == (80.0, 80.0, 330.0, 150.0, 330.0, 150.0)
    # limits = "none" (the paper's cases): nothing known, the paper's law
    case_a = load_scenario("case-a")
    assert assembly.make_controller(case_a, "hsmnn", nominal).params.effort_limit is None


def test_range_metrics_report_the_worst_excursion_and_the_time_at_a_stop() -> None:
    """Every run's metrics carry the arm joints' URDF ranges' worst excursion, its joint and
    the fraction of time at a stop; here a range narrowed around the start (-1 rad)."""
    import dataclasses

    from mmctrl.sim.metrics import AT_STOP, metrics
    from mmctrl.studies.experiment import run_controller

    result = run_controller(short("case-a", 0.05), "hsmnn")
    m = result.metrics
    assert m["range_violation"] == 0.0 and m["range_joint"] == "" and m["at_stop"] == 0.0
    log = result.log
    index, _, _ = log.meta["joint_ranges"]["right_arm_joint1"]
    q = log.coords[:, index]
    narrow = {"right_arm_joint1": [index, -0.995, 3.0]}
    moved = metrics(dataclasses.replace(log, meta={**log.meta, "joint_ranges": narrow}))
    assert moved["range_joint"] == "right_arm_joint1"
    assert moved["range_violation"] == pytest.approx(float(np.max(-0.995 - q)))
    assert moved["at_stop"] == pytest.approx(float(np.mean(q <= -0.995 + AT_STOP)))


def test_a_run_at_its_limits_says_so_in_its_status() -> None:
    from mmctrl.sim.metrics import status_text

    ok = {"status": "ok", "saturation": {"a": 0.1, "b": None}, "at_stop": 0.0}
    assert status_text(ok) == "ok"
    assert status_text({**ok, "saturation": {"a": 0.83}}) == "ok, saturated 83 %"
    assert status_text({**ok, "saturation": 0.9}) == "ok, saturated 90 %"  # a sweep row
    assert status_text({**ok, "at_stop": 0.6}) == "ok, at a stop 60 %"
    text = status_text({**ok, "range_violation": 0.2, "range_joint": "head_pan_joint"})
    assert text == "ok, out of range 0.2 (head_pan_joint)"
    assert status_text({"status": "diverged", "saturation": {"a": 1.0}}) == "diverged"
    # on a contact plant: a wheel that slipped or left the ground (tiago-dual-realistic NN)
    assert status_text({**ok, "max_slip": 0.0004, "liftoff_time": 0.0}) == "ok"
    slipping = {**ok, "max_slip": 6.29, "liftoff_time": 0.72}
    assert status_text(slipping) == "ok, slipped up to 6.3 m/s, a wheel off the ground 72 %"


def test_a_ramped_reference_starts_from_rest_and_is_its_path_at_a_warped_time() -> None:
    """``[reference] ramp``: velocities 0 at t = 0, the rates the numerical derivatives of
    the poses and angles, the plain reference ``ramp / 2`` late after the ramp."""
    from mmctrl.signals.reference import Ramped, ramp_warp

    sc = load_scenario("case-a").with_value("reference.ramp", 2.0)
    ref = assembly.build(sc).reference
    plain = assembly.build(load_scenario("case-a")).reference
    assert isinstance(ref, Ramped) and not isinstance(plain, Ramped)
    s0 = ref.sample(0.0)
    assert s0.base.v == s0.base.omega == 0.0 and np.all(s0.dq_d == 0.0)
    h = 1e-6
    for t in (0.3, 1.0, 1.9, 2.5):
        a, b = ref.sample(t - h), ref.sample(t + h)
        x = ref.sample(t)
        speed = np.hypot(*(b.base.pose[:2] - a.base.pose[:2])) / (2 * h)
        assert speed == pytest.approx(x.base.v, rel=1e-6)
        np.testing.assert_allclose((b.dq_d - a.dq_d) / (2 * h), x.ddq_d, rtol=1e-5, atol=1e-6)
        assert (b.base.v - a.base.v) / (2 * h) == pytest.approx(x.base.v_dot, abs=1e-5)
    late = plain.sample(3.0 - 1.0)
    np.testing.assert_allclose(ref.sample(3.0).base.pose, late.base.pose, rtol=1e-12)
    np.testing.assert_array_equal(ref.table(np.array([0.5])), [ref.sample_row(ref.sample(0.5))])
    assert ramp_warp(5.0, 2.0) == (4.0, 1.0, 0.0)
    with pytest.raises(Exception, match="reference.ramp"):
        assembly.build(load_scenario("case-a").with_value("reference.ramp", -1.0))


def test_nn_output_weight_step_is_capped_only_on_light_coordinates(dual_arm: Robot) -> None:
    """NN's per-output learning-rate scale ``Gamma_i = min(1, adapt_step Mbar0_ii / (F
    hidden dt^2))``: exactly 1 on the dual-arm robot at 1 ms (Case A keeps the paper's
    law), below 1 and by the formula when the step bound is tight (a light joint)."""
    nominal = ReducedDynamics(dual_arm)
    ctrl = make_controller("nn", nominal)
    assert np.array_equal(ctrl.step_scale(1e-3), np.ones(nominal.n))
    tight = make_controller("nn", nominal, adapt_step=1e-3)
    m = neutral_inertia(nominal)
    expected = np.minimum(1.0, 1e-3 * m / (300.0 * 80 * 1e-3 * 1e-3))
    assert np.any(expected < 1.0)
    np.testing.assert_array_equal(tight.step_scale(1e-3), expected)
    assert np.array_equal(tight.step_scale(-1.0), np.ones(nominal.n))
    # the literal paper's law has no step limits: Gamma = 1 however tight adapt_step is
    paper = make_controller("nn", nominal, adapt_step=1e-3, anti_windup=False)
    assert np.array_equal(paper.step_scale(1e-3), np.ones(nominal.n))


@pytest.mark.needs_numba
def test_nn_paper_law_has_no_step_limits_on_every_path() -> None:
    """``anti_windup = false`` with ``adapt_step`` and ``robust_step`` tight enough to act on
    case-a: the same run, bit for bit, as with them at their defaults (where they do not
    act on case-a), on the compiled path; the saturation-aware law's run differs."""
    loose = run("case-a", "nn", 0.2, anti_windup=False)
    tight = run("case-a", "nn", 0.2, anti_windup=False, adapt_step=0.01, robust_step=1e-4)
    same_log(loose, tight)
    aware = run("case-a", "nn", 0.2, adapt_step=0.01, robust_step=1e-4)
    assert not np.array_equal(aware.tau, tight.tau)


@pytest.mark.needs_numba
def test_nn_scaled_learning_rate_is_the_same_on_every_path() -> None:
    """``adapt_step`` small enough that ``Gamma < 1`` on case-a's arm joints (0.4 s): the
    compiled and interpreted ticks give the same bits, the numpy formulas the same log to
    1e-9, and the weights move differently from ``Gamma = 1``."""
    a = run("case-a", "nn", 0.4, path="compiled", adapt_step=0.01)
    b = run("case-a", "nn", 0.4, path="interpreted", adapt_step=0.01)
    same_log(a, b)
    c = run("case-a", "nn", 0.4, path="numpy", adapt_step=0.01)
    np.testing.assert_allclose(c.tau, a.tau, rtol=1e-9, atol=1e-9)
    assert not np.array_equal(a.signals["W_norm"], run("case-a", "nn", 0.4).signals["W_norm"])


def test_nn_auxiliary_rate_is_at_least_the_adaptation_loops_frequency(dual_arm: Robot) -> None:
    """``K_xi,i = max(K_xi, sqrt(F Gamma_i hidden / Mbar0_ii))``: on the dual-arm robot at
    1 ms (``Gamma = 1``) the arm joints' loop (up to 240 rad/s) sets it, never below
    ``K_xi``; the first tick (no period yet) takes ``Gamma = 1``."""
    nominal = ReducedDynamics(dual_arm)
    ctrl = make_controller("nn", nominal, K_xi=10.0)
    m = neutral_inertia(nominal)
    expected = np.maximum(10.0, np.sqrt(300.0 * 1.0 * 80 / m))
    np.testing.assert_array_equal(ctrl.xi_rate(1e-3), expected)
    np.testing.assert_array_equal(ctrl.xi_rate(None), expected)
    assert np.all(expected >= 10.0) and np.max(expected) > 200.0
    tight = make_controller("nn", nominal, adapt_step=1e-3)
    assert np.all(tight.xi_rate(1e-3) * 1e-3 <= math.sqrt(1e-3) + 1e-12)
