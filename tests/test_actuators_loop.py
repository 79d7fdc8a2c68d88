"""Actuators and sensors in the simulation loop (docs/model.md section 8): the applied
torque within the effort limits for every controller, an identity model bit-identical to
none, actuator latency as a shift of the command, sensor noise reproducible by seed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import edit_urdf
from lxml import etree

from mmctrl.controllers import CONTROLLERS
from mmctrl.model.robot import BUNDLED_ROBOTS, bundled_urdf
from mmctrl.sim.metrics import RANGE_METRICS, metrics
from mmctrl.sim.simulate import OpenLoop, simulate
from mmctrl.studies import assembly
from mmctrl.studies.experiment import run_controller, summary
from mmctrl.studies.scenario import Scenario, load_scenario

DURATION = 0.2
WHEEL_LIMIT = 20.0  # [N m] far below what the controllers command at the start of case-a


def _case_a(**values: object) -> Scenario:
    scenario = load_scenario("case-a").with_value("duration", DURATION)
    for name in CONTROLLERS:
        if name not in scenario.controller_names:
            scenario = scenario.with_value(f"controllers.{name}", {})
    for key, value in values.items():
        scenario = scenario.with_value(key.replace("__", "."), value)
    return scenario


@pytest.fixture(scope="module")
def low_wheels(tmp_path_factory: pytest.TempPathFactory) -> Path:
    def edit(root: etree._Element) -> None:
        for joint in root.iter("joint"):
            if joint.get("name", "").startswith("wheel_"):
                etree.SubElement(joint, "limit", effort=str(WHEEL_LIMIT), velocity="100")

    folder = tmp_path_factory.mktemp("low-wheels")
    return edit_urdf(bundled_urdf("dual-arm"), folder / "low-wheels.urdf", edit)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_applied_torque_within_the_effort_limits(name: str, low_wheels: Path) -> None:
    scenario = _case_a(robot__urdf=str(low_wheels), plant__actuators__limits="urdf").with_value(
        "robot.arms", {arm: list(joints) for arm, joints in BUNDLED_ROBOTS["dual-arm"][1].items()}
    )
    result = run_controller(scenario, name)
    log = result.log
    assert log.tau_cmd is not None and log.tau_cmd.shape == log.tau.shape
    limits = log.meta["effort_limits"]
    assert limits[:2] == [WHEEL_LIMIT, WHEEL_LIMIT]
    for i, limit in enumerate(limits):
        if limit is not None:
            assert np.all(np.abs(log.tau[:, i]) <= limit), (name, i)
    m = result.metrics
    assert m["peak_tau"] <= max(x for x in limits if x is not None)
    if name in ("nn", "smnn", "hsmnn", "qp"):  # saturation-aware, or the limits in the law (qp)
        assert np.abs(log.tau_cmd[:-1, :2]).max() == WHEEL_LIMIT  # the limit acted
        assert m["peak_tau_cmd"] <= max(x for x in limits if x is not None)
    else:
        assert np.abs(log.tau_cmd[:-1, :2]).max() > WHEEL_LIMIT  # the limit acted
        assert m["peak_tau_cmd"] > WHEEL_LIMIT
    wheel = log.meta["tau_names"][0]
    assert 0.0 < m["saturation"][wheel] <= 1.0
    assert m["saturation"][log.meta["tau_names"][2]] is not None
    row = summary(scenario, {name: result})["controllers"][name]
    assert row["saturation"] == m["saturation"] and row["peak_tau"] == m["peak_tau"]


def _bare_run(scenario: Scenario, name: str):  # type: ignore[no-untyped-def]
    """``run_controller`` without actuators or sensors in the loop (the loop before them)."""
    from cases import case_a

    from mmctrl.studies.experiment import RunResult

    bare = case_a(scenario.duration)
    log = bare.run(assembly.make_controller(scenario, name, bare.nominal))
    return RunResult(name, log, metrics(log))


@pytest.mark.parametrize("name", ["hsmnn", "ctc"])
def test_limits_none_is_bit_identical_to_no_plant_table(name: str) -> None:
    plain = _bare_run(_case_a(), name)
    none = run_controller(_case_a(), name)  # case-a says limits = "none"
    sensed = run_controller(_case_a(plant__sensors__seed=3), name)  # no noise: identity
    assert _case_a().table["plant"] == {"joint_ranges": "none", "actuators": {"limits": "none"}}
    for other in (none, sensed):
        assert other.log.tau_cmd is None
        for field in ("coords", "eta", "tau"):
            assert getattr(plain.log, field).tobytes() == getattr(other.log, field).tobytes()
        for key, value in plain.log.signals.items():
            assert value.tobytes() == other.log.signals[key].tobytes()
        # the bare loop's log carries no joint ranges, so its range metrics are None
        ranged = {k: v for k, v in other.metrics.items() if k not in RANGE_METRICS}
        assert ranged == {k: v for k, v in plain.metrics.items() if k not in RANGE_METRICS}
        assert other.metrics["range_violation"] == 0.0 and plain.metrics["range_joint"] is None
    assert plain.metrics["saturation"] == dict.fromkeys(plain.log.meta["tau_names"])
    assert plain.metrics["peak_tau_cmd"] == plain.metrics["peak_tau"]


@pytest.mark.parametrize("path", ["compiled", "interpreted", "numpy"])
@pytest.mark.parametrize("k", [1, 3])
def test_latency_shifts_the_command(k: int, path: str, dual_arm) -> None:  # type: ignore[no-untyped-def]
    from mmctrl.model.dynamics import ReducedDynamics
    from mmctrl.plants.actuators import Actuators
    from mmctrl.plants.reduced import TruePlant

    if path == "compiled":
        pytest.importorskip("numba")
    built = assembly.build(load_scenario("case-a"))
    rng = np.random.default_rng(k)
    taus = rng.normal(0.0, 5.0, (60, dual_arm.n))

    class Varying(OpenLoop):
        def reset(self) -> None:
            self.k = 0

        def compute(self, t, state, ref):  # type: ignore[no-untyped-def]
            out = super().compute(t, state, ref)
            out = type(out)(taus[self.k])
            self.k += 1
            return out

        def packed(self):  # type: ignore[no-untyped-def]
            return None

    plant = TruePlant(dual_arm, (), path=path)
    act = Actuators.for_robot(dual_arm, 0.001, limits="none", latency=k)
    log = simulate(
        plant,
        Varying(ReducedDynamics(dual_arm)),
        built.reference,
        built.coords0,
        duration=0.059,
        actuators=act,
    )
    assert log.tau_cmd is not None
    assert np.array_equal(log.tau_cmd, taus)
    assert np.array_equal(log.tau[k:], taus[:-k])
    assert np.all(log.tau[:k] == 0.0)


def test_sensor_noise_is_reproducible_by_seed() -> None:
    def run(seed: int) -> np.ndarray:
        scenario = _case_a(plant__sensors__seed=seed, plant__sensors__noise__eta=0.05)
        result = run_controller(scenario, "hsmnn")
        assert result.status == "ok"
        return np.concatenate([result.log.coords.ravel(), result.log.tau.ravel()])

    a, b, c = run(4), run(4), run(5)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)


def test_metrics_stay_on_the_true_state() -> None:
    noisy = run_controller(_case_a(plant__sensors__noise__pose=[0.5, 0.5, 0.1]), "hsmnn")
    log = noisy.log
    # the log holds the true state: its coordinates are smooth (noise of 0.5 m would not be)
    assert np.abs(np.diff(log.coords[:, 0])).max() < 0.05
    assert metrics(log)["sse_position"] == noisy.metrics["sse_position"]


def test_tau_cmd_is_saved_and_loaded(tmp_path: Path) -> None:
    from mmctrl.signals.log import SimulationLog

    result = run_controller(_case_a(plant__actuators__latency=2), "bsc")
    assert result.log.tau_cmd is not None
    back = SimulationLog.load(result.log.save(tmp_path / "run.npz"))
    assert back.tau_cmd is not None and np.array_equal(back.tau_cmd, result.log.tau_cmd)
    assert "tau_cmd.wheel_right_joint" in back.columns()
    plain = run_controller(_case_a(), "bsc").log
    assert SimulationLog.load(plain.save(tmp_path / "plain.npz")).tau_cmd is None


def test_the_models_give_the_same_numbers_on_every_path(dual_arm) -> None:  # type: ignore[no-untyped-def]
    from mmctrl.kernels.family import numba_available
    from mmctrl.model.dynamics import ReducedDynamics
    from mmctrl.plants.actuators import Actuators
    from mmctrl.plants.reduced import TruePlant
    from mmctrl.plants.sensors import Sensors

    built = assembly.build(load_scenario("case-a"))
    seen: dict[str, list[np.ndarray]] = {}

    class Watching(OpenLoop):
        def compute(self, t, state, ref):  # type: ignore[no-untyped-def]
            seen[self.path].append(np.concatenate([state.coords, state.q, state.eta]))
            return type(super().compute(t, state, ref))(np.sin(40.0 * t + np.arange(6)) * 80.0)

        def packed(self):  # type: ignore[no-untyped-def]
            return None

    logs = {}
    paths = ["interpreted", "numpy"] + (["compiled"] if numba_available() else [])
    for path in paths:
        seen[path] = []
        controller = Watching(ReducedDynamics(dual_arm))
        controller.path = path
        act = Actuators.for_robot(
            dual_arm, 0.001, effort={"wheel_*": 30.0}, lag=0.004, rate=2e4, latency=2
        )
        sens = Sensors.for_robot(
            dual_arm, 0.001, noise_pose=[0.01, 0.01, 0.001], noise_eta=0.02,
            counts_wheels=4096, counts_arms=8192, latency=1, seed=9,
        )  # fmt: skip
        plant = TruePlant(dual_arm, built.events, path=path)
        logs[path] = simulate(
            plant, controller, built.reference, built.coords0, duration=0.1,
            actuators=act, sensors=sens,
        )  # fmt: skip
        assert np.all(np.abs(logs[path].tau[:, :2]) <= 30.0)
    if "compiled" in logs:
        a, b = logs["compiled"], logs["interpreted"]
        for field in ("coords", "eta", "tau", "tau_cmd"):
            assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
        assert np.array(seen["compiled"]).tobytes() == np.array(seen["interpreted"]).tobytes()
    np.testing.assert_allclose(logs["numpy"].tau, logs["interpreted"].tau, rtol=1e-6, atol=1e-6)
