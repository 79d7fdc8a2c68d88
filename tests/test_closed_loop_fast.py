"""The controllers' compiled path (numba ticks) against their interpreted path and the numpy
formulas.

Three implementations of each controller's tick (see :mod:`mmctrl.controllers.tracking`):
``compiled`` (from :mod:`mmctrl.kernels.ticks`), ``interpreted`` (the same functions run by
CPython: ``path="interpreted"``, the default with ``MMCTRL_PURE_PYTHON=1``) and ``numpy``
(the plain numpy formulas of ``_control``, the specification). What is checked here:

* closed loops of the bundled Case A and Case B, every controller, horizons shortened to
  2 s (Case A: the large-error transient, where HSMNN is most sensitive, is over by 0.2 s
  and the plant changes at 0.5 s; Case B: the plant changes at 1 s): compiled and
  interpreted paths give the same metrics to 1e-9 relative, and in fact bit-identical
  logs, on the plant's compiled path and (HSMNN) on its interpreted path too;
* the whole system (plant and controller) compiled against the whole system run by
  CPython (``MMCTRL_PURE_PYTHON=1``), through ``run_controller``: every controller over
  2 s, and the scenarios' own controllers over their full horizons (20 s, 10 s); same
  metrics to 1e-9, same logs bit for bit;
* why bit for bit: HSMNN in Case A turns a one-ulp change of the initial velocity into a
  metric change far above 1e-9, so no implementation that rounds differently could meet
  the bound;
* the interpreted path against the numpy formulas: per tick on random states (torque, every
  signal and the adapted states to 1e-12), and in closed loop for the controllers whose
  loop does not amplify rounding (CTC, BSC, NN: metrics to 1e-9), also with the plant on
  its interpreted path (``MMCTRL_PURE_PYTHON=1`` for everything, through ``run_controller``);
* the same errors on every path, and which path runs when.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import zlib
from typing import Any

import numpy as np
import pytest
from cases import every_controller, run_built, shipped_runs

from mmctrl.controllers import CONTROLLERS, HSMNN, TrackingController, make_controller
from mmctrl.controllers.base import Measurement
from mmctrl.errors import DimensionError, ParameterError, SimulationDiverged
from mmctrl.kernels import family
from mmctrl.kernels.family import PURE_PYTHON_ENV, PathUnavailable, numba_available
from mmctrl.kernels.ticks import common as tick
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.plants.reduced import TruePlant
from mmctrl.signals.log import SimulationLog
from mmctrl.signals.reference import (
    ArmSinusoids,
    BaseReference,
    BaseSample,
    Circle,
    Lemniscate,
    Line,
    Reference,
    ReferenceSample,
    sample_row,
)
from mmctrl.sim.metrics import metrics
from mmctrl.sim.simulate import Bounds, simulate
from mmctrl.studies import assembly
from mmctrl.studies.assembly import Built
from mmctrl.studies.experiment import run_controller
from mmctrl.studies.scenario import Scenario, load_scenario

#: the controllers with a tick (compiled and interpreted paths)
NAMES = tuple(name for name, (cls, _) in CONTROLLERS.items() if cls.has_tick)
#: the controllers whose runs are not reproducible bit for bit: qp calls proxsuite on the
#: ticks where its active set changes, and proxsuite's results move in the last bits with
#: where its own workspace lands in memory (3.6e-15 between two fresh solvers on the same
#: problems); its kernels agree bit for bit on the same inputs (tests/test_qp.py)
NOT_BITWISE = ("qp",)
CASES = ("case-a", "case-b")
HORIZON = 2.0  # [s]
METRICS = ("sse_position", "sse_velocity", "effort", "final_position_error")

needs_numba = pytest.mark.skipif(
    not numba_available(), reason="numba is not installed: no compiled path"
)


@pytest.fixture(autouse=True)
def _no_forced_pure_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(PURE_PYTHON_ENV, raising=False)


@functools.cache
def scenario(case: str) -> Scenario:
    """The bundled scenario, 2 s, with every controller (defaults where the file has none)."""
    return every_controller(load_scenario(case).with_value("duration", HORIZON))


@functools.cache
def objects(case: str) -> Built:
    """The scenario's simulation objects, built once (the tests copy what they change)."""
    return assembly.build(scenario(case))


def compute_loop(cls: type[TrackingController]) -> type[TrackingController]:
    """A subclass of ``cls`` without a packed tick: the simulator calls ``compute`` per tick."""
    return type(f"Computed{cls.__name__}", (cls,), {"packed": lambda self: None})


def controller(case: str, name: str, path: str, nominal: ReducedDynamics | None = None) -> Any:
    sc = scenario(case)
    nominal = ReducedDynamics(objects(case).robot) if nominal is None else nominal
    ctrl = assembly.make_controller(sc, name, nominal)
    if path == "compute":  # the compiled kernels, through compute() (no fused loop)
        ctrl = compute_loop(type(ctrl))(nominal, ctrl.params, path="compiled")
        assert ctrl.path == "compiled" and ctrl.packed() is None
        return ctrl
    ctrl = type(ctrl)(nominal, ctrl.params, path=path)
    assert ctrl.path == path
    return ctrl


def closed_loop(
    case: str,
    name: str,
    path: str,
    *,
    plant_path: str | None = None,
    coords0: np.ndarray | None = None,
) -> SimulationLog:
    """The scenario's run of ``name`` on the given controller path (and plant path).

    From the scenario's own start each run is made once in this module (several tests
    compare the same compiled or interpreted run with another) and handed out as a copy."""
    if coords0 is None:
        return copy.deepcopy(_closed_loop_from_start(case, name, path, plant_path))
    return _closed_loop(case, name, path, plant_path, coords0)


@functools.cache
def _closed_loop_from_start(
    case: str, name: str, path: str, plant_path: str | None
) -> SimulationLog:
    return _closed_loop(case, name, path, plant_path, None)


def _closed_loop(
    case: str, name: str, path: str, plant_path: str | None, coords0: np.ndarray | None
) -> SimulationLog:
    sc = scenario(case)
    built = objects(case)
    plant = TruePlant(built.robot, built.events, path=plant_path, joint_ranges=sc.joint_ranges)
    ctrl = controller(case, name, path)
    return run_built(sc, built, plant, ctrl, coords0=coords0)


def metrics_rel(a: SimulationLog, b: SimulationLog) -> float:
    ma, mb = metrics(a), metrics(b)
    assert ma["status"] == mb["status"] == "ok"
    return max(abs(ma[k] - mb[k]) / abs(mb[k]) for k in METRICS)


def assert_same_runs(a: SimulationLog, b: SimulationLog, name: str) -> None:
    """:func:`assert_identical_logs`, or for a controller of :data:`NOT_BITWISE` the same
    logs to 1e-9 relative (the same signals, the same relaxed ticks)."""
    if name not in NOT_BITWISE:
        assert_identical_logs(a, b)
        return
    for field in ("coords", "eta", "tau"):
        assert rel_err(getattr(a, field), getattr(b, field)) <= 1e-9, field
    assert list(a.signals) == list(b.signals)
    np.testing.assert_array_equal(a.signals["qp_relaxed"], b.signals["qp_relaxed"])


def assert_identical_logs(a: SimulationLog, b: SimulationLog) -> None:
    for field in ("coords", "eta", "tau"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    assert list(a.signals) == list(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


def rel_err(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b), initial=0.0) / max(1.0, np.max(np.abs(b), initial=0.0)))


# --------------------------------------------------------------- closed loops, bit for bit
@needs_numba
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", NAMES)
def test_compiled_and_interpreted_paths_agree_in_closed_loop(case: str, name: str) -> None:
    fast, ref = closed_loop(case, name, "compiled"), closed_loop(case, name, "interpreted")
    assert len(fast) == len(ref) == int(round(HORIZON / 1e-3)) + 1
    assert metrics_rel(fast, ref) <= 1e-9
    assert_same_runs(fast, ref, name)


@needs_numba
@pytest.mark.parametrize("case", CASES)
def test_compiled_and_interpreted_paths_agree_on_the_plants_interpreted_path(case: str) -> None:
    """The controllers' paths agree whatever path the plant takes (HSMNN, the sensitive one)."""
    fast = closed_loop(case, "hsmnn", "compiled", plant_path="interpreted")
    ref = closed_loop(case, "hsmnn", "interpreted", plant_path="interpreted")
    assert metrics_rel(fast, ref) <= 1e-9
    assert_identical_logs(fast, ref)


@needs_numba
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", NAMES)
def test_fused_loop_is_the_compute_loop(case: str, name: str) -> None:
    """The simulator's fused loop (packed ticks into one output row per tick) logs what the
    per-tick ``compute`` loop logs, bit for bit: every signal, in the same order."""
    fused, computed = closed_loop(case, name, "compiled"), closed_loop(case, name, "compute")
    assert_same_runs(fused, computed, name)
    for field in ("ref_pose", "ref_velocity", "q_d", "dq_d"):
        np.testing.assert_array_equal(getattr(fused, field), getattr(computed, field))
    for key, value in fused.signals.items():
        assert value.shape == computed.signals[key].shape, key


@needs_numba
@pytest.mark.parametrize("name", NAMES)
def test_fused_loop_leaves_the_controller_as_compute_does(name: str) -> None:
    """After a run, states and ``lyapunov()`` are those the ``compute`` loop leaves."""
    sc, built = scenario("case-a"), objects("case-a")
    ctrls = [controller("case-a", name, path) for path in ("compiled", "compute")]
    for ctrl in ctrls:
        plant = TruePlant(built.robot, built.events)
        simulate(plant, ctrl, built.reference, built.coords0, built.eta0, duration=0.3, dt=sc.dt)
    a, b = ctrls
    assert isinstance(a.lyapunov(), float)
    if name in NOT_BITWISE:
        assert a.lyapunov() == pytest.approx(b.lyapunov(), rel=1e-9)
    else:
        assert a.lyapunov() == b.lyapunov()
    for attr in ("W", "V", "m", "c", "psi", "integral", "xi"):
        if hasattr(a, attr):
            np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr), err_msg=attr)


@pytest.mark.parametrize("name", NAMES)
def test_fused_loop_divergence_keeps_the_log(name: str) -> None:
    """A torque beyond the bounds stops the fused loop with the rows logged so far."""
    sc, built = scenario("case-a"), objects("case-a")
    ctrl = controller("case-a", name, "compiled" if numba_available() else "interpreted")
    assert ctrl.packed() is not None
    plant = TruePlant(built.robot, built.events)
    with pytest.raises(SimulationDiverged, match="torque") as info:
        simulate(
            plant,
            ctrl,
            built.reference,
            built.coords0,
            built.eta0,
            duration=1.0,
            dt=sc.dt,
            bounds=Bounds(torque=1e-3),
        )
    log = info.value.log
    assert len(log) == 1 and log.meta["status"] == "diverged"
    assert set(log.signals) >= {"e", "e_s", "lyapunov"}
    assert all(len(v) == 1 and np.all(np.isfinite(v)) for v in log.signals.values())


def test_hsmnn_case_a_amplifies_a_one_ulp_change() -> None:
    """Why the paths must agree bit for bit: one ulp on the initial x of the platform
    changes HSMNN's Case A metrics far beyond 1e-9 (its hidden-layer adaptation, eqs.
    30-31, grows a perturbation about twofold per tick during the large-error transient)."""
    coords0 = objects("case-a").coords0
    nudged = coords0.copy()
    nudged[0] = np.nextafter(coords0[0], 0.0)
    a = closed_loop("case-a", "hsmnn", "compiled" if numba_available() else "interpreted")
    b = closed_loop(
        "case-a", "hsmnn", "compiled" if numba_available() else "interpreted", coords0=nudged
    )
    assert metrics_rel(a, b) > 1e-7


# ---------------------------------------------------- the reference path against numpy
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", ["ctc", "bsc", "nn"])
def test_reference_path_matches_the_numpy_formulas_in_closed_loop(case: str, name: str) -> None:
    """Where the loop does not amplify rounding, the formulas agree in closed loop too.

    NN on Case A with the robust gain as one number, ``K_Z = 0.1`` (as case-b sets it): its
    per-coordinate default (0.004 on the elbows) damps the arms less, and Case A's 2 s
    then grow the numpy formulas' last-bit differences (``hypot`` against the kernel's
    square root of the sum) to 2.5e-9 relative in the torques; per tick the two agree to
    1e-12 (tests/test_kernels.py)."""
    if (case, name) == ("case-a", "nn"):
        sc = scenario(case).with_value("controllers.nn", {"K_Z": 0.1})
        built = objects(case)
        nominal = ReducedDynamics(built.robot)
        logs = []
        for path in ("interpreted", "numpy"):
            made = assembly.make_controller(sc, name, nominal)
            ctrl = type(made)(nominal, made.params, path=path)
            plant = TruePlant(built.robot, built.events, joint_ranges=sc.joint_ranges)
            logs.append(run_built(sc, built, plant, ctrl))
        ref, spec = logs
    else:
        ref, spec = closed_loop(case, name, "interpreted"), closed_loop(case, name, "numpy")
    assert metrics_rel(ref, spec) <= 1e-9
    assert rel_err(ref.tau, spec.tau) <= 1e-9


@needs_numba
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", NAMES)
def test_everything_on_the_reference_path_matches_through_the_public_api(
    case: str, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``run_controller`` with ``MMCTRL_PURE_PYTHON=1`` (plant and controller on their
    reference paths: every kernel run by CPython) against the default run (everything
    compiled): metrics to 1e-9, and in fact the same logs bit for bit (qp: to 1e-9,
    :data:`NOT_BITWISE`)."""
    fast = run_controller(scenario(case), name)
    monkeypatch.setenv(PURE_PYTHON_ENV, "1")
    pure = run_controller(scenario(case), name)
    assert fast.log.meta["status"] == pure.log.meta["status"] == "ok"
    assert max(abs(fast.metrics[k] - pure.metrics[k]) / abs(pure.metrics[k]) for k in METRICS) <= (
        1e-9
    )
    assert_same_runs(fast.log, pure.log, name)


@pytest.mark.slow
@needs_numba
@pytest.mark.parametrize(
    ("case", "name"),
    [("case-a", n) for n in ("hsmnn", "bsc")]
    + [("case-b", n) for n in ("ctc", "nn", "smnn", "hsmnn")],
)
def test_whole_scenarios_fast_and_reference_give_the_same_metrics(
    case: str, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The bundled scenarios at their full horizons (Case A 20 s, Case B 10 s) with the
    controllers their files compare: everything compiled against everything run by
    CPython, metrics to 1e-9 (bit for bit in fact). The compiled run is the session's shared
    one (``cases.shipped_runs``, whose metrics tests/test_pinned_metrics.py pins)."""
    sc = load_scenario(case)
    assert name in sc.controller_names
    fast = shipped_runs(case, [name])[name]
    monkeypatch.setenv(PURE_PYTHON_ENV, "1")
    pure = run_controller(sc, name)
    assert fast.log.meta["status"] == pure.log.meta["status"] == "ok"
    assert len(fast.log) == len(pure.log) == int(round(sc.duration / sc.dt)) + 1
    assert max(abs(fast.metrics[k] - pure.metrics[k]) / abs(pure.metrics[k]) for k in METRICS) <= (
        1e-9
    )
    assert_identical_logs(fast.log, pure.log)


def random_state(
    robot: Robot, ref: ReferenceSample, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates within 1 m / 0.5 rad of the reference cart, random joints and velocities."""
    coords = robot.neutral_coordinates()
    coords[:3] = ref.base.pose + rng.uniform(-1.0, 1.0, 3) * (1.0, 1.0, 0.5)
    coords[3:] = rng.uniform(-1.5, 1.5, robot.nv - 3)
    return coords, rng.normal(0.0, 1.0, robot.n)


VARIANTS = [
    ("ctc", {}),
    ("ctc", {"kinematic": "other"}),
    ("bsc", {}),
    ("bsc", {"cross_term": False, "interaction": False}),
    ("nn", {}),
    ("nn", {"kinematic": "other"}),
    ("smnn", {}),
    ("smnn", {"switching": "sgn", "kinematic_feedforward": False}),
    ("hsmnn", {}),
    ("hsmnn", {"switching": "tanh", "sampled_layer": False, "model_feedforward": True}),
    ("hsmnn", {"kinematic": "other", "psi_init": 50.0}),
    # saturation-aware adaptation (controllers.saturation): the command clipped, xi fed,
    # the projection active (psi above psi_max, W outside its ball)
    ("nn", {"effort_limit": 3.0, "weight_bound": 1e-3}),
    ("smnn", {"effort_limit": 3.0, "weight_bound": 0.05, "psi_max": 1.0, "psi_init": 50.0}),
    ("hsmnn", {"effort_limit": 3.0, "K_xi": 2.0}),
    ("hsmnn", {"effort_limit": 3.0, "anti_windup": False}),
    # the command filter (controllers.command), its speed and acceleration limits reached
    ("ctc", {"command_filter": True, "effort_limit": 3.0, "velocity_limit": 2.0}),
    ("bsc", {"command_filter": True, "effort_limit": 3.0, "velocity_limit": 2.0}),
    ("nn", {"command_filter": True, "effort_limit": 3.0, "velocity_limit": 2.0}),
    ("hsmnn", {"command_filter": True, "effort_limit": 3.0, "command_filter_wn": 5.0}),
]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize(("name", "options"), VARIANTS)
def test_interpreted_path_matches_the_numpy_formulas_per_tick(
    case: str, name: str, options: dict[str, Any]
) -> None:
    """Five ticks from random states: torque, every signal and the states agree to 1e-12."""
    built = objects(case)
    robot = built.robot
    if options.get("kinematic") == "other":
        options = {**options, "kinematic": "kanayama" if robot.arm_joints else "tsai"}
    nominal = ReducedDynamics(robot)
    params = make_controller(name, nominal, **options).params
    cls = type(make_controller(name, nominal))
    ref_ctrl, spec_ctrl = (
        cls(nominal, params, path="interpreted"),
        cls(nominal, params, path="numpy"),
    )
    assert (ref_ctrl.path, spec_ctrl.path) == ("interpreted", "numpy")
    rng = np.random.default_rng(zlib.crc32(repr((case, name, options)).encode()))
    for k in range(5):
        t = 0.3 + 1e-3 * k
        ref = built.reference.sample(t)
        coords, eta = random_state(robot, ref, rng)
        state = Measurement(t, coords, robot.configuration(coords), eta)
        a, b = ref_ctrl.compute(t, state, ref), spec_ctrl.compute(t, state, ref)
        assert rel_err(a.tau, b.tau) <= 1e-12, k
        assert list(a.signals) == list(b.signals)
        for key in a.signals:
            assert rel_err(a.signals[key], b.signals[key]) <= 1e-12, (k, key)
        assert isinstance(a.signals["lyapunov"], float) and a.signals["lyapunov"] == (
            ref_ctrl.lyapunov()
        )
    for attr in ("W", "V", "m", "c", "psi", "integral", "xi"):
        if hasattr(spec_ctrl, attr):
            assert rel_err(getattr(ref_ctrl, attr), getattr(spec_ctrl, attr)) <= 1e-12, attr


def test_block_solve_is_gaussian_elimination() -> None:
    rng = np.random.default_rng(5)
    n = 6
    for m in (1, 2, 3, 4):
        idx = np.sort(rng.choice(n, m, replace=False))
        A = rng.normal(size=(n, n))
        b = rng.normal(size=m)
        w = np.concatenate([A.ravel(), b, np.zeros(m * m)])
        ip = np.asarray(idx, dtype=np.int64)
        assert tick.solve_block(w, 0, n, ip, 0, m, n * n, n * n + m) == tick.OK
        expected = np.linalg.solve(A[np.ix_(idx, idx)], b)
        assert rel_err(w[n * n : n * n + m], expected) <= 1e-12
    A = np.zeros((n, n))
    w = np.concatenate([A.ravel(), np.ones(2), np.zeros(4)])
    ip = np.array([0, 1], dtype=np.int64)
    assert tick.solve_block(w, 0, n, ip, 0, 2, n * n, n * n + 2) == tick.SINGULAR


def test_reference_samples_are_the_numpy_formulas() -> None:
    """``Reference.sample`` (plain floats) gives the numpy formulas' values bit for bit."""
    rng = np.random.default_rng(2)
    case_a = objects("case-a").reference
    random_arms = ArmSinusoids(*rng.uniform(-2.0, 2.0, (4, 5)))
    for ref in (case_a, Reference(case_a.base, random_arms)):
        arms = ref.arms
        for t in np.concatenate([np.arange(0, 20, 0.0137), rng.uniform(-50, 500, 500)]):
            t = float(t)
            sample = ref.sample(t)
            arg = arms.frequency * t + arms.phase
            w = arms.frequency
            expected = (
                arms.offset + arms.amplitude * np.sin(arg),
                arms.amplitude * w * np.cos(arg),
                -arms.amplitude * w * w * np.sin(arg),
            )
            same_libm = all(np.sin(a) == math.sin(a) and np.cos(a) == math.cos(a) for a in arg)
            for got, want in zip((sample.q_d, sample.dq_d, sample.ddq_d), expected):
                if same_libm:  # numpy's sin and cos are the C library's here: bit for bit
                    np.testing.assert_array_equal(got, want)
                else:
                    np.testing.assert_array_max_ulp(got, want, maxulp=2)
            base = ref.base.sample(t)
            np.testing.assert_array_equal(sample.base.pose, base.pose)
            assert (sample.base.v, sample.base.omega) == (base.v, base.omega)
    assert dataclasses.replace(sample, t=1.0).t == 1.0  # still a frozen dataclass
    with pytest.raises(dataclasses.FrozenInstanceError):
        sample.t = 2.0  # type: ignore[misc]


class Spiral(BaseReference):
    """A reference defined by ``sample`` only: its table is sampled instant by instant."""

    def sample(self, t: float) -> BaseSample:
        return BaseSample(np.array([t, t * t, 0.5 * t]), 1.0 + t, 0.5, 1.0, 0.0)


class Slower(Reference):
    """A :class:`Reference` that overrides ``sample``: the table must follow it."""

    def sample(self, t: float) -> ReferenceSample:
        return super().sample(0.5 * t)


class FasterCircle(Circle):
    """A built-in reference whose ``sample`` a subclass changes (and not ``table``)."""

    def sample(self, t: float) -> BaseSample:
        return super().sample(2.0 * t)


def test_a_sample_without_its_table_is_sampled() -> None:
    """The rule of ``reference._Sampled``: a class defining ``sample`` but not ``table``
    gets the table sampled from it, not the vectorised table of the class it extends."""
    t = np.linspace(0.0, 3.0, 7)
    ref = FasterCircle((0.0, 0.0), 1.0, 1.0)
    rows = np.array([ref.sample_row(ref.sample(x)) for x in t.tolist()])
    np.testing.assert_array_equal(ref.table(t), rows)
    assert not np.allclose(ref.table(t), Circle((0.0, 0.0), 1.0, 1.0).table(t))
    assert Circle.table is not Circle.sampled_table  # the built-in stays vectorised


def test_reference_tables_are_the_samples() -> None:
    """``Reference.table`` (the simulator's reference) row by row against ``sample``."""
    rng = np.random.default_rng(4)
    t = np.concatenate([np.arange(0, 20.001, 1e-3), rng.uniform(-50, 500, 300)])
    arms = ArmSinusoids(*rng.uniform(-2.0, 2.0, (4, 5)))
    bases = [
        objects("case-a").reference.base,
        objects("case-b").reference.base,
        Circle((1.0, -2.0), 0.7, 1.3, phase=0.4),
        Line((0.5, 1.0), -2.0, 0.8),
        Lemniscate((0.0, 1.0), 2.0, 9.0),
        Spiral(),
    ]
    same_libm = np.array_equal(np.sin(t), [math.sin(x) for x in t.tolist()]) and np.array_equal(
        np.cos(t), [math.cos(x) for x in t.tolist()]
    )
    for ref in [Reference(b, arms) for b in bases] + [Slower(bases[0], ArmSinusoids.zeros(2))]:
        table = ref.table(t)
        assert table.shape == (t.size, ref.width)
        expected = np.array([sample_row(ref.sample(x)) for x in t.tolist()])
        if same_libm:  # numpy's sin and cos are the C library's here: bit for bit
            np.testing.assert_array_equal(table, expected, err_msg=repr(ref.base))
        else:
            np.testing.assert_array_max_ulp(table, expected, maxulp=2)
        row = ReferenceSample.from_row(1.25, table[7])
        np.testing.assert_array_equal(sample_row(row), table[7])
        assert row.t == 1.25 and row.q_d.size == ref.arms.size


def test_bad_reference_tables_are_clear_errors(base_only: Robot) -> None:
    class Broken(Reference):
        def __init__(self, table: np.ndarray) -> None:
            super().__init__(Circle((0.0, 0.0), 1.0, 1.0), ArmSinusoids.zeros(0))
            object.__setattr__(self, "_table", table)

        def table(self, t: np.ndarray) -> np.ndarray:
            return self._table  # type: ignore[attr-defined,no-any-return]

    plant = TruePlant(base_only)
    ctrl = make_controller("ctc", ReducedDynamics(base_only))
    coords = base_only.neutral_coordinates()
    rows = np.zeros((11, 7))
    rows[4, 1] = np.nan
    with pytest.raises(ParameterError, match=r"not finite at t = 0\.004 s"):
        simulate(plant, ctrl, Broken(rows), coords, duration=0.01)
    with pytest.raises(DimensionError, match=r"returned shape \(3, 7\), expected \(11, 7\)"):
        simulate(plant, ctrl, Broken(np.zeros((3, 7))), coords, duration=0.01)


# ---------------------------------------------------------------- errors and switches
def every_path(case: str, name: str, **params: Any) -> list[Any]:
    nominal = ReducedDynamics(objects(case).robot)
    base = make_controller(name, nominal, **params)
    cls = type(base)
    paths = [cls(nominal, base.params, path=p) for p in ("interpreted", "numpy")]
    if numba_available():
        paths.append(cls(nominal, base.params, path="compiled"))
    return paths


@pytest.mark.parametrize("name", NAMES)
def test_every_path_raises_the_same_errors(name: str, dual_arm: Robot) -> None:
    built = objects("case-a")
    coords, eta = built.coords0.copy(), np.zeros(dual_arm.n)
    ref = built.reference.sample(0.0)
    far = coords.copy()
    far[:2] = ref.base.pose[:2] + 40.0 * np.array([math.cos(far[2]), math.sin(far[2])])
    messages: dict[str, set[str]] = {"alpha": set(), "shape": set(), "time": set()}
    for ctrl in every_path("case-a", name, kinematic="tsai", kinematic_gains={"alpha": 0.5}):
        with pytest.raises(ParameterError, match="violates the bound") as info:
            ctrl.compute(0.0, Measurement(0.0, far, dual_arm.configuration(far), eta), ref)
        messages["alpha"].add(str(info.value))
        ctrl.reset()
        with pytest.raises(DimensionError, match="measured eta has shape") as shape:
            ctrl.compute(
                0.0, Measurement(0.0, coords, dual_arm.configuration(coords), eta[:2]), ref
            )
        messages["shape"].add(str(shape.value))
        state = Measurement(0.0, coords, dual_arm.configuration(coords), eta)
        ctrl.compute(0.5, state, ref)
        with pytest.raises(ParameterError, match="time went back") as back:
            ctrl.compute(0.1, state, ref)
        messages["time"].add(str(back.value))
    assert all(len(m) == 1 for m in messages.values()), messages


@pytest.mark.parametrize("name", NAMES)
def test_inputs_of_other_types_give_the_same_torque(name: str, dual_arm: Robot) -> None:
    """Lists and integer arrays are converted, scalar arm references broadcast (as numpy)."""
    built = objects("case-a")
    ref = built.reference.sample(0.2)
    coords = built.coords0.copy()
    q = dual_arm.configuration(coords)
    eta = np.arange(dual_arm.n, dtype=float) / 10
    other = ReferenceSample(
        ref.t,
        dataclasses.replace(ref.base, pose=list(ref.base.pose), v=2),
        ref.q_d.tolist(),
        ref.dq_d,
        np.float64(0.5),
    )
    plain = dataclasses.replace(other, q_d=ref.q_d, ddq_d=np.full(dual_arm.n - 2, 0.5))
    plain = dataclasses.replace(plain, base=dataclasses.replace(ref.base, v=2.0))
    for ctrl in every_path("case-a", name):
        a = ctrl.compute(0.2, Measurement(0.2, coords, q, list(eta)), other).tau
        ctrl.reset()
        b = ctrl.compute(0.2, Measurement(0.2, coords, q, eta), plain).tau
        assert rel_err(a, b) == 0.0, ctrl.path


def test_which_path_runs(dual_arm: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    nominal = ReducedDynamics(dual_arm)
    ctrl = make_controller("hsmnn", nominal)
    assert ctrl.path == ("compiled" if numba_available() else "interpreted")
    assert make_controller("hsmnn", nominal, path="interpreted").path == "interpreted"
    monkeypatch.setenv(PURE_PYTHON_ENV, "1")  # the default becomes "interpreted"
    assert make_controller("ctc", nominal).path == "interpreted"
    monkeypatch.delenv(PURE_PYTHON_ENV)
    with monkeypatch.context() as m:
        m.setattr(family, "_NUMBA", [False])  # as if `import numba` had failed
        assert make_controller("nn", nominal).path == "interpreted"
        with pytest.raises(PathUnavailable, match="needs numba"):
            make_controller("nn", nominal, path="compiled")

    class Custom(HSMNN):  # changes the law in _control: it declares that it has no tick
        has_tick = False

        def _control(self, dt, state, ref, kin):  # type: ignore[no-untyped-def]
            tau, extra, lyap = super()._control(dt, state, ref, kin)
            return 2.0 * tau, extra, lyap

    assert Custom(nominal).path == "numpy"
    with pytest.raises(PathUnavailable, match="has no tick"):
        Custom(nominal, path="interpreted")


def test_a_subclass_that_overrides_compute_is_called(dual_arm: Robot) -> None:
    """A subclass's own ``compute`` (with ``packed`` returning None): the simulator calls it."""

    class Halved(HSMNN):
        def compute(self, t, state, ref):  # type: ignore[no-untyped-def]
            out = super().compute(t, state, ref)
            return dataclasses.replace(out, tau=0.5 * out.tau)

        def packed(self):  # type: ignore[no-untyped-def]
            return None

    built = objects("case-a")
    nominal = ReducedDynamics(dual_arm)
    plain, halved = make_controller("hsmnn", nominal), Halved(nominal)
    assert plain.packed() is not None and halved.packed() is None
    logs = [
        simulate(
            TruePlant(built.robot), c, built.reference, built.coords0, built.eta0, duration=0.01
        )
        for c in (plain, halved)
    ]
    np.testing.assert_array_equal(logs[1].tau[0], 0.5 * logs[0].tau[0])

    class Nominal(ReducedDynamics):  # a nominal model of its own: the numpy formulas use it
        def mass(self, q: np.ndarray) -> np.ndarray:
            return 2.0 * super().mass(q)

    assert make_controller("bsc", Nominal(dual_arm), path="numpy").path == "numpy"
    # the numpy path reads and adapts the same state buffers: reset and seeds behave alike
    a, b = make_controller("hsmnn", nominal, path="interpreted"), HSMNN(nominal, path="numpy")
    for attr in ("W", "V", "m", "c", "psi", "integral", "xi"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))


@pytest.mark.parametrize("path", ["compiled", "interpreted"])
def test_reset_replays_a_run(path: str) -> None:
    if path == "compiled" and not numba_available():
        pytest.skip("numba is not installed")
    built = objects("case-b")
    ctrl = controller("case-b", "hsmnn", path)
    logs = [
        simulate(
            TruePlant(built.robot, built.events),
            ctrl,
            built.reference,
            built.coords0,
            built.eta0,
            duration=0.3,
        )
        for _ in range(2)
    ]
    assert_identical_logs(*logs)
