"""The whole-body QP controller (mmctrl/controllers/qp.py, docs/controllers.md "QP").

Its pure pieces against closed forms; then, per inequality group, a situation built to
violate the group: without it (``constraints`` lacking it) the QP's solution violates it,
with it never; the equality at the solution; the relaxation counter; warm start against
cold start; the CLI on both cases and plants; TIAGo from rest within its URDF limits.
Short horizons: every closed loop here is a few hundred ticks at most.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mmctrl.controllers import CONTROLLERS, make_controller
from mmctrl.controllers.base import Measurement
from mmctrl.controllers.qp import (
    CONSTRAINTS,
    QP,
    active_groups,
    dynamics_equality,
    least_squares,
    range_bounds,
    speed_bounds,
    traction_bounds,
    zmp_rows,
)
from mmctrl.errors import ParameterError
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.model.supports import ground_points, static_loads, support_polygon
from mmctrl.signals.ee import EETarget
from mmctrl.signals.reference import BaseSample, ReferenceSample
from mmctrl.sim.metrics import metrics, status_text
from mmctrl.studies import assembly
from mmctrl.studies.experiment import run_controller
from mmctrl.studies.scenario import load_scenario

DT = 1e-3


# ----------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def tiago() -> Robot:
    return assembly.build(load_scenario("tiago-dual-realistic")).robot


def _rest(robot: Robot, joints: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    return robot.coordinates((0.0, 0.0, 0.0), joints), np.zeros(robot.n)


def _ref(
    robot: Robot,
    q_d: np.ndarray | None = None,
    v: float = 0.0,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> ReferenceSample:
    k = len(robot.arm_joints)
    q_d = np.zeros(k) if q_d is None else q_d
    base = BaseSample(np.array(pose, dtype=float), v, 0.0, 0.0, 0.0)
    return ReferenceSample(0.0, base, q_d, np.zeros(k), np.zeros(k))


def _measure(robot: Robot, t: float, coords: np.ndarray, eta: np.ndarray) -> Measurement:
    return Measurement(t, coords, robot.configuration(coords), eta)


def _qp(robot: Robot, **params: Any) -> QP:
    ctrl = make_controller("qp", ReducedDynamics(robot), **params)
    assert isinstance(ctrl, QP)
    return ctrl


def _loop(
    ctrl: QP, coords: np.ndarray, eta: np.ndarray, ref: ReferenceSample, steps: int
) -> dict[str, np.ndarray]:
    """``steps`` ticks on the nominal model itself (the QP's own prediction: ``eta1 = eta +
    a dt``, positions by the trapezoid): the positions, rates, torques, solutions."""
    robot, nominal = ctrl.robot, ctrl.nominal
    coords, eta = coords.copy(), eta.copy()
    out: dict[str, list[Any]] = {"coords": [], "eta": [], "tau": [], "etadot": [], "relaxed": []}
    for k in range(steps):
        m = _measure(robot, k * DT, coords, eta)
        o = ctrl.compute(k * DT, m, ref)
        Mbar, bias = nominal.mass_and_bias(m.q, eta)
        a = np.linalg.solve(Mbar, nominal.Bbar @ o.tau - bias)
        eta1 = eta + a * DT
        mid = 0.5 * (eta + eta1)
        rate = nominal.S @ mid  # (v_x, v_y, omega, joint rates) in P0's frame
        rate[0], rate[1] = mid[0] * math.cos(coords[2]), mid[0] * math.sin(coords[2])
        coords = coords + rate * DT
        eta = eta1
        for key, val in (
            ("coords", coords.copy()),
            ("eta", eta.copy()),
            ("tau", o.tau.copy()),
            ("etadot", a),
            ("relaxed", o.signals["qp_relaxed"]),
        ):
            out[key].append(val)
    return {k: np.array(v) for k, v in out.items()}


# ----------------------------------------------------------------- the pieces
def test_dynamics_equality_is_the_reduced_model(dual_arm: Robot) -> None:
    nominal = ReducedDynamics(dual_arm)
    rng = np.random.default_rng(1)
    coords = dual_arm.neutral_coordinates() + rng.normal(0, 0.3, dual_arm.nv)
    q, eta, tau = dual_arm.configuration(coords), rng.normal(size=6), rng.normal(size=6)
    Mbar, bias = nominal.mass_and_bias(q, eta)
    A, b = dynamics_equality(Mbar, nominal.Bbar, bias)
    etadot = np.linalg.solve(Mbar, nominal.Bbar @ tau - bias)
    assert A @ np.concatenate([etadot, tau]) == pytest.approx(b, abs=1e-9)


def test_least_squares_matches_the_normal_equations() -> None:
    rng = np.random.default_rng(2)
    J1, r1, J2, r2 = (
        rng.normal(size=(3, 4)),
        rng.normal(size=3),
        rng.normal(size=(5, 4)),
        rng.normal(size=5),
    )
    w2 = rng.uniform(0.1, 2.0, 5)
    H, g = least_squares([(J1, r1, 3.0), (J2, r2, w2)], 4)
    J = np.vstack([math.sqrt(3.0) * J1, np.sqrt(w2)[:, None] * J2])
    r = np.concatenate([math.sqrt(3.0) * r1, np.sqrt(w2) * r2])
    assert np.linalg.solve(H, -g) == pytest.approx(np.linalg.lstsq(J, r, rcond=None)[0], abs=1e-10)


def test_speed_bounds_one_period_ahead() -> None:
    lo, hi = speed_bounds(np.array([1.0, -2.0]), np.array([2.0, np.inf]), 0.01)
    assert lo == pytest.approx([-300.0, -np.inf]) and hi == pytest.approx([100.0, np.inf])


@pytest.mark.parametrize("speed", [0.0, 0.5, 2.0, 4.0])
def test_range_bound_always_lets_the_joint_stop_inside(speed: float) -> None:
    """Accelerate at the bound's ``hi`` every tick (the most the QP allows), and brake at
    ``brake`` whenever ``hi`` says so: the joint never passes its upper bound."""
    lower, upper, brake = np.array([-1.0]), np.array([1.0]), np.array([20.0])
    q, dq = np.array([0.0]), np.array([speed])
    peak = -np.inf
    for _ in range(1000):
        _, hi = range_bounds(q, dq, lower, upper, DT, brake)
        a = np.maximum(np.minimum(hi, 50.0), -brake)  # a strong push, a finite brake
        dq1 = dq + a * DT
        q = q + 0.5 * (dq + dq1) * DT
        dq = dq1
        peak = max(peak, float(q[0]))
    assert peak <= 1.0 + 1e-9 and peak > 0.9  # it does get close


def test_range_bound_one_step_only_passes_without_braking_room() -> None:
    """The counter-example to a one-period-ahead bound: with the braking counted on, the
    bound is lower than the one-step bound when the joint moves fast towards its stop."""
    args = (np.array([0.9]), np.array([3.0]), np.array([-1.0]), np.array([1.0]), DT)
    _, viable = range_bounds(*args, np.array([20.0]))
    _, one_step = range_bounds(*args, np.array([np.inf]))
    assert viable[0] < 0.0 < one_step[0]


def test_traction_and_static_loads() -> None:
    pts = np.array([[0.0, -0.2], [0.0, 0.2], [0.5, 0.0]])
    loads = static_loads(pts, np.array([0.1, 0.0]), 100.0)
    assert loads.sum() == pytest.approx(100.0) and loads @ pts[:, 0] == pytest.approx(10.0)
    assert traction_bounds(np.array([50.0, -3.0]), 0.8, 0.1) == pytest.approx([4.0, 0.0])


def test_zmp_rows_are_the_zmp_inside_the_polygon() -> None:
    """``G a <= h`` exactly when the ZMP formula puts the point inside by the margin."""
    rng = np.random.default_rng(3)
    normals, offsets = support_polygon(np.array([[0.0, -0.3], [0.0, 0.3], [0.6, 0.0], [-0.4, 0]]))
    com, weight, margin = np.array([0.05, 0.02, 0.8]), 500.0, 0.02
    for _ in range(200):
        Ag, drift, a = rng.normal(size=(6, 4)), rng.normal(size=6), rng.normal(size=4) * 30
        G, h = zmp_rows(Ag, drift, com, weight, normals, offsets, margin)
        hd = Ag @ a + drift
        Fz = hd[2] + weight
        p = com[:2] - (com[2] * hd[:2] + np.array([hd[4], -hd[3]])) / Fz
        inside = bool(np.all(normals @ p <= offsets - margin)) and Fz >= 0.1 * weight
        assert bool(np.all(G @ a <= h + 1e-9)) == inside


def test_bad_parameters_and_tasks_raise(dual_arm: Robot) -> None:
    with pytest.raises(ParameterError, match="unknown constraint 'friction'"):
        _qp(dual_arm, constraints=["friction"])
    with pytest.raises(ParameterError, match="QPParams.mu must be"):
        _qp(dual_arm, mu=-1)
    with pytest.raises(ParameterError, match="QPParams.supports"):
        _qp(dual_arm, supports=[[1.0]])
    with pytest.raises(ParameterError, match="no frame 'nope'"):
        make_controller("qp", ReducedDynamics(dual_arm), ee_tasks=[_Point("nope", ())])
    with pytest.raises(ParameterError, match="takes no end-effector tasks"):
        make_controller("ctc", ReducedDynamics(dual_arm), ee_tasks=[_Point("nope", ())])
    assert "qp" in CONTROLLERS and CONTROLLERS["qp"][0].takes_ee_tasks


# ----------------------------------------------------------------- one tick
def test_the_equality_holds_at_the_solution_and_unconstrained_is_ctc(tiago: Robot) -> None:
    coords, eta = _rest(tiago, {"arm_left_2_joint": 0.4})
    ref = _ref(tiago, np.full(len(tiago.arm_joints), 0.3), pose=(0.1, 0.05, 0.1))
    m = _measure(tiago, 0.0, coords, eta)
    qp = _qp(tiago)
    tau = qp.compute(0.0, m, ref).tau
    Mbar, bias = qp.nominal.mass_and_bias(m.q, eta)
    etadot = qp.last_solution[: tiago.n]
    assert Mbar @ etadot + bias == pytest.approx(qp.nominal.Bbar @ tau, abs=1e-6)
    free = _qp(tiago, constraints=[], w_tau=1e-12, w_acc=1e-12)
    ctc = make_controller("ctc", ReducedDynamics(tiago), path="numpy")
    assert free.compute(0.0, m, ref).tau == pytest.approx(ctc.compute(0.0, m, ref).tau, abs=1e-4)


def _groups(name: str, with_it: bool, off: tuple[str, ...] = ()) -> list[str]:
    """Every constraint group but ``off``, and ``name`` only ``with_it``."""
    return [c for c in CONSTRAINTS if (c != name or with_it) and c not in off]


@pytest.mark.parametrize("with_it", [False, True])
def test_effort_limit(dual_arm: Robot, with_it: bool) -> None:
    """Case A's arms far from their reference at 30 N m limits: the unconstrained QP asks
    for more; with the limit every command is within it, over a closed loop."""
    coords, eta = _rest(dual_arm)
    ref = _ref(dual_arm, np.full(4, 1.0))
    qp = _qp(dual_arm, effort_limit=30.0, constraints=_groups("effort", with_it))
    run = _loop(qp, coords, eta, ref, 50)
    peak = float(np.max(np.abs(run["tau"])))
    assert (peak <= 30.0) if with_it else (peak > 35.0), peak


@pytest.mark.parametrize("with_it", [False, True])
def test_traction(base_only: Robot, with_it: bool) -> None:
    """The base asked to catch a reference 0.5 m ahead: the wheels' torques beyond ``mu N r``
    without the bound; within it with the bound."""
    coords, eta = _rest(base_only)
    ref = _ref(base_only, v=0.5, pose=(0.5, 0.0, 0.0))
    qp = _qp(base_only, mu=0.5, constraints=_groups("traction", with_it))
    run = _loop(qp, coords, eta, ref, 30)
    pts, _ = ground_points(base_only)
    weight = float(pin.computeTotalMass(base_only.model)) * 9.81
    q = base_only.configuration(coords)
    com = pin.centerOfMass(base_only.model, base_only.model.createData(), q)
    loads = static_loads(pts, com[:2], weight)[:2]
    excess = float(np.max(np.abs(run["tau"][:, :2]) - 0.5 * loads * base_only.radius))
    assert (excess <= 1e-6) if with_it else (excess > 0.1), excess


@pytest.mark.parametrize("with_it", [False, True])
def test_speed_limit(dual_arm: Robot, with_it: bool) -> None:
    """Arms driven 1 rad away under 0.4 rad/s limits: faster without, never with."""
    coords, eta = _rest(dual_arm)
    qp = _qp(
        dual_arm, velocity_limit=0.4, constraints=_groups("speed", with_it), speed_fraction=1.0
    )
    run = _loop(qp, coords, eta, _ref(dual_arm, np.full(4, 1.0)), 300)
    speeds = np.abs(run["eta"] @ qp.nominal.Bbar)  # the actuated joints' speeds
    peak = float(np.max(speeds[:, 2:]))
    assert (peak <= 0.4 + 1e-6) if with_it else (peak > 0.6), peak


@pytest.mark.parametrize("with_it", [False, True])
def test_joint_range(tiago: Robot, with_it: bool) -> None:
    """An arm joint driven towards a reference beyond its upper bound: past it without the
    bound; with it the joint stops inside (the braking distance counted)."""
    joint = "arm_left_4_joint"
    index, lower, upper = tiago.joint_ranges()[joint]
    coords, eta = _rest(tiago, {joint: upper - 0.3})
    k = tiago.arm_joints.index(joint)
    q_d = coords[tiago.arm_coordinate_indices()].copy()
    q_d[k] = upper + 1.0
    qp = _qp(tiago, constraints=_groups("range", with_it), K4=40.0, K_arm=10.0)
    run = _loop(qp, coords, eta, _ref(tiago, q_d), 400)
    excess = float(np.max(run["coords"][:, index]) - upper)
    assert (excess <= 1e-9) if with_it else (excess > 0.05), excess


def _zmp_of(robot: Robot, q: np.ndarray, eta: np.ndarray, etadot: np.ndarray) -> np.ndarray:
    """The ZMP from Pinocchio's centroidal momentum rate, independently of the QP."""
    model, data = robot.model, robot.model.createData()
    nominal = ReducedDynamics(robot)
    v, a = nominal.S @ eta, nominal.S @ etadot
    hdot = pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    com = data.com[0]
    f = hdot.linear + np.array([0.0, 0.0, float(pin.computeTotalMass(model)) * 9.81])
    tau_x, tau_y = hdot.angular[0], hdot.angular[1]
    return np.array(
        [com[0] - (com[2] * f[0] + tau_y) / f[2], com[1] - (com[2] * f[1] - tau_x) / f[2]]
    )


@pytest.mark.parametrize("with_it", [False, True])
def test_zmp(tiago: Robot, with_it: bool) -> None:
    """TIAGo at rest asked to be 1 m ahead at once: the platform's acceleration would tip
    it (the ZMP leaves the polygon); with the constraint the ZMP stays inside. (Traction
    off: at mu = 1 it alone keeps this acceleration low.)"""
    coords, eta = _rest(tiago)
    groups = _groups("zmp", with_it, off=("traction",))
    qp = _qp(tiago, constraints=groups, zmp_margin=0.02)
    m = _measure(tiago, 0.0, coords, eta)
    qp.compute(0.0, m, _ref(tiago, coords[tiago.arm_coordinate_indices()], v=1.0, pose=(1.0, 0, 0)))
    etadot = qp.last_solution[: tiago.n]
    p = _zmp_of(tiago, m.q, eta, etadot)
    normals, offsets = support_polygon(ground_points(tiago)[0])
    margin = float(np.min(offsets - normals @ p))
    assert (margin >= 0.02 - 1e-6) if with_it else (margin < 0.0), margin


# ----------------------------------------------------------------- the tick paths
def _states(robot: Robot, ticks: int) -> tuple[QP, list[tuple[float, Measurement, Any]]]:
    """TIAGo from rest towards a reference ahead (its wheels at their effort limits, the
    active set changing): the measured states of a nominal closed loop on the numpy path."""
    limits = [robot.urdf_limits[j][0] for j in robot.tau_names]
    speeds = [robot.urdf_limits[j][1] for j in robot.tau_names]
    spec = _qp(robot, path="numpy", effort_limit=limits, velocity_limit=speeds)
    coords, eta = _rest(robot, {"arm_left_2_joint": 0.4})
    ref = _ref(robot, np.full(len(robot.arm_joints), 0.3), v=0.3, pose=(0.3, 0.05, 0.1))
    run = _loop(spec, coords, eta, ref, ticks)
    states = [(0.0, _measure(robot, 0.0, coords, eta), ref)]
    for k in range(ticks - 1):
        t = (k + 1) * DT
        states.append((t, _measure(robot, t, run["coords"][k], run["eta"][k]), ref))
    return spec, states


def test_the_tick_path_solves_the_numpy_paths_qp(tiago: Robot) -> None:
    """The compiled tick (torques eliminated, the last active set checked against the KKT
    conditions, proxsuite when it fails) against the numpy path's QP in (etadot, tau), on
    the same states: the same torques within the solver's tolerance, the same relaxation,
    and the dynamics hold at the tick's solution; most ticks need no solver."""
    spec, states = _states(tiago, 60)
    fast = QP(spec.nominal, spec.params, path="compiled")
    spec.reset()
    iterations = []
    active: list[int] = []
    for t, m, ref in states:
        a, b = fast.compute(t, m, ref), spec.compute(t, m, ref)
        scale = max(1.0, float(np.max(np.abs(b.tau))))
        assert np.max(np.abs(a.tau - b.tau)) <= 1e-5 * scale, t
        assert a.signals["qp_relaxed"] == b.signals["qp_relaxed"] == 0.0
        assert a.signals["zmp_margin"] == pytest.approx(b.signals["zmp_margin"], abs=1e-6)
        assert a.signals["qp_active"] == b.signals["qp_active"], t  # the same groups bind
        active.append(int(a.signals["qp_active"]))
        etadot = fast.last_solution[: tiago.n]
        Mbar, bias = fast.nominal.mass_and_bias(m.q, m.eta)
        assert Mbar @ etadot + bias == pytest.approx(fast.nominal.Bbar @ a.tau, abs=1e-6)
        assert np.all(np.abs(a.tau) <= np.array(fast.effort))
        iterations.append(a.signals["qp_iterations"])
    solved = np.count_nonzero(iterations)
    assert 0 < solved < len(states) / 2, iterations  # the active set does change
    assert any(bits & 1 for bits in active)  # the wheels at their effort limits


def test_the_eliminated_qp_is_the_numpy_paths_with_tau_substituted(tiago: Robot) -> None:
    """The tick's ``(Hq, gq, Cq, lq, uq)`` are the numpy path's ``(H, g, C, l, u)`` with
    ``tau = Bbar^-1 (Mbar a + h)`` substituted (to 1e-9 relative), at a moving state."""
    spec, states = _states(tiago, 5)
    t, m, ref = states[-1]
    fast = QP(spec.nominal, spec.params, path="compiled")
    fast.compute(t, m, ref)
    kin = spec.kinematics(m.coords, m.eta, ref)
    spec._dt = fast._dt
    H, g, A, b, C, l, u = spec.problem(m, ref, kin)
    n = tiago.n
    T = np.linalg.solve(spec.nominal.Bbar, A[:, :n])  # A = [Mbar, -Bbar], b = -h
    t0 = np.linalg.solve(spec.nominal.Bbar, -b)
    Hq = H[:n, :n] + T.T @ H[n:, n:] @ T
    gq = g[:n] + T.T @ (H[n:, n:] @ t0 + g[n:])
    Cq = C[:, :n] + C[:, n:] @ T
    offset = C[:, n:] @ t0
    got = fast._reduced
    assert got.A is None and got.b is None
    for mine, theirs in ((got.H, Hq), (got.g, gq), (got.C, Cq)):
        assert np.max(np.abs(mine - theirs)) <= 1e-9 * max(1.0, float(np.max(np.abs(theirs))))
    for mine, theirs in ((got.l, l - offset), (got.u, u - offset)):
        finite = np.isfinite(theirs)
        assert np.array_equal(np.isfinite(mine), finite)
        assert mine[finite] == pytest.approx(theirs[finite], rel=1e-9, abs=1e-9)


def test_the_tick_kernels_agree_bit_for_bit(tiago: Robot) -> None:
    """Compiled and interpreted ticks on the same states: the same torques and signals bit
    for bit (proxsuite, called on the same inputs by both, included)."""
    spec, states = _states(tiago, 25)
    pair = [QP(spec.nominal, spec.params, path=p) for p in ("compiled", "interpreted")]
    for t, m, ref in states:
        a, b = (c.compute(t, m, ref) for c in pair)
        assert np.array_equal(a.tau, b.tau), t
        for key in a.signals:
            assert np.array_equal(a.signals[key], b.signals[key], equal_nan=True), key
    assert np.array_equal(pair[0]._w, pair[1]._w)


# ----------------------------------------------------------------- relaxation, warm start
def test_relaxation_counts_and_never_touches_the_effort_limits(tiago: Robot) -> None:
    """A joint moving at 2 rad/s under a 0.1 rad/s speed limit: the speed group cannot hold
    in one period at the joint's effort limit; the tick relaxes traction, then speed (two
    groups, counted), and the torques stay within their limits."""
    joint = "arm_left_4_joint"
    coords, eta = _rest(tiago, {joint: 0.5})
    eta[2 + tiago.arm_joints.index(joint)] = 2.0
    limits = [tiago.urdf_limits[j][0] for j in tiago.tau_names]
    speeds = [0.1 if j == joint else None for j in tiago.tau_names]
    qp = _qp(tiago, effort_limit=limits, velocity_limit=speeds, speed_fraction=1.0)
    ref = _ref(tiago, coords[tiago.arm_coordinate_indices()])
    run = _loop(qp, coords, eta, ref, 5)
    assert run["relaxed"][0] == 2 and qp.relaxed_ticks == np.count_nonzero(run["relaxed"])
    assert np.all(np.abs(run["tau"]) <= np.array(limits))


def test_qp_relaxed_ticks_metric(tiago: Robot) -> None:
    scenario = (
        load_scenario("tiago-dual-realistic")
        .with_value("duration", 0.01)
        .with_value("controllers.qp", {"velocity_limit": 1e-3})
    )
    result = run_controller(scenario, "qp")
    relaxed = result.log.signals["qp_relaxed"]
    assert result.metrics["qp_relaxed_ticks"] == int(np.count_nonzero(relaxed > 0))
    assert "qp_relaxed_ticks" not in metrics(
        run_controller(scenario.with_value("controllers.ctc", {}), "ctc").log
    )


def test_active_groups_bits() -> None:
    """A row at its bound (to 1e-6 of its size) or beyond it sets its group's bit; rows
    inside, and infinite bounds, none; the metrics read the bits in the same order."""
    from mmctrl.sim.metrics import QP_GROUPS

    assert QP_GROUPS == CONSTRAINTS
    rows = {"effort": slice(0, 2), "traction": slice(2, 4), "speed": slice(4, 4),
            "range": slice(4, 5), "zmp": slice(5, 6)}  # fmt: skip
    inf = math.inf
    lower = np.array([-5.0, -5.0, -1.0, -1.0, -inf, -inf])
    upper = np.array([5.0, 5.0, 1.0, 1.0, 2.0, inf])
    inside = np.array([4.9, -4.9, 0.5, -0.99, 1.9, 1e300])
    assert active_groups(inside, lower, upper, rows) == 0
    at = inside.copy()
    at[1] = -5.0 - 1e-7  # effort at its lower bound (within the tolerance)
    at[3] = 1.5  # traction beyond (a relaxed row)
    assert active_groups(at, lower, upper, rows) == 0b11
    at[4] = 2.0
    assert active_groups(at, lower, upper, rows) == 0b1011


def test_a_qp_held_at_its_traction_bound_says_so() -> None:
    """Case B's wheels carry 8.2 N each (the casters the rest): at mu = 1 the QP's traction
    bound, 1.23 N m, holds the wheels all the time and the run ends metres off; its status
    names the bound (it said a plain ``ok``), ``qp_bound_time`` counts the ticks; with the
    traction rows off the group is never at a bound."""
    scenario = load_scenario("case-b").with_value("duration", 2.0)
    result = run_controller(scenario, "qp")
    m = result.metrics
    bits = result.log.signals["qp_active"].astype(int)
    assert m["qp_bound_time"]["traction"] == pytest.approx(np.mean((bits & 2) > 0))
    assert m["qp_bound_time"]["traction"] > 0.9
    assert "at its traction bound" in status_text(m)
    free = run_controller(
        scenario.with_value("controllers.qp", {"constraints": ["effort", "speed", "range"]}),
        "qp",
    )
    assert free.metrics["qp_bound_time"]["traction"] == 0.0
    assert "bound" not in status_text(free.metrics)
    # held back, the platform falls behind: 2.45 m off at 2 s against 0.38 m
    assert free.metrics["final_position_error"] < 0.5 * m["final_position_error"]


def test_warm_start_gives_the_cold_start_solution(tiago: Robot) -> None:
    coords, eta = _rest(tiago, {"arm_left_2_joint": 0.4})
    ref = _ref(tiago, np.full(len(tiago.arm_joints), 0.3), v=0.2, pose=(0.2, 0.0, 0.0))
    warm = _loop(_qp(tiago), coords, eta, ref, 20)
    cold = _loop(_qp(tiago, warm_start=False), coords, eta, ref, 20)
    assert warm["tau"] == pytest.approx(cold["tau"], abs=1e-4, rel=1e-4)


# ----------------------------------------------------------------- end-effector tasks
@dataclasses.dataclass
class _Point:
    """An EE task holding ``frame`` at a fixed world point (or on a circle)."""

    frame: str
    joints: tuple[str, ...]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    rate: float = 1.0
    name: str = "hand"
    settle: float = 0.0

    def target(self, t: float) -> EETarget:
        c, r, w = np.array(self.center), self.radius, self.rate
        p = c + r * np.array([0.0, math.cos(w * t), math.sin(w * t)])
        v = r * w * np.array([0.0, -math.sin(w * t), math.cos(w * t)])
        a = -r * w * w * np.array([0.0, math.cos(w * t), math.sin(w * t)])
        z = np.zeros(3)
        return EETarget(p, v, a, None, z, z)

    def positions(self, t: np.ndarray) -> np.ndarray:
        return np.array([self.target(float(s)).position for s in t])

    def targets(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        rows = [self.target(float(s)) for s in t]
        eye = np.eye(3)
        return (
            np.array([r.position for r in rows]),
            np.array([r.velocity for r in rows]),
            np.array([r.acceleration for r in rows]),
            np.array([eye for _ in rows]),
            np.array([r.angular_velocity for r in rows]),
            np.array([r.angular_acceleration for r in rows]),
        )


def test_an_end_effector_task_reaches_its_point_with_its_joints_only(tiago: Robot) -> None:
    robot = tiago
    arm = robot.arms["left"] if "left" in robot.arms else next(iter(robot.arms.values()))
    frame = "arm_left_7_link"
    coords, eta = _rest(robot, {"arm_left_4_joint": 1.0})
    data = robot.model.createData()
    q = robot.configuration(coords)
    pin.framesForwardKinematics(robot.model, data, q)
    start = data.oMf[robot.model.getFrameId(frame)].translation.copy()
    goal = start + np.array([0.05, 0.0, 0.05])
    task = _Point(frame, tuple(arm), center=tuple(goal))
    qp = make_controller("qp", ReducedDynamics(robot), ee_tasks=[task])
    assert isinstance(qp, QP)
    # Kp_ee = 100, Kd_ee = 20: critically damped at 10 rad/s, 1.7 % of the 7 cm at 0.6 s
    run = _loop(qp, coords, eta, _ref(robot, coords[robot.arm_coordinate_indices()]), 600)
    pin.framesForwardKinematics(robot.model, data, robot.configuration(run["coords"][-1]))
    assert np.linalg.norm(data.oMf[robot.model.getFrameId(frame)].translation - goal) < 3e-3
    others = [i for i, j in enumerate(robot.arm_joints) if j not in arm]
    moved = np.abs(
        run["coords"][-1][robot.arm_coordinate_indices()[others]]
        - coords[robot.arm_coordinate_indices()[others]]
    )
    assert np.max(moved) < 2e-3  # the other arm and the torso hold their references


# ----------------------------------------------------------------- runs
@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
def test_tiago_from_rest_within_its_urdf_limits(plant: str) -> None:
    """TIAGo's own effort and speed limits (6 N m wheels): the QP's command is what the
    actuators apply (no clamp), no joint leaves its range; on MuJoCo the wheels do not
    slip (< 1 cm/s) and the base does not tip."""
    scenario = load_scenario("tiago-dual-realistic").with_value("duration", 0.3)
    scenario = scenario.with_value("controllers.qp", {}).with_value("plant.engine", plant)
    result = run_controller(scenario, "qp")
    log, m = result.log, result.metrics
    assert m["status"] == "ok" and m["range_violation"] == 0.0
    assert np.array_equal(log.tau_cmd, log.tau)
    if plant == "mujoco":
        assert m["max_slip"] < 0.01 and m["max_tilt"] < 0.01


def test_the_support_points_are_the_mujoco_plants(tiago: Robot) -> None:
    """The QP's ground points (wheels, then supports) are where the MuJoCo plant's wheel and
    support spheres touch the ground."""
    from mmctrl.plants.mujoco import MujocoPlant

    points, names = ground_points(tiago)
    spheres = MujocoPlant(tiago).supports()
    assert list(names[2:]) == list(spheres)
    for (x, y), (sx, sy, _r) in zip(points[2:], spheres.values()):
        assert (x, y) == pytest.approx((sx, sy), abs=1e-9)
    assert points[:2, 1] == pytest.approx([tiago.right_wheel.y_offset, tiago.left_wheel.y_offset])


@pytest.mark.parametrize("case", ["case-a", "case-b"])
@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
def test_cli_runs_qp(case: str, plant: str, tmp_path: Any) -> None:
    cmd = [
        sys.executable, "-m", "mmctrl", "run", case, "--controller", "qp", "--plant", plant,
        "--duration", "0.03", "--out", str(tmp_path), "--no-figures", "--quiet",
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    line = next(x for x in done.stdout.splitlines() if x.strip().startswith("qp:"))
    # the status after the numbers: "ok", with a contact plant's notes (Case A's start slips)
    assert line.split("  ")[-1].strip().startswith("ok"), line
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert "qp_relaxed_ticks" in json.dumps(saved)


def test_the_end_effector_references_read_on_the_grid_are_the_tasks() -> None:
    """tiago-ee's tasks read through the QP's chunks (``task.targets`` on the control
    grid) are ``task.target`` bit for bit, on the grid and off it."""
    ctrl = assembly.assemble(load_scenario("tiago-ee").with_value("controllers.qp", {}), "qp")
    qp = ctrl.controller
    assert isinstance(qp, QP) and qp._frames
    for frame in qp._frames:
        for t in [k * 1e-3 for k in range(0, 1200, 37)] + [0.0105, 0.5 + 1e-9]:
            a, b = frame.task.target(t), qp._frame_target(frame, t)
            for x, y in zip(dataclasses.astuple(a), dataclasses.astuple(b)):
                assert (x is None) == (y is None) and (x is None or np.array_equal(x, y)), t


def test_the_tick_end_effector_terms_are_the_numpy_paths() -> None:
    """tiago-ee's two hand tasks (one holding an orientation) at a moving state: the tick's
    ``(H, g)`` of the tasks (kernels/ticks/qp.py ``qp_frame``) are the numpy path's rows
    through ``least_squares`` to 1e-9 relative; the torques agree to 1e-5."""
    parts = assembly.assemble(load_scenario("tiago-ee").with_value("controllers.qp", {}), "qp")
    fast = parts.controller
    assert isinstance(fast, QP) and any(f.rotates for f in fast._frames)
    spec = QP(fast.nominal, fast.params, path="numpy", ee_tasks=fast._tasks)
    robot, built = fast.robot, parts.built
    rng = np.random.default_rng(5)
    coords = built.coords0.copy()
    eta = rng.normal(0.0, 0.2, robot.n)
    t = 0.25
    m = _measure(robot, t, coords, eta)
    ref = built.reference.sample(t)
    a, b = fast.compute(t, m, ref), spec.compute(t, m, ref)
    assert np.max(np.abs(a.tau - b.tau)) <= 1e-5 * max(1.0, float(np.max(np.abs(b.tau))))
    kin = spec.kinematics(m.coords, m.eta, ref)
    model, data = spec.nominal.model, spec._pdata
    pin.computeJointJacobians(model, data, m.q)
    pin.forwardKinematics(model, data, m.q, spec.nominal.velocity(eta), np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    u_joint = kin.V_cd_dot + spec.K4 * kin.e_s
    rows = [r for f in spec._frames for r in spec._frame_rows(f, t, spec.nominal.S, u_joint)]
    H, g = least_squares(rows, robot.n)
    assert np.max(np.abs(fast._Hf - H)) <= 1e-9 * float(np.max(np.abs(H)))
    assert np.max(np.abs(fast._gf - g)) <= 1e-9 * float(np.max(np.abs(g)))


@pytest.mark.needs_numba
def test_warm_kernels_compiles_the_occasional_kernels_and_changes_nothing(dual_arm: Robot) -> None:
    """``QP.warm_kernels`` (``mmctrl warmup``) compiles ``qp_frame`` and ``qp_polish`` for
    the controller's buffers and leaves the controller as it was: the next ticks are
    those of a fresh controller, bit for bit."""
    coords, eta = _rest(dual_arm)
    ref = _ref(dual_arm, np.full(4, 0.5))
    warmed, fresh = _qp(dual_arm, effort_limit=30.0), _qp(dual_arm, effort_limit=30.0)
    warmed.warm_kernels()
    kernels = warmed._ticks
    assert kernels.qp_frame.signatures and kernels.qp_polish.signatures
    a, b = _loop(warmed, coords, eta, ref, 20), _loop(fresh, coords, eta, ref, 20)
    assert np.array_equal(a["tau"], b["tau"])
