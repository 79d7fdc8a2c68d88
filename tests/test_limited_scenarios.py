"""The two limited built-in scenarios (case-a-limited, tiago-dual-realistic): every
controller's applied torque stays within the effort limits and obeys the velocity limit's
rule in the log, and the compiled and interpreted paths give the same runs bit for bit with
every actuator and sensor feature on (docs/model.md section 8)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from cases import every_controller, run_built

from mmctrl.controllers import CONTROLLERS
from mmctrl.kernels.family import numba_available
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.plants.actuators import joint_rates, wheel_rows
from mmctrl.plants.reduced import TruePlant
from mmctrl.studies import assembly
from mmctrl.studies.assembly import Built
from mmctrl.studies.experiment import run_controller
from mmctrl.studies.scenario import Scenario, load_scenario

#: short horizons [s]: the first instants, where the commands are largest
HORIZON = {"case-a-limited": 1.0, "tiago-dual-realistic": 0.5}


@functools.cache
def _scenario(name: str) -> Scenario:
    return every_controller(load_scenario(name).with_value("duration", HORIZON[name]))


@functools.cache
def _built(name: str) -> Built:
    return assembly.build(_scenario(name))


@functools.cache
def _limited_runs(name: str) -> dict[str, object]:
    """Every controller's run of ``name`` (a diverged one is kept: its log so far counts)."""
    return {c: run_controller(_scenario(name), c, built=_built(name)) for c in CONTROLLERS}


@pytest.mark.parametrize("scenario", sorted(HORIZON))
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_applied_torque_within_the_limits(scenario: str, name: str) -> None:
    result = _limited_runs(scenario)[name]
    log = result.log  # type: ignore[attr-defined]
    robot = _built(scenario).robot
    act = assembly.make_actuators(_scenario(scenario), robot)
    effort, velocity = act.effort, act.velocity
    assert np.isfinite(effort).all() and np.isfinite(velocity).all()  # every joint limited
    assert log.meta["effort_limits"] == effort.tolist()
    assert log.tau_cmd is not None and len(log) > 1
    applied = log.tau[:-1]  # the last row is never applied
    assert np.all(np.abs(applied) <= effort), name
    # the velocity limit: no torque pushes a joint at or beyond its limit further
    wheel, rates = wheel_rows(robot), np.empty(robot.n)
    for k in range(applied.shape[0]):
        joint_rates(log.eta[k], wheel, rates)
        pushing = ((rates >= velocity) & (applied[k] > 0)) | (
            (rates <= -velocity) & (applied[k] < 0)
        )
        assert not pushing.any(), (name, k, np.flatnonzero(pushing))


@pytest.mark.parametrize("scenario", sorted(HORIZON))
def test_the_limits_act_in_both_scenarios(scenario: str) -> None:
    """Not a vacuous bound: some controller commands beyond a limit and is cut to it."""
    runs = _limited_runs(scenario)
    cut = 0
    for result in runs.values():
        log = result.log  # type: ignore[attr-defined]
        limits = np.array(log.meta["effort_limits"])
        beyond = np.abs(log.tau_cmd[:-1]) > limits
        at = np.isclose(np.abs(log.tau[:-1]), limits, rtol=1e-12, atol=0.0)
        cut += int(np.count_nonzero(beyond & at))
    assert cut > 0


@pytest.mark.skipif(not numba_available(), reason="numba is not installed: no compiled path")
@pytest.mark.parametrize("name", ["hsmnn", "bsc"])
def test_every_feature_on_compiled_equals_interpreted(name: str) -> None:
    """case-a-limited (limits, lag, slew rate, latency) with noise, encoders and sensor
    latency too: the controllers' packed kernels and the models' kernels, compiled and run
    by CPython, give the same logs bit for bit."""
    sc = _scenario("case-a-limited").with_value("duration", 0.3)
    sc = sc.with_value(
        "plant.sensors",
        {
            "seed": 3,
            "noise": {"pose": [0.002, 0.002, 0.004], "arms": 0.0005, "eta": 0.01},
            "encoder_counts": {"wheels": 131072, "arms": 1048576},
            "latency": 2,
        },
    )
    built = _built("case-a-limited")
    robot = built.robot
    logs = {}
    for path in ("compiled", "interpreted"):
        nominal = ReducedDynamics(robot)
        ctrl = assembly.make_controller(sc, name, nominal)
        ctrl = type(ctrl)(nominal, ctrl.params, path=path)
        assert ctrl.path == path and ctrl.packed() is not None
        act, sen = assembly.make_actuators(sc, robot), assembly.make_sensors(sc, robot)
        assert not act.is_identity and not sen.is_identity and act.latency == 1
        plant = TruePlant(robot, built.events, path=path)
        logs[path] = run_built(sc, built, plant, ctrl, actuators=act, sensors=sen)
    a, b = logs["compiled"], logs["interpreted"]
    for field in ("coords", "eta", "tau", "tau_cmd"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    for key, value in a.signals.items():
        assert value.tobytes() == b.signals[key].tobytes(), key
    assert not np.array_equal(a.tau, a.tau_cmd)  # the models acted


@pytest.mark.parametrize("models", ["actuators", "sensors", "both"])
def test_fused_tick_equals_the_composed_one(models: str) -> None:
    """The simulator's fused tick (the sensors' kernel, the controller's packed tick and the
    actuators' kernel in one closure) gives the run of the composed ticks (the controller's
    ``compute``, wrapped by the sensors' and the actuators' steps) bit for bit, with the
    sensors' normals drawn across more than one block."""
    from mmctrl.plants.sensors import BLOCK

    sc = _scenario("case-a-limited").with_value("duration", (BLOCK + 44) * 1e-3)
    sc = sc.with_value(
        "plant.sensors",
        {"seed": 5, "noise": {"pose": [0.002, 0.002, 0.004], "eta": 0.01}, "latency": 1},
    )
    built = _built("case-a-limited")
    robot = built.robot
    logs = {}
    for fused in (True, False):
        ctrl = assembly.make_controller(sc, "hsmnn", ReducedDynamics(robot))
        assert ctrl.packed() is not None
        if not fused:
            ctrl.packed = lambda: None  # type: ignore[method-assign]
        act = assembly.make_actuators(sc, robot) if models != "sensors" else None
        sen = assembly.make_sensors(sc, robot) if models != "actuators" else None
        plant = TruePlant(robot, built.events)
        logs[fused] = run_built(sc, built, plant, ctrl, actuators=act, sensors=sen)
    a, b = logs[True], logs[False]
    assert len(a) == BLOCK + 45 and a.status == "ok"
    fields = ("coords", "eta", "tau") + (("tau_cmd",) if models != "sensors" else ())
    for field in fields:
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    for key, value in a.signals.items():
        assert value.tobytes() == b.signals[key].tobytes(), key
    if models != "sensors":
        assert not np.array_equal(a.tau, a.tau_cmd)  # the actuators acted
