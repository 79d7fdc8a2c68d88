"""The kinematic (velocity-level) laws: errors, analytic derivatives, Lyapunov functions.

The closed-loop checks integrate the kinematics alone (perfect velocity tracking,
``eta_v = V_c``) for 50 seeded random initial errors at once, with fixed-step RK4 on
the poses of robot and reference cart; the error is recomputed from the poses with
:func:`tracking_error` at every step, as a controller does.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mmctrl.controllers.kinematic import (
    KanayamaGains,
    KinematicLaw,
    TsaiGains,
    arm_law,
    error_rate,
    kanayama_coupling,
    kanayama_law,
    kanayama_lyapunov,
    tracking_error,
    tsai_coupling,
    tsai_law,
    tsai_lyapunov,
    tsai_phi,
    wrap_angle,
)
from mmctrl.errors import DimensionError, ParameterError
from mmctrl.signals.reference import BaseSample

N_SAMPLES = 50
H = 5e-3  # [s] RK4 step of the kinematic closed loops
T_END = 6.0  # [s]


def reference_velocity(t: float) -> BaseSample:
    """A time-varying reference cart speed (v_r > 0) and turn rate, with derivatives."""
    v = 1.0 + 0.5 * math.sin(0.7 * t)
    w = 0.6 * math.cos(0.5 * t)
    return BaseSample(np.zeros(3), v, w, 0.35 * math.cos(0.7 * t), -0.3 * math.sin(0.5 * t))


def poses_from_errors(e: np.ndarray, ref_pose: np.ndarray) -> np.ndarray:
    """Robot poses whose error with respect to ``ref_pose`` is ``e`` (inverse of eq. 8)."""
    th = ref_pose[..., 2] - e[..., 2]
    c, s = np.cos(th), np.sin(th)
    x = ref_pose[..., 0] - (c * e[..., 0] - s * e[..., 1])
    y = ref_pose[..., 1] - (s * e[..., 0] + c * e[..., 1])
    return np.stack([x, y, th], axis=-1)


def unicycle(pose: np.ndarray, v: np.ndarray | float, w: np.ndarray | float) -> np.ndarray:
    return np.stack(np.broadcast_arrays(v * np.cos(pose[..., 2]), v * np.sin(pose[..., 2]), w), -1)


def closed_loop_lyapunov(law, lyapunov, gains, e0: np.ndarray) -> np.ndarray:
    """V along the kinematic closed loop from the errors ``e0`` (rows), one row per step."""
    rng = np.random.default_rng(7)
    ref = rng.uniform(-3, 3, size=(e0.shape[0], 3))
    state = np.concatenate([poses_from_errors(e0, ref), ref], axis=-1)

    def f(t: float, z: np.ndarray) -> np.ndarray:
        r = reference_velocity(t)
        e = tracking_error(z[:, :3], z[:, 3:])
        cmd, _ = law(e, np.zeros((z.shape[0], 2)), r, gains)
        return np.concatenate(
            [unicycle(z[:, :3], cmd[:, 0], cmd[:, 1]), unicycle(z[:, 3:], r.v, r.omega)], -1
        )

    values = [lyapunov(tracking_error(state[:, :3], state[:, 3:]), gains)]
    t = 0.0
    for _ in range(int(round(T_END / H))):
        k1 = f(t, state)
        k2 = f(t + H / 2, state + H / 2 * k1)
        k3 = f(t + H / 2, state + H / 2 * k2)
        k4 = f(t + H, state + H * k3)
        state = state + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += H
        values.append(lyapunov(tracking_error(state[:, :3], state[:, 3:]), gains))
    return np.array(values)


def test_kanayama_lyapunov_non_increasing_from_random_errors() -> None:
    rng = np.random.default_rng(2024)
    e0 = np.column_stack(
        [
            rng.uniform(-3, 3, N_SAMPLES),
            rng.uniform(-3, 3, N_SAMPLES),
            rng.uniform(-3, 3, N_SAMPLES),
        ]
    )
    V = closed_loop_lyapunov(kanayama_law, kanayama_lyapunov, KanayamaGains(), e0)
    assert np.max(np.diff(V, axis=0)) <= 1e-9
    assert np.all(V[-1] < 1e-3 * V[0])  # and it does converge


@pytest.mark.parametrize(
    "gains", [TsaiGains(), TsaiGains(alpha=0.0), TsaiGains(k1=1, k2=2, delta=5, alpha=0.2)]
)
def test_tsai_lyapunov_non_increasing_from_random_errors(gains: TsaiGains) -> None:
    """Eq. (9) corrected; samples respect the alpha bound and keep |e3| < pi (no wrap)."""
    rng = np.random.default_rng(99)
    rows: list[np.ndarray] = []
    while len(rows) < N_SAMPLES:
        e = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1.5, 1.5)])
        bound = math.sqrt(2 * float(tsai_lyapunov(e, gains)))  # |e1|, |e2| <= bound for all t
        if gains.alpha * bound < 0.9 and math.sqrt(gains.delta) * bound + gains.alpha * bound < 3.0:
            rows.append(e)
    V = closed_loop_lyapunov(tsai_law, tsai_lyapunov, gains, np.array(rows))
    assert np.max(np.diff(V, axis=0)) <= 1e-9
    assert np.all(V[-1] < 1e-2 * V[0])


@pytest.mark.parametrize(
    ("law", "gains"),
    [(kanayama_law, KanayamaGains()), (tsai_law, TsaiGains()), (tsai_law, TsaiGains(alpha=0.3))],
)
def test_command_derivative_is_the_time_derivative(law, gains) -> None:
    """cmd_dot equals a central difference along e_dot (measured eta_v) and the reference."""
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(20):
        e = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-2, 2)])
        eta_v = rng.uniform(-1, 1, 2)
        r = BaseSample(np.zeros(3), 0.8, 0.3, 0.4, -0.7)
        cmd, cmd_dot = law(e, eta_v, r, gains)
        de = error_rate(e, eta_v, r.v, r.omega)
        shifted = [
            law(
                e + s * h * de,
                eta_v,
                BaseSample(
                    r.pose,
                    r.v + s * h * r.v_dot,
                    r.omega + s * h * r.omega_dot,
                    r.v_dot,
                    r.omega_dot,
                ),
                gains,
            )[0]
            for s in (1.0, -1.0)
        ]
        np.testing.assert_allclose(
            cmd_dot, (shifted[0] - shifted[1]) / (2 * h), rtol=1e-6, atol=1e-7
        )


def test_tsai_phi_is_smooth_at_zero_ebar3() -> None:
    alpha, e2 = 0.3, 0.8
    e3 = -alpha * e2  # ebar3 = 0 exactly
    for d in (0.0, 1e-12, -1e-9, 1e-6):
        phi, dphi_de2, dphi_de3 = tsai_phi(e2, e3 + d, alpha)
        assert phi == pytest.approx(math.cos(e3), abs=1e-6)
        assert np.isfinite(dphi_de2) and np.isfinite(dphi_de3)
    # the partials match finite differences across the removable singularity
    h = 1e-6
    for d in (0.0, 5e-3, 0.5):
        _, d2, d3 = tsai_phi(e2, e3 + d, alpha)
        fd3 = (tsai_phi(e2, e3 + d + h, alpha)[0] - tsai_phi(e2, e3 + d - h, alpha)[0]) / (2 * h)
        fd2 = (tsai_phi(e2 + h, e3 + d, alpha)[0] - tsai_phi(e2 - h, e3 + d, alpha)[0]) / (2 * h)
        assert d3 == pytest.approx(fd3, abs=1e-8)
        assert d2 == pytest.approx(fd2, abs=1e-8)


def test_tsai_law_at_alpha_zero_is_jiang_nijmeijer() -> None:
    g = TsaiGains(k1=2, k2=4, delta=2, alpha=0.0)
    r = BaseSample(np.zeros(3), 1.5, 0.4, 0.0, 0.0)
    e = np.array([0.3, -0.7, 0.9])
    cmd, _ = tsai_law(e, np.zeros(2), r, g)
    w = r.omega + g.k2 * g.delta * e[2] + g.delta * r.v * e[1] * math.sin(e[2]) / e[2]
    np.testing.assert_allclose(cmd, [r.v * math.cos(e[2]) + g.k1 * e[0], w], rtol=1e-12)


def test_tsai_alpha_bound_is_checked() -> None:
    r = BaseSample(np.zeros(3), 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match=r"alpha = 0.05 violates the bound 1 \+ alpha\*e1 > 0"):
        tsai_law(np.array([-20.0, 0.0, 0.0]), np.zeros(2), r, TsaiGains())
    with pytest.raises(ParameterError, match="TsaiGains.alpha must be a finite number >= 0"):
        TsaiGains(alpha=-0.1)
    with pytest.raises(ParameterError, match="KanayamaGains.k2 must be a finite number > 0"):
        KanayamaGains(k2=0)


def _lyapunov_rate(lyap: Any, gains: Any, e: np.ndarray, eta_v: np.ndarray, r: BaseSample) -> float:
    """``dV/dt`` at the error ``e`` for the base velocity ``eta_v`` (central difference)."""
    h = 1e-6
    de = error_rate(e, eta_v, r.v, r.omega)
    return float((lyap(e + h * de, gains) - lyap(e - h * de, gains)) / (2 * h))


def test_couplings_are_the_velocity_gradients_of_V() -> None:
    """V_dot(eta_v) = V_dot(cmd) + c . (cmd - eta_v): the backstepping cross terms."""
    rng = np.random.default_rng(3)
    r = BaseSample(np.zeros(3), 0.9, -0.2, 0.0, 0.0)
    cases: list[tuple[Any, Any, Any, Any]] = [
        (kanayama_law, kanayama_lyapunov, kanayama_coupling, KanayamaGains()),
        (tsai_law, tsai_lyapunov, tsai_coupling, TsaiGains(alpha=0.2)),
    ]
    for law, lyap, coupling, g in cases:
        for _ in range(10):
            e = rng.uniform(-1, 1, 3)
            eta_v = rng.uniform(-1, 1, 2)
            cmd, _ = law(e, eta_v, r, g)
            expected = _lyapunov_rate(lyap, g, e, cmd, r) + float(coupling(e, g) @ (cmd - eta_v))
            assert _lyapunov_rate(lyap, g, e, eta_v, r) == pytest.approx(expected, abs=1e-6)


def test_tracking_error_frame_and_wrap() -> None:
    e = tracking_error(np.array([1.0, 2.0, math.pi / 2]), np.array([1.0, 3.0, math.pi / 2]))
    np.testing.assert_allclose(e, [1.0, 0.0, 0.0], atol=1e-15)  # 1 m ahead of the robot
    assert float(wrap_angle(3 * math.pi)) == pytest.approx(math.pi)
    assert float(wrap_angle(-math.pi)) == pytest.approx(math.pi)
    assert float(wrap_angle(-math.pi + 1e-9)) == pytest.approx(-math.pi + 1e-9)


def test_arm_law_and_its_derivative() -> None:
    K = np.array([5.0, 2.0])
    alpha, alpha_dot, z1 = arm_law(
        q=np.array([0.1, -0.2]),
        dq=np.array([0.3, 0.0]),
        q_d=np.array([0.0, 0.0]),
        dq_d=np.array([1.0, -1.0]),
        ddq_d=np.array([0.5, 0.5]),
        K=K,
    )
    np.testing.assert_allclose(z1, [0.1, -0.2])
    np.testing.assert_allclose(alpha, [-0.5 + 1.0, 0.4 - 1.0])
    np.testing.assert_allclose(alpha_dot, [-5.0 * (0.3 - 1.0) + 0.5, -2.0 * (0.0 + 1.0) + 0.5])


def test_kinematic_law_sizes_follow_the_robot(dual_arm, base_only) -> None:
    law = KinematicLaw(dual_arm, "tsai", TsaiGains(), K_arm=[1, 2, 3, 4])
    np.testing.assert_allclose(law.K_arm, [1, 2, 3, 4])
    with pytest.raises(DimensionError, match="K_arm has 3 entries, expected 4"):
        KinematicLaw(dual_arm, "tsai", TsaiGains(), K_arm=[1, 2, 3])
    with pytest.raises(ParameterError, match="needs KanayamaGains"):
        KinematicLaw(base_only, "kanayama", TsaiGains())
    assert KinematicLaw(base_only, "kanayama", KanayamaGains()).K_arm.shape == (0,)
