"""The true plant's event schedule and the simulator's physics."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mmctrl.controllers.base import Controller, ControlOutput, Measurement, PackedTick
from mmctrl.errors import DimensionError, ParameterError, SimulationDiverged
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.plants.reduced import TruePlant, UncertaintyEvent
from mmctrl.signals.reference import ArmSinusoids, Circle, Reference, ReferenceSample
from mmctrl.sim.simulate import OpenLoop, simulate


def _still(robot: Robot) -> Reference:
    return Reference(Circle((0.0, 0.0), 1.0, 1.0), ArmSinusoids.zeros(len(robot.arm_joints)))


def test_passive_motion_conserves_energy_and_respects_constraints(dual_arm: Robot) -> None:
    """Frictionless, unforced, 10 s at 1 ms with RK4: energy drift < 1e-6 (relative)
    without joint stops; with them (the default, damped one-sided springs) the arms reach
    their stops and the energy never rises above its start (passivity)."""
    plant = TruePlant(dual_arm, joint_ranges="none")
    coords0 = dual_arm.coordinates(
        (0.3, -0.2, 0.2), {"right_arm_joint1": 0.5, "left_arm_joint2": -0.3}
    )
    eta0 = np.array([1.0, 0.8, 1.0, -2.0, 0.5, 1.5])
    log = simulate(
        plant, OpenLoop(ReducedDynamics(dual_arm)), _still(dual_arm), coords0, eta0, duration=10.0
    )
    energy = np.array([plant.energy(c, e) for c, e in zip(log.coords[::50], log.eta[::50])])
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-6, drift
    stopped = TruePlant(dual_arm)
    assert stopped.stops  # the dual-arm robot's joints have URDF ranges
    held = simulate(
        stopped, OpenLoop(ReducedDynamics(dual_arm)), _still(dual_arm), coords0, eta0, duration=10.0
    )
    held_energy = np.array([stopped.energy(c, e) for c, e in zip(held.coords, held.eta)])
    assert held_energy.max() <= energy[0] * (1 + 1e-6), held_energy.max() / energy[0]
    assert held_energy[-1] < energy[0] * (1 - 1e-3)  # the stops' damping took some
    # no side slip: P0 moves along its heading (finite differences of the logged poses)
    xy, th = log.coords[:, :2], log.coords[:, 2]
    step = np.diff(xy, axis=0)
    mid = 0.5 * (th[1:] + th[:-1])
    lateral = -np.sin(mid) * step[:, 0] + np.cos(mid) * step[:, 1]
    assert np.max(np.abs(lateral)) < 1e-8
    # rolling: wheel angles agree with the travelled heading and arc length
    r, b = dual_arm.radius, dual_arm.half_track
    right = log.coords[:, dual_arm.right_wheel.v_index] * dual_arm.right_wheel.axis_sign
    left = log.coords[:, dual_arm.left_wheel.v_index] * dual_arm.left_wheel.axis_sign
    assert np.allclose(r * (right - left) / (2 * b), th - th[0], atol=1e-9)
    arc = np.concatenate(
        [
            [0.0],
            np.cumsum(
                np.hypot(step[:, 0], step[:, 1])
                * np.sign(np.cos(mid) * step[:, 0] + np.sin(mid) * step[:, 1])
            ),
        ]
    )
    assert np.allclose(r * (right + left) / 2 - r * (right[0] + left[0]) / 2, arc, atol=1e-4)


def test_configurations_keep_unit_cos_sin_pairs(dual_arm: Robot) -> None:
    coords = dual_arm.coordinates((1.0, 2.0, 123.4))
    coords[dual_arm.right_wheel.v_index] = 1e4
    q = dual_arm.configuration(coords)
    assert np.isclose(np.hypot(q[2], q[3]), 1.0, atol=1e-15)
    assert np.allclose(pin.normalize(dual_arm.model, q), q, atol=1e-15)


def test_event_changes_the_plant_exactly_and_leaves_the_nominal_model(dual_arm: Robot) -> None:
    nominal = ReducedDynamics(dual_arm)
    before = [dual_arm.model.inertias[j].copy() for j in range(dual_arm.model.njoints)]
    event = UncertaintyEvent(
        time=0.5,
        link_mass={"base_link": 50.0, "right_arm_link2": 20.0},
        link_inertia={"base_link": 15.0, "right_arm_link2": 10.0},
        friction=[4.0] * 6,
        disturbance=[-5, 10, 10, 10, 10, 10],
    )
    plant = TruePlant(dual_arm, [event])
    q = dual_arm.configuration(dual_arm.coordinates((0, 0, 0)))
    assert np.allclose(plant.dynamics.mass(q), nominal.mass(q))
    assert plant.advance_to(0.4) == []
    assert plant.advance_to(0.5) == [event]
    delta = plant.dynamics.mass(q) - nominal.mass(q)
    # base: +50 kg at C (x = 0.3 m ahead of P0): +50 on v, +15 + 50 * 0.3^2 on omega;
    # link 2 of the right arm (mass centre at x = 0.3 + 0.5 + 0.25 = 1.05, y = -0.5)
    dm, x2, y2 = 20.0, 1.05, -0.5
    assert delta[0, 0] == pytest.approx(50.0 + dm)
    assert delta[1, 1] == pytest.approx(15.0 + 50.0 * 0.09 + 10.0 + dm * (x2**2 + y2**2))
    i_r2 = dual_arm.eta_names.index("right_arm_joint2")
    assert delta[i_r2, i_r2] == pytest.approx(10.0 + dm * 0.25**2)
    left = [dual_arm.eta_names.index(n) for n in ("left_arm_joint1", "left_arm_joint2")]
    assert np.allclose(delta[np.ix_(left, left)], 0.0)
    assert np.allclose(plant.friction, 4.0) and plant.disturbance[0] == -5.0
    # the nominal model is untouched
    for j, inertia in enumerate(before):
        assert np.allclose(
            dual_arm.model.inertias[j].toDynamicParameters(), inertia.toDynamicParameters()
        )
    plant.reset()
    assert np.allclose(plant.dynamics.mass(q), nominal.mass(q))


def test_friction_and_disturbance_enter_in_reduced_coordinates(base_only: Robot) -> None:
    plant = TruePlant(base_only, [UncertaintyEvent(0.0, friction=[10, 20], disturbance=[-25, 50])])
    plant.advance_to(0.0)
    q = base_only.configuration(base_only.neutral_coordinates())
    eta = np.array([0.5, 0.2])
    acc = plant.acceleration(q, eta, np.zeros(2))
    assert np.allclose(acc, [(-10 * 0.5 + 25) / 10, (-20 * 0.2 - 50) / 5])


def test_bad_events_are_clear_errors(dual_arm: Robot) -> None:
    with pytest.raises(ParameterError, match="no_such_link.*links: base_link"):
        TruePlant(dual_arm, [UncertaintyEvent(1.0, link_mass={"no_such_link": 1.0})])
    with pytest.raises(DimensionError, match="friction has 2 entries.*reduced dimension.*6"):
        TruePlant(dual_arm, [UncertaintyEvent(1.0, friction=[1, 2])])
    with pytest.raises(ParameterError, match="time"):
        UncertaintyEvent(-1.0)
    with pytest.raises(ParameterError, match="finite"):
        UncertaintyEvent(1.0, link_mass={"base_link": float("nan")})


def test_divergence_stops_with_the_log_so_far(base_only: Robot) -> None:
    plant = TruePlant(base_only)
    huge = OpenLoop(ReducedDynamics(base_only), tau=np.array([1e4, 1e4]))
    with pytest.raises(SimulationDiverged, match="diverged at t") as info:
        simulate(plant, huge, _still(base_only), base_only.neutral_coordinates(), duration=5.0)
    log = info.value.log
    assert log.status == "diverged" and 1 < len(log) < 5001
    assert np.all(np.isfinite(log.eta)) and np.all(np.isfinite(log.coords))


def test_simulation_input_errors(base_only: Robot) -> None:
    plant = TruePlant(base_only)
    ctrl = OpenLoop(ReducedDynamics(base_only))
    with pytest.raises(DimensionError, match="initial coordinates have 3 entries"):
        simulate(plant, ctrl, _still(base_only), np.zeros(3), duration=1.0)
    with pytest.raises(ParameterError, match="dt must be"):
        simulate(plant, ctrl, _still(base_only), base_only.neutral_coordinates(), duration=1, dt=0)


def test_log_round_trip(base_only: Robot, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from mmctrl.signals.log import SimulationLog

    plant = TruePlant(base_only)
    log = simulate(
        plant,
        OpenLoop(ReducedDynamics(base_only), tau=np.array([1.0, 0.5])),
        _still(base_only),
        base_only.neutral_coordinates(),
        duration=0.1,
    )
    back = SimulationLog.load(log.save(tmp_path / "log.npz"))
    assert np.array_equal(back.coords, log.coords) and back.meta == log.meta
    csv = log.to_csv(tmp_path / "log.csv").read_text().splitlines()
    assert csv[0].startswith("t,q.x,q.y,q.theta") and len(csv) == len(log) + 1


class _Damper(Controller):
    """A user controller with a packed tick: tau = -k eta, logs the speed (an extension point)."""

    name = "damper"

    def __init__(self, nominal: ReducedDynamics, packed_ok: bool = True, slot: int = 2) -> None:
        super().__init__(nominal)
        self.packed_ok, self.slot = packed_ok, slot

    def reset(self) -> None:
        pass

    def compute(self, t: float, state: Measurement, ref: ReferenceSample) -> ControlOutput:
        tau = -3.0 * np.asarray(state.eta)
        return ControlOutput(tau, {"speed": float(abs(state.eta[0])), "e_x": ref.base.pose[:1]})

    def packed(self) -> PackedTick | None:
        if not self.packed_ok:
            return None
        n = self.robot.n

        def tick(t: float, coords: Any, eta: Any, q: Any, ref: Any, out: Any) -> None:
            out[:n] = -3.0 * eta
            out[n] = abs(eta[0])
            out[n + 1] = ref[0]

        return PackedTick(
            tick, n + 2, (("speed", n, n + 1, True), ("e_x", n + 1, n + self.slot, False))
        )


def test_a_user_controller_with_a_packed_tick(base_only: Robot) -> None:
    """``packed()`` is a public extension point: its loop logs what the ``compute`` loop logs,
    and a layout that does not fit its output is a clear error."""
    coords, eta0 = base_only.neutral_coordinates(), np.array([1.0, 0.5])
    logs = [
        simulate(
            TruePlant(base_only),
            _Damper(ReducedDynamics(base_only), ok),
            _still(base_only),
            coords,
            eta0,
            duration=0.3,
        )
        for ok in (True, False)
    ]
    for field in ("coords", "eta", "tau"):
        np.testing.assert_array_equal(getattr(logs[0], field), getattr(logs[1], field))
    assert list(logs[0].signals) == list(logs[1].signals) == ["speed", "e_x"]
    for key in ("speed", "e_x"):
        np.testing.assert_array_equal(logs[0].signals[key], logs[1].signals[key])
    bad = _Damper(ReducedDynamics(base_only), slot=5)
    with pytest.raises(
        DimensionError, match="damper: packed signal 'e_x' at \\[3, 7\\) does not fit"
    ):
        simulate(TruePlant(base_only), bad, _still(base_only), coords, eta0, duration=0.1)


@pytest.mark.parametrize(
    "tau, ok",
    [
        ([1.0, -2.0], True),
        ([2.5, 0.0], True),  # at the bound
        ([2.6, 0.0], False),
        ([np.nan, 0.0], False),
        ([0.0, -np.inf], False),
    ],
)
def test_the_python_recorder_logs_the_row_and_refuses_a_bad_torque(
    tau: list[float], ok: bool
) -> None:
    """``python_recorder`` (the MuJoCo plant's and the numpy path's): row ``k`` written, and
    a torque that is not finite or beyond the bound refused (with an infinite bound too)."""
    from types import SimpleNamespace

    from mmctrl.plants.reduced import python_recorder

    log = SimpleNamespace(coords=np.zeros((3, 2)), eta=np.zeros((3, 2)), tau=np.zeros((3, 2)))
    coords, eta = np.array([1.0, 2.0]), np.array([3.0, 4.0])
    assert python_recorder(log, coords, eta, 2.5)(1, np.array(tau)) is ok  # type: ignore[arg-type]
    assert np.array_equal(log.coords[1], coords) and np.array_equal(log.eta[1], eta)
    assert np.array_equal(log.tau[1], tau, equal_nan=True) and not log.tau[0].any()
    unbounded = python_recorder(log, coords, eta, np.inf)(2, np.array(tau))  # type: ignore[arg-type]
    assert unbounded is bool(np.all(np.isfinite(tau)))
