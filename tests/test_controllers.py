"""The torque-level controllers: parameters, sizes, and closed-loop behaviour.

Closed-loop runs use the paper's cases (``tests/cases.py``) with dt = 1 ms and shortened
horizons where the claim already holds: nominal Case B 8 s (scenario: 10 s), nominal
Case A 12 s (scenario: 20 s). Each run is made once per module and shared by the tests.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from cases import Case, case_a, case_b

from mmctrl.controllers import (
    CONTROLLERS,
    HSMNNParams,
    KanayamaGains,
    TsaiGains,
    make_controller,
)
from mmctrl.controllers.base import Measurement
from mmctrl.errors import DimensionError, ParameterError
from mmctrl.model.dynamics import ReducedDynamics, interaction
from mmctrl.signals.log import SimulationLog
from mmctrl.studies import assembly

NAMES = tuple(CONTROLLERS)
CASE_B_NOMINAL = 8.0  # [s]
CASE_A_NOMINAL = 12.0  # [s]


def make(name: str, nominal: ReducedDynamics, **params: Any) -> Any:
    """``make_controller`` typed ``Any``, so tests can read controller-specific states."""
    return make_controller(name, nominal, **params)


def position_error(log: SimulationLog) -> np.ndarray:
    """Per tick: max of |(e1, e2)| [m], |e3| [rad] and every |z_i1| [rad]."""
    e = log.signals["e"]
    err = np.maximum(np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2]))
    z1 = log.signals["z1"]
    if z1.shape[1]:
        err = np.maximum(err, np.max(np.abs(z1), axis=1))
    return err


_RUNS: dict[tuple[str, str, bool], SimulationLog] = {}


def run(which: str, name: str, uncertain: bool = False) -> SimulationLog:
    key = (which, name, uncertain)
    if key not in _RUNS:
        build: Callable[..., Case] = case_a if which == "A" else case_b
        duration = {"A": CASE_A_NOMINAL, "B": CASE_B_NOMINAL}[which] if not uncertain else 10.0
        _RUNS[key] = build(duration=duration, uncertain=uncertain).run(name, **PARAMS.get(name, {}))
    return _RUNS[key]


#: Case B's base (10 kg, I = 5 kg m^2 on r = 0.05 m wheels) cannot pass the torques its
#: reference asks for at mu = 1 (25.8 N per wheel: 1.3 N m); the qp's traction bound then
#: holds it back (tests/test_qp.py::test_traction), so these closed loops run it without
PARAMS: dict[str, dict[str, object]] = {
    "qp": {"constraints": ["effort", "speed", "range", "zmp"]},
}


# ----------------------------------------------------------------------- registry
def test_registry_lists_the_five_controllers() -> None:
    assert NAMES == ("ctc", "bsc", "nn", "smnn", "hsmnn", "qp")
    for name, (cls, params_cls) in CONTROLLERS.items():
        assert cls.name == name
        assert cls.params_class is params_cls


def test_make_controller_rejects_unknown_names(base_only) -> None:
    nominal = ReducedDynamics(base_only)
    with pytest.raises(ParameterError, match="unknown controller 'lqr'; known: ctc, bsc, nn"):
        make_controller("lqr", nominal)
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) 'K5'; allowed: .*K4"):
        make_controller("ctc", nominal, K5=1.0)


def test_params_from_plain_values(dual_arm) -> None:
    """What a TOML table holds: ints for floats, lists, strings, a nested table."""
    ctrl = make(
        "hsmnn",
        ReducedDynamics(dual_arm),
        **{
            "lambda": 3,
            "k_v": [1, 2, 3, 4, 5, 6],
            "switching": "tanh",
            "kinematic": "kanayama",
            "kinematic_gains": {"k1": 1, "k2": 2, "k3": 3},
            "K_arm": [5, 5, 6, 6],
            "hidden": 7,
        },
    )
    p = ctrl.params
    assert isinstance(p, HSMNNParams)
    assert p.lambda_ == 3.0 and isinstance(p.lambda_, float)
    assert p.k_v == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert p.kinematic_gains == KanayamaGains(k1=1, k2=2, k3=3)
    assert ctrl.W.shape == (6, 7) and ctrl.V.shape == (7, 6)
    assert p.as_dict()["kinematic_gains"] == {"k1": 1.0, "k2": 2.0, "k3": 3.0}
    # the law is inferred from the gains when unambiguous
    bsc = make("bsc", ReducedDynamics(dual_arm), kinematic_gains={"alpha": 0.01})
    assert bsc.params.kinematic == "tsai" and bsc.params.kinematic_gains == TsaiGains(alpha=0.01)


def test_robot_dependent_defaults(dual_arm, base_only) -> None:
    a = make("hsmnn", ReducedDynamics(dual_arm))
    b = make("hsmnn", ReducedDynamics(base_only))
    assert a.params.kinematic == "tsai" and a.params.kinematic_gains == TsaiGains()
    assert b.params.kinematic == "kanayama" and b.params.kinematic_gains == KanayamaGains()
    assert (a.params.hidden, b.params.hidden) == (10, 6)
    assert make("ctc", ReducedDynamics(dual_arm)).params.K4 == 20.0
    assert make("ctc", ReducedDynamics(base_only)).params.K4 == 10.0
    bsc = make("bsc", ReducedDynamics(base_only))
    assert pytest.approx((100.0, 50.0)) == bsc.params.K4  # 10/s x (m, I) of Case B


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("ctc", {"K4": -1.0}, r"CTCParams.K4 must be a finite number > 0 and <= 1e\+09, or a list"),
        (
            "ctc",
            {"K4": [1.0, 0.0]},
            r"CTCParams.K4 must be a finite number > 0 and <= 1e\+09, or a list",
        ),
        ("ctc", {"K_arm": True}, r"CTCParams.K_arm must be a finite number > 0"),
        (
            "ctc",
            {"kinematic": "pure-pursuit"},
            r"CTCParams.kinematic must be one of 'kanayama', 'tsai'",
        ),
        (
            "bsc",
            {"kinematic": "tsai", "kinematic_gains": KanayamaGains()},
            r"needs TsaiGains gains",
        ),
        ("bsc", {"kinematic_gains": {"k1": 1.0}}, r"set kinematic = 'kanayama'"),
        (
            "bsc",
            {"kinematic_gains": {"k1": -1.0, "k3": 1.0}},
            r"KanayamaGains.k1 must be a finite number > 0",
        ),
        ("nn", {"hidden": 0}, r"NNParams.hidden must be an integer in \[1, 10000\]"),
        ("nn", {"kappa": float("nan")}, r"NNParams.kappa must be a finite number >= 0"),
        ("smnn", {"eta1": 0}, r"SMNNParams.eta1 must be a finite number > 0"),
        (
            "hsmnn",
            {"switching": "sign"},
            r"HSMNNParams.switching must be one of 'sgn', 'tanh', 'sat'",
        ),
        (
            "hsmnn",
            {"boundary_layer": 0.0},
            r"HSMNNParams.boundary_layer must be a finite number > 0",
        ),
        ("hsmnn", {"c_min": 2.0}, r"HSMNNParams.c_init = 1 must be >= c_min = 2"),
        ("hsmnn", {"kinematic_feedforward": "yes"}, r"kinematic_feedforward must be true or false"),
        ("hsmnn", {"seed": -1}, r"HSMNNParams.seed must be an integer >= 0"),
    ],
)
def test_bad_parameters_raise_clear_errors(
    base_only, name: str, params: dict, message: str
) -> None:
    with pytest.raises(ParameterError, match=message):
        make(name, ReducedDynamics(base_only), **params)


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        (
            "ctc",
            {"K4": [1.0, 2.0]},
            r"CTCParams.K4 has 2 entries, expected 6 \(one per reduced coordinate",
        ),
        (
            "bsc",
            {"K_b": [1.0, 2.0, 3.0]},
            r"BSCParams.K_b has 3 entries, expected 4 \(one per arm joint",
        ),
        ("bsc", {"K4": [1.0, 2.0, 3.0]}, r"BSCParams.K4 has 3 entries, expected 2"),
        ("hsmnn", {"n_inputs": 2}, r"HSMNNParams.n_inputs = 2 does not fit dual-arm: expected 6"),
        ("smnn", {"n_outputs": 2}, r"SMNNParams.n_outputs = 2 does not fit dual-arm: expected 6"),
        ("nn", {"n_inputs": 7}, r"NNParams.n_inputs = 7 does not fit dual-arm: expected 19"),
        ("hsmnn", {"K_arm": [1.0, 2.0]}, r"K_arm has 2 entries, expected 4"),
    ],
)
def test_sizes_that_do_not_fit_the_robot(dual_arm, name: str, params: dict, message: str) -> None:
    with pytest.raises(DimensionError, match=message):
        make(name, ReducedDynamics(dual_arm), **params)


def test_network_sizes_follow_the_robot(dual_arm, base_only) -> None:
    for robot, n in ((base_only, 2), (dual_arm, 6)):
        h = make("hsmnn", ReducedDynamics(robot))
        assert h.W.shape == (n, h.params.hidden) and h.V.shape == (h.params.hidden, n)
        assert h.m.shape == h.c.shape == (h.params.hidden,)
        nn = make("nn", ReducedDynamics(robot))
        assert nn.V.shape[0] == 3 * n + 1
        assert nn.W.shape == (nn.params.hidden, n)


def test_measurement_of_the_wrong_robot_is_refused(dual_arm, base_only) -> None:
    ctrl = make("ctc", ReducedDynamics(base_only))
    case = case_a(duration=1.0, uncertain=False)
    state = Measurement(0.0, case.coords0, dual_arm.configuration(case.coords0), case.eta0)
    with pytest.raises(DimensionError, match=r"measured eta has shape \(6,\).*expected \(2,\)"):
        ctrl.compute(0.0, state, case.reference.sample(0.0))


# ----------------------------------------------------------------------- states
def _first_ticks(ctrl, case: Case, times: list[float]):
    state = Measurement(0.0, case.coords0, case.robot.configuration(case.coords0), case.eta0)
    return [ctrl.compute(t, state, case.reference.sample(t)) for t in times]


def test_seeded_initial_weights_and_reset() -> None:
    case = case_b(duration=1.0, uncertain=False)
    a, b = case.controller("hsmnn", seed=3), case.controller("hsmnn", seed=3)
    c = case.controller("hsmnn", seed=4)
    np.testing.assert_array_equal(a.W, b.W)
    assert not np.array_equal(a.W, c.W)
    assert np.all(np.abs(a.W) <= 0.1) and np.all(a.c == 1.0) and a.psi == 0.0
    W0 = a.W.copy()
    out = _first_ticks(a, case, [0.0, 0.0])  # dt = 0: no change
    np.testing.assert_array_equal(a.W, W0)
    np.testing.assert_array_equal(out[0].tau, out[1].tau)
    _first_ticks(a, case, [1e-3, 2e-3])
    assert not np.array_equal(a.W, W0) and a.psi > 0
    a.reset()
    np.testing.assert_array_equal(a.W, W0)
    assert a.psi == 0.0 and np.all(a.integral == 0)


def test_forward_euler_on_the_sliding_integral() -> None:
    case = case_b(duration=1.0, uncertain=False)
    ctrl = case.controller("hsmnn")
    first, second = _first_ticks(ctrl, case, [0.0, 0.01])
    e_s0 = np.asarray(first.signals["e_s"])
    np.testing.assert_allclose(first.signals["S"], e_s0)  # S(0) = e_s(0), the integral is 0
    np.testing.assert_allclose(ctrl.integral, 0.01 * e_s0)  # one explicit Euler step
    e_s1 = np.asarray(second.signals["e_s"])
    np.testing.assert_allclose(second.signals["S"], e_s1 + ctrl.lam * 0.01 * e_s0)


def test_time_must_not_go_back() -> None:
    case = case_b(duration=1.0, uncertain=False)
    ctrl = case.controller("nn")
    _first_ticks(ctrl, case, [0.5])
    with pytest.raises(ParameterError, match="time went back from 0.5 s to 0.1 s"):
        _first_ticks(ctrl, case, [0.1])


def test_boundary_layer_switching_and_widths_floor() -> None:
    case = case_b(duration=1.0, uncertain=False)
    ctrl = case.controller("smnn", c_min=0.9, eta4=1e6)
    _first_ticks(ctrl, case, [0.0, 1e-3, 2e-3])
    assert np.min(ctrl.c) >= 0.9
    for kind in ("sgn", "tanh", "sat"):
        out = _first_ticks(case.controller("hsmnn", switching=kind), case, [0.0])[0]
        assert np.all(np.isfinite(out.tau))


def test_signals_reported_for_logging(dual_arm) -> None:
    case = case_a(duration=1.0, uncertain=False)
    for name in NAMES:
        ctrl = case.controller(name)
        out = _first_ticks(ctrl, case, [0.0])[0]
        for key in ("e", "z1", "e_s", "V_cd", "V_cd_dot", "lyapunov", "V_kin"):
            assert key in out.signals, (name, key)
        assert np.shape(out.signals["e"]) == (3,) and np.shape(out.signals["z1"]) == (4,)
        assert ctrl.lyapunov() == out.signals["lyapunov"]
        if name in ("smnn", "hsmnn"):
            assert {"S", "psi", "W_norm", "V_norm", "m_norm", "c_min"} <= set(out.signals)
        if name == "nn":
            assert {"W_norm", "V_norm"} <= set(out.signals)


# ----------------------------------------------------------------- closed loops
@pytest.mark.parametrize("name", NAMES)
def test_nominal_case_b_converges(name: str) -> None:
    """Case B line, plant = nominal model: position errors < 1e-3 over the last 0.5 s of 8 s."""
    err = position_error(run("B", name))
    assert np.max(err[-500:]) < 1e-3, err[-1]


@pytest.mark.parametrize("name", NAMES)
def test_nominal_case_a_converges(name: str) -> None:
    """Case A circle, plant = nominal: base and arm errors < 1e-3 over the last 0.5 s of 12 s."""
    err = position_error(run("A", name))
    assert np.max(err[-500:]) < 1e-3, err[-1]


def test_ctc_gives_the_designed_error_dynamics() -> None:
    """On an exact model e_s(t) = e_s(0) exp(-K4 t): within 1% of |e_s(0)| over 0.5 s."""
    log = run("B", "ctc")
    K4 = 10.0
    k = slice(0, 501)
    e_s = log.signals["e_s"][k]
    expected = np.outer(np.exp(-K4 * log.t[k]), e_s[0])
    assert np.max(np.abs(e_s - expected)) <= 0.01 * np.max(np.abs(e_s[0]))


@pytest.mark.parametrize(("which", "name"), [("B", "ctc"), ("B", "bsc"), ("A", "bsc")])
def test_lyapunov_monitor_does_not_increase_in_the_nominal_case(which: str, name: str) -> None:
    """CTC's e_s^T e_s / 2 and BSC's V_b (with its cross term) are non-increasing.

    Up to the O(dt^2) error of the zero-order hold (relative 1e-8 of the initial value).
    """
    V = run(which, name).signals["lyapunov"]
    assert np.max(np.diff(V)) <= 1e-8 * V[0]
    assert V[-1] < 1e-6 * V[0]


def test_case_b_uncertainty_hsmnn_beats_ctc_and_stays_bounded() -> None:
    """Case B (10 s, changes at 1 s): HSMNN ends closer than CTC, weights bounded."""
    hsmnn, ctc = run("B", "hsmnn", uncertain=True), run("B", "ctc", uncertain=True)
    e_h, e_c = position_error(hsmnn)[-1], position_error(ctc)[-1]
    assert e_h < e_c
    assert e_h < 1e-3 < e_c  # CTC keeps a steady error; HSMNN removes it
    s = hsmnn.signals
    for key in ("W_norm", "V_norm", "m_norm", "psi"):
        assert np.all(np.isfinite(s[key])) and np.max(s[key]) < 1e3, key
        # no drift: over the last 2 s the weights move by less than 1 %
        assert abs(s[key][-1] - s[key][-2001]) <= 0.01 * max(abs(s[key][-1]), 1e-9), key
    assert np.min(s["c_min"]) >= HSMNNParams().c_min


def test_model_feedforward_option_changes_only_by_the_nominal_bias() -> None:
    case = case_a(duration=1.0, uncertain=False)
    plain = _first_ticks(case.controller("hsmnn"), case, [0.0])[0].tau
    with_ff = _first_ticks(case.controller("hsmnn", model_feedforward=True), case, [0.0])[0].tau
    ctrl = case.controller("hsmnn")
    q = case.robot.configuration(case.coords0)
    np.testing.assert_allclose(
        with_ff - plain, ctrl.Bbar_inv @ ctrl.nominal.bias(q, case.eta0), atol=1e-9
    )


def test_bsc_is_eqs_11_and_12_term_by_term() -> None:
    """At a generic state, BSC's torque equals eq. (11) (+ cross term, + fbar_vj) and eq. (12)
    (+ f_iv) written with the subsystem blocks and :func:`interaction`."""
    case = case_a(duration=1.0, uncertain=False)
    robot = case.robot
    rng = np.random.default_rng(11)
    coords = case.coords0.copy()
    coords[robot.arm_coordinate_indices()] = rng.uniform(-1, 1, 4)
    eta = rng.uniform(-1, 1, robot.n)
    state = Measurement(0.3, coords, robot.configuration(coords), eta)
    ref = case.reference.sample(0.3)
    ctrl = case.controller("bsc")
    tau = ctrl.compute(0.3, state, ref).tau
    kin = ctrl.kinematics(coords, eta, ref)
    T = ctrl.nominal.terms(state.q, eta)
    sub = robot.subsystems()
    arms = [a for a in sub if a != "base"]
    b = sub["base"]
    Mvv, Cvv = T.block("Mbar", "base", "base"), T.block("Cbar", "base", "base")
    e_v = kin.e_s[b]
    c = ctrl.kinematics.coupling(kin.e)
    a = np.zeros(robot.n)  # the accelerations each block law commands
    a[b] = kin.V_cd_dot[b] + np.linalg.solve(Mvv, ctrl.K4 * e_v + Cvv @ e_v + c)
    for arm in arms:
        i = sub[arm]
        Mii, Cii = T.block("Mbar", arm, arm), T.block("Cbar", arm, arm)
        z1, z2 = kin.z1[i - 2], -kin.e_s[i]
        a[i] = kin.V_cd_dot[i] - np.linalg.solve(Mii, z1 + ctrl.K_b[i - 2] * z2 + Cii @ z2)
    expected = np.zeros(robot.n)
    base_force = ctrl.K4 * e_v + Mvv @ kin.V_cd_dot[b] + Cvv @ kin.V_cd[b] + c + T.Gbar[b]
    for arm in arms:
        base_force = base_force + interaction(T, eta, a, of="base", by=arm)  # fbar_vj
    expected[b] = np.linalg.solve(T.Bbar[np.ix_(b, b)], base_force)
    for arm in arms:
        i = sub[arm]
        Mii, Cii = T.block("Mbar", arm, arm), T.block("Cbar", arm, arm)
        z1, z2 = kin.z1[i - 2], -kin.e_s[i]
        expected[i] = (
            interaction(T, eta, a, of=arm, by="base")  # f_iv
            + sum(interaction(T, eta, a, of=arm, by=o) for o in arms if o != arm)
            + Cii @ kin.V_cd[i]
            + T.Gbar[i]
            + Mii @ kin.V_cd_dot[i]
            - z1
            - ctrl.K_b[i - 2] * z2
        )
    np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-9)
    # the options: no cross term gives the printed eq. (11); no interaction drops f_iv, fbar_vj
    literal = case.controller("bsc", cross_term=False).compute(0.3, state, ref).tau
    np.testing.assert_allclose(
        tau[b] - literal[b], np.linalg.solve(T.Bbar[np.ix_(b, b)], c), rtol=1e-9, atol=1e-9
    )
    decentral = case.controller("bsc", interaction=False).compute(0.3, state, ref).tau
    assert np.max(np.abs(decentral - tau)) > 1e-3


def test_bsc_arm_gain_is_resolved_per_joint_from_the_nominal_inertia() -> None:
    """``K_b = None`` (the default) gives 20/s times each arm joint's diagonal of the
    nominal Mbar at the neutral configuration, as K4 for the base; the shipped Case A
    scenarios keep the paper-era 20 N m s/rad explicitly."""
    from mmctrl.controllers.tracking import neutral_inertia
    from mmctrl.studies.scenario import load_scenario

    case = case_a()
    ctrl = case.controller("bsc")
    np.testing.assert_allclose(ctrl.K_b, 20.0 * neutral_inertia(case.nominal)[2:], rtol=0)
    assert len(set(ctrl.K_b.tolist())) > 1  # not one number for every joint
    shipped = assembly.make_controller(load_scenario("case-a"), "bsc", case.nominal)
    assert shipped.K_b.tolist() == [20.0] * len(case.robot.arm_joints)
