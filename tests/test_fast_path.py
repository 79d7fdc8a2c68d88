"""The plant's three paths: compiled (numba kernels), interpreted (the same functions run
by CPython) and numpy (the numpy/SciPy formulas, the specification).

Compiled and interpreted paths must agree bit for bit (same operations in the same order);
both must agree with the numpy formulas to 1e-12 per evaluation and step, and to 1e-9
over simulations.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mmctrl.kernels import family
from mmctrl.kernels.family import PURE_PYTHON_ENV, PathUnavailable, default_path, numba_available
from mmctrl.model.dynamics import ReducedDynamics, make_pack, plant_kernel_set
from mmctrl.model.robot import Robot, load_robot
from mmctrl.plants.reduced import TruePlant, UncertaintyEvent, rk4_step
from mmctrl.signals.log import SimulationLog
from mmctrl.signals.reference import ArmSinusoids, Circle, Reference
from mmctrl.sim.simulate import OpenLoop, simulate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_forced_pure_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(PURE_PYTHON_ENV, raising=False)


needs_numba = pytest.mark.skipif(
    not numba_available(),
    reason="numba is not installed: no compiled path",
)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b), initial=0.0) / max(1.0, np.max(np.abs(b), initial=0.0)))


def random_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    coords = rng.uniform(-3.0, 3.0, robot.nv)
    eta = rng.normal(0.0, 1.5, robot.n)
    tau = rng.normal(0.0, 20.0, robot.n)
    return coords, robot.configuration(coords), eta, tau


def still(robot: Robot) -> Reference:
    return Reference(Circle((0.0, 0.0), 1.0, 1.0), ArmSinusoids.zeros(len(robot.arm_joints)))


def start(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    joints = {name: 0.5 - 0.4 * i for i, name in enumerate(robot.arm_joints)}
    coords = robot.coordinates((0.3, -0.2, 0.2), joints)
    return coords, np.array([1.0, 0.8, *(1.0 - 0.8 * i for i in range(len(robot.arm_joints)))])


def make_plant(robot: Robot, path: str, events: tuple[UncertaintyEvent, ...] = ()) -> TruePlant:
    plant = TruePlant(robot, events, path=path)
    assert plant.path == plant.dynamics.path == path
    return plant


def run(
    robot: Robot,
    path: str,
    duration: float,
    *,
    events: tuple[UncertaintyEvent, ...] = (),
    tau: np.ndarray | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
) -> SimulationLog:
    plant = make_plant(robot, path, events)
    coords0, eta0 = start(robot)
    ctrl = OpenLoop(ReducedDynamics(robot), tau=tau)
    return simulate(
        plant, ctrl, still(robot), coords0, eta0, duration=duration, dt=dt, substeps=substeps
    )


@needs_numba
@pytest.mark.parametrize("name", ["dual_arm", "base_only"])
def test_reduced_terms_agree_on_random_states(name: str, request: pytest.FixtureRequest) -> None:
    robot: Robot = request.getfixturevalue(name)
    fast, pure = ReducedDynamics(robot, path="compiled"), ReducedDynamics(robot, path="numpy")
    twin = ReducedDynamics(robot, path="interpreted")
    assert (fast.path, twin.path, pure.path) == ("compiled", "interpreted", "numpy")
    rng = np.random.default_rng(7)
    for _ in range(25):
        _, q, eta, _ = random_state(robot, rng)
        Mbar = fast.mass(q)
        assert np.array_equal(Mbar, Mbar.T)
        assert np.array_equal(Mbar, twin.mass(q))
        assert np.array_equal(fast.coriolis(q, eta), twin.coriolis(q, eta))
        assert rel_err(Mbar, pure.mass(q)) <= 1e-12
        assert rel_err(fast.bias(q, eta), pure.bias(q, eta)) <= 1e-12
        assert rel_err(fast.gravity(q), pure.gravity(q)) <= 1e-12
        assert rel_err(fast.coriolis(q, eta), pure.coriolis(q, eta)) <= 1e-12
        assert rel_err(fast.velocity(eta), pure.velocity(eta)) <= 1e-12
        for a, b in zip(fast.mass_and_bias(q, eta), pure.mass_and_bias(q, eta)):
            assert rel_err(a, b) <= 1e-12
        ft, pt = fast.terms(q, eta), pure.terms(q, eta)
        for field in ("Mbar", "Cbar", "Gbar", "Bbar"):
            assert rel_err(getattr(ft, field), getattr(pt, field)) <= 1e-12
        assert fast.kinetic_energy(q, eta) == pytest.approx(pure.kinetic_energy(q, eta), rel=1e-12)


@needs_numba
@pytest.mark.parametrize("name", ["dual_arm", "base_only"])
def test_accelerations_and_steps_agree_on_random_states(
    name: str, request: pytest.FixtureRequest
) -> None:
    robot: Robot = request.getfixturevalue(name)
    n = robot.n
    event = UncertaintyEvent(
        0.0,
        link_mass={"base_link": 12.0},
        friction=[3.0] * n,
        disturbance=list(np.linspace(-4, 4, n)),
    )
    fast, pure = make_plant(robot, "compiled", (event,)), make_plant(robot, "interpreted", (event,))
    spec = make_plant(robot, "numpy", (event,))
    rng = np.random.default_rng(11)
    for applied in (False, True):
        if applied:
            for plant in (fast, pure, spec):
                plant.advance_to(0.0)
        for _ in range(25):
            coords, q, eta, tau = random_state(robot, rng)
            assert rel_err(fast.acceleration(q, eta, tau), pure.acceleration(q, eta, tau)) <= 1e-12
            (fc, fe), (pc, pe) = (
                fast.derivatives(coords, eta, tau),
                pure.derivatives(coords, eta, tau),
            )
            assert rel_err(fc, pc) <= 1e-12 and rel_err(fe, pe) <= 1e-12
            (fc, fe), (pc, pe), (sc, se) = (
                rk4_step(p, coords, eta, tau, 1e-3) for p in (fast, pure, spec)
            )
            assert np.array_equal(fc, pc) and np.array_equal(fe, pe)  # compiled, interpreted
            assert rel_err(fc, sc) <= 1e-12 and rel_err(fe, se) <= 1e-12  # numpy
            # inputs the kernels do not take (lists) go through the numpy formulas
            by_list = fast.acceleration(q, list(eta), list(tau))  # type: ignore[arg-type]
            assert rel_err(by_list, pure.acceleration(q, eta, tau)) <= 1e-12


@needs_numba
@pytest.mark.parametrize("name", ["dual_arm", "base_only"])
def test_passive_simulation_logs_agree(name: str, request: pytest.FixtureRequest) -> None:
    """A 2 s passive run at 1 ms with RK4: compiled and interpreted paths give the same log bit for
    bit, the numpy path agrees to 1e-9."""
    robot: Robot = request.getfixturevalue(name)
    fast, pure, spec = (run(robot, path, 2.0) for path in ("compiled", "interpreted", "numpy"))
    assert len(fast) == len(pure) == len(spec) == 2001
    for field in ("t", "coords", "eta", "tau", "ref_pose", "ref_velocity", "q_d", "dq_d"):
        assert np.array_equal(getattr(fast, field), getattr(pure, field)), field
        assert rel_err(getattr(fast, field), getattr(spec, field)) <= 1e-9, field
    assert fast.meta == pure.meta == spec.meta


@needs_numba
def test_driven_simulation_with_events_and_substeps_agrees(base_only: Robot) -> None:
    events = (
        UncertaintyEvent(0.3, link_mass={"base_link": 5.0}, link_inertia={"base_link": 2.0}),
        UncertaintyEvent(0.6, friction=[2.0, 1.0], disturbance=[-3.0, 4.0]),
    )
    fast, pure, spec = (
        run(base_only, path, 1.0, events=events, tau=np.array([1.5, -0.5]), dt=2e-3, substeps=3)
        for path in ("compiled", "interpreted", "numpy")
    )
    assert np.array_equal(fast.coords, pure.coords) and np.array_equal(fast.eta, pure.eta)
    assert rel_err(fast.coords, spec.coords) <= 1e-9 and rel_err(fast.eta, spec.eta) <= 1e-9


@needs_numba
def test_both_paths_raise_the_same_errors(dual_arm: Robot) -> None:
    coords, eta = start(dual_arm)
    q = dual_arm.configuration(coords)
    tau = np.zeros(dual_arm.n)
    messages, step_messages = [], []
    for path in ("compiled", "interpreted", "numpy"):
        plant = make_plant(dual_arm, path)
        inertia = plant.model.inertias[1]
        inertia.mass = -1e3  # a reduced inertia that is not positive definite
        plant.model.inertias[1] = inertia
        with pytest.raises(np.linalg.LinAlgError, match="leading minor") as info:
            plant.acceleration(q, eta, tau)
        messages.append(str(info.value))
        with pytest.raises(np.linalg.LinAlgError, match="leading minor") as info:
            rk4_step(plant, coords, eta, tau, 1e-3)
        step_messages.append(str(info.value))
        plant.reset()
        with pytest.raises(ValueError, match="infs or NaNs"):
            plant.acceleration(q, np.full(dual_arm.n, np.nan), tau)
        with pytest.raises(ValueError):
            plant.dynamics.bias(q, np.zeros(3))  # wrong size
        with pytest.raises(ValueError):
            plant.dynamics.mass(q[:5])
    assert len(set(messages)) == 1 and len(set(step_messages)) == 1


def test_overridden_plant_methods_run_on_the_numpy_path(base_only: Robot) -> None:
    """A subclass's acceleration is used on the numpy path (the kernel paths do not call it)."""

    class Braked(TruePlant):
        def acceleration(self, q: np.ndarray, eta: np.ndarray, tau: np.ndarray) -> np.ndarray:
            return super().acceleration(q, eta, tau) - 2.0 * eta

    plant = Braked(base_only, path="numpy")
    assert plant.shared_stepper() is None
    coords0, eta0 = start(base_only)
    log = simulate(
        plant, OpenLoop(ReducedDynamics(base_only)), still(base_only), coords0, eta0, duration=0.5
    )
    assert log.eta[-1, 0] < 0.5 * log.eta[0, 0]  # the brake acted


@needs_numba
def test_configuration_kernel_and_out_argument(dual_arm: Robot) -> None:
    rng = np.random.default_rng(3)
    kernels = plant_kernel_set("compiled")
    dyn = ReducedDynamics(dual_arm)
    pack = make_pack(dual_arm, dyn.S, dyn.Bbar)
    out = np.empty(dual_arm.nq)
    for _ in range(20):
        coords = rng.uniform(-50.0, 50.0, dual_arm.nv)
        q = dual_arm.configuration(coords)
        assert dual_arm.configuration(coords, out=out) is out and np.array_equal(out, q)
        kernels.configure(coords, out, pack.ip)
        assert np.allclose(out, q, rtol=0.0, atol=1e-15)


def test_paths_are_explicit(dual_arm: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    assert ReducedDynamics(dual_arm, path="numpy").path == "numpy"
    assert TruePlant(dual_arm, path="interpreted").dynamics.path == "interpreted"
    monkeypatch.setenv(PURE_PYTHON_ENV, "1")  # makes the default "interpreted"
    assert default_path() == "interpreted"
    assert TruePlant(dual_arm).path == "interpreted"
    if numba_available():  # an explicit "compiled" still compiles
        assert ReducedDynamics(dual_arm, path="compiled").path == "compiled"
    monkeypatch.setenv(PURE_PYTHON_ENV, "0")
    expected = "compiled" if numba_available() else "interpreted"
    assert ReducedDynamics(dual_arm).path == TruePlant(dual_arm).path == expected
    with pytest.raises(PathUnavailable, match="unknown path 'fast'"):
        TruePlant(dual_arm, path="fast")


def test_numba_missing_in_process(base_only: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without numba the default is the interpreted path and "compiled" is refused."""
    monkeypatch.setattr(family, "_NUMBA", [False])  # as if `import numba` had failed
    with pytest.raises(PathUnavailable, match="needs numba"):
        TruePlant(base_only, path="compiled")
    assert TruePlant(base_only).path == "interpreted"
    log = run(base_only, "interpreted", 0.2)
    assert log.status == "ok" and np.all(np.isfinite(log.eta))


def test_numba_missing_in_a_fresh_interpreter() -> None:
    """``import numba`` failing: mmctrl imports, runs the reference path, same numbers."""
    script = textwrap.dedent(
        """
        import json, sys
        sys.modules["numba"] = None  # any `import numba` now raises ImportError
        import numpy as np
        from mmctrl.kernels.family import PathUnavailable
        from mmctrl.plants.reduced import TruePlant, rk4_step
        from mmctrl.model.robot import load_robot
        robot = load_robot("diff-drive-base", visuals=False)
        plant = TruePlant(robot)
        assert plant.path == plant.dynamics.path == "interpreted"
        try:
            TruePlant(robot, path="compiled")
        except PathUnavailable:
            pass
        else:
            raise AssertionError("the compiled path without numba")
        coords0 = robot.coordinates((1.0, 2.0, 0.3))
        coords, eta = rk4_step(plant, coords0, np.array([1.0, 0.5]), np.ones(2), 1e-3)
        print(json.dumps([coords.tolist(), eta.tolist()]))
        """
    )
    env = {k: v for k, v in os.environ.items() if k != PURE_PYTHON_ENV}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120
    )
    assert done.returncode == 0, done.stderr
    coords, eta = json.loads(done.stdout.strip().splitlines()[-1])
    robot = load_robot("diff-drive-base", visuals=False)
    plant = TruePlant(robot, path="interpreted")
    coords0 = robot.coordinates((1.0, 2.0, 0.3))
    ref_coords, ref_eta = rk4_step(plant, coords0, np.array([1.0, 0.5]), np.ones(2), 1e-3)
    assert np.array_equal(coords, ref_coords) and np.array_equal(eta, ref_eta)
