"""The measurement model (mmctrl.plants.sensors): seeded noise, encoder quantisation and the
velocities differenced from it, latency, and the kernel compiled against interpreted bit
for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mmctrl.errors import ParameterError
from mmctrl.plants.sensors import BLOCK, Sensors, quantise

DT = 0.001


def _sensors(robot, **kwargs) -> Sensors:
    return Sensors.for_robot(robot, DT, **kwargs)


def _trajectory(robot, ticks: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Constant rates: coords_j = c0 + qdot (j dt), eta constant (the rates' eta)."""
    from mmctrl.model.dynamics import selection_matrix

    rng = np.random.default_rng(seed)
    eta = rng.normal(0.0, 1.0, robot.n)
    qdot = selection_matrix(robot) @ eta
    c0 = rng.uniform(-1.0, 1.0, robot.nv)
    coords = c0 + np.arange(ticks)[:, None] * DT * qdot
    return coords, np.tile(eta, (ticks, 1))


def _readings(s: Sensors, coords: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out = [s.measure(c, e) for c, e in zip(coords, eta)]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def test_nothing_configured_reads_the_true_state(dual_arm) -> None:
    s = _sensors(dual_arm)
    assert s.is_identity
    coords, eta = _trajectory(dual_arm, 20)
    c, e = _readings(s, coords, eta)
    assert np.array_equal(c, coords) and np.array_equal(e, eta)


NOISE = {"noise_pose": [0.001, 0.001, 0.002], "noise_arms": 0.0005, "noise_eta": 0.01}


def test_noise_seed_twice_identical_next_seed_differs(dual_arm) -> None:
    coords, eta = _trajectory(dual_arm, 2 * BLOCK + 7)
    runs = [_readings(_sensors(dual_arm, seed=s, **NOISE), coords, eta) for s in (3, 3, 4)]
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert not np.any(runs[0][0][:, :3] == runs[2][0][:, :3])
    assert not np.any(runs[0][1] == runs[2][1])
    s = _sensors(dual_arm, seed=3, **NOISE)
    s.measure(coords[0], eta[0])
    s.reset()  # a reset starts the same stream again
    c, e = _readings(s, coords, eta)
    assert np.array_equal(c, runs[0][0]) and np.array_equal(e, runs[0][1])


def test_noise_has_the_standard_deviations_and_the_stream_of_single_draws(dual_arm) -> None:
    ticks = 4 * BLOCK
    coords, eta = _trajectory(dual_arm, ticks)
    s = _sensors(dual_arm, seed=9, **NOISE)
    c, e = _readings(s, coords, eta)
    rng = np.random.default_rng(9)
    z = np.array([rng.standard_normal(3 + 4 + 6) for _ in range(ticks)])  # one tick at a time
    sigma = np.array([0.001, 0.001, 0.002] + [0.0005] * 4 + [0.01] * 6)
    arms = dual_arm.arm_coordinate_indices()
    assert np.max(np.abs(c[:, :3] - (coords[:, :3] + sigma[:3] * z[:, :3]))) < 1e-15
    assert np.max(np.abs(c[:, arms] - (coords[:, arms] + sigma[3:7] * z[:, 3:7]))) < 1e-15
    assert np.max(np.abs(e - (eta + sigma[7:] * z[:, 7:]))) < 1e-15
    wheels = [dual_arm.right_wheel.v_index, dual_arm.left_wheel.v_index]
    assert np.array_equal(c[:, wheels], coords[:, wheels])  # no noise on the wheels
    assert np.std(c[:, 2] - coords[:, 2]) == pytest.approx(0.002, rel=0.1)


def test_quantised_angles_are_multiples_of_the_count_step(dual_arm) -> None:
    counts = {"wheels": 4096, "arms": 65536}
    s = _sensors(dual_arm, counts_wheels=counts["wheels"], counts_arms=counts["arms"])
    coords, eta = _trajectory(dual_arm, 300, seed=1)
    c, _ = _readings(s, coords, eta)
    groups = {
        "wheels": [dual_arm.right_wheel.v_index, dual_arm.left_wheel.v_index],
        "arms": list(dual_arm.arm_coordinate_indices()),
    }
    for group, idx in groups.items():
        delta = 2.0 * math.pi / counts[group]
        k = c[:, idx] / delta
        assert np.max(np.abs(k - np.round(k))) < 1e-9
        assert np.max(np.abs(c[:, idx] - coords[:, idx])) <= delta / 2 * (1 + 1e-12)
    assert np.array_equal(c[:, :3], coords[:, :3])  # the pose has no encoder
    assert quantise(math.nan, 0.1) != quantise(math.nan, 0.1)  # NaN passes
    assert quantise(math.inf, 0.1) == math.inf and quantise(0.123, 0.0) == 0.123


def test_encoder_eta_within_the_quantisation_bound(dual_arm) -> None:
    nw, na = 4096, 65536
    s = _sensors(dual_arm, counts_wheels=nw, counts_arms=na)
    coords, eta = _trajectory(dual_arm, 400, seed=2)
    _, e = _readings(s, coords, eta)
    assert np.all(e[0] == 0.0)  # no predecessor: rates 0
    r, b = dual_arm.radius, dual_arm.half_track
    dw, da = 2 * math.pi / nw, 2 * math.pi / na
    bound = np.array([r * dw / DT, r * dw / (b * DT)] + [da / DT] * 4) * (1 + 1e-9)
    err = np.abs(e[1:] - eta[1:])
    assert np.all(err <= bound), (err.max(axis=0), bound)
    assert np.all(err.max(axis=0) > 0.05 * bound)  # the bound is not vacuous
    # only the wheels: the arm rates stay true
    s = _sensors(dual_arm, counts_wheels=nw)
    _, e = _readings(s, coords, eta)
    assert np.array_equal(e[:, 2:], eta[:, 2:])


@pytest.mark.parametrize("k", [0, 1, 4])
def test_latency_gives_the_reading_of_k_ticks_before(dual_arm, k: int) -> None:
    coords, eta = _trajectory(dual_arm, 30, seed=3)
    c0, e0 = _readings(_sensors(dual_arm, seed=1, **NOISE), coords, eta)
    c, e = _readings(_sensors(dual_arm, seed=1, latency=k, **NOISE), coords, eta)
    assert np.array_equal(c[k:], c0[: 30 - k]) and np.array_equal(e[k:], e0[: 30 - k])
    assert np.all(c[:k] == c0[0]) and np.all(e[:k] == e0[0])  # the first reading until then


def test_bad_parameters_are_refused(dual_arm) -> None:
    for kwargs in (
        {"noise_pose": [0.1, 0.1]},
        {"noise_arms": -1.0},
        {"noise_eta": math.inf},
        {"counts_wheels": 0},
        {"counts_arms": 10.5},
        {"latency": -2},
        {"seed": -1},
    ):
        with pytest.raises(ParameterError):
            _sensors(dual_arm, **kwargs)
    with pytest.raises(ParameterError, match="coords of size"):
        _sensors(dual_arm).measure(np.zeros(3), np.zeros(6))


def test_compiled_kernel_is_bit_identical_to_interpreted(dual_arm) -> None:
    pytest.importorskip("numba")
    from mmctrl.kernels.family import Family
    from mmctrl.plants import sensors

    fast = Family((sensors,), sensors.KERNELS, ()).compiled()
    kwargs = dict(NOISE, counts_wheels=1000, counts_arms=4096, latency=3, seed=5)
    a, b = _sensors(dual_arm, **kwargs), _sensors(dual_arm, **kwargs)
    rng = np.random.default_rng(6)
    coords, eta = rng.normal(0.0, 3.0, (500, dual_arm.nv)), rng.normal(0.0, 2.0, (500, 6))
    wheels = [dual_arm.right_wheel.v_index, dual_arm.left_wheel.v_index]
    for c, e in zip(coords, eta):
        c1, e1 = a.measure(c, e)
        c2, e2 = np.empty(dual_arm.nv), np.empty(6)
        fast.sensor_step(c, e, c[wheels], b.normals(), *b.kernel_args(), c2, e2)
        assert c1.tobytes() == c2.tobytes() and e1.tobytes() == e2.tobytes()
