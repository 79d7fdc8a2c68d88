"""The kernel package: declared layouts, families, explicit paths, the public surfaces."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from example_pd import PD

from mmctrl.controllers import make_controller
from mmctrl.kernels import plant, sparse, ticks
from mmctrl.kernels.family import PathUnavailable, direct, numba_available
from mmctrl.kernels.ticks import bsc as ticks_bsc
from mmctrl.kernels.ticks import common
from mmctrl.kernels.ticks import ctc as ticks_ctc
from mmctrl.kernels.ticks import nn as ticks_nn
from mmctrl.kernels.ticks import smnn as ticks_smnn
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot
from mmctrl.plants.reduced import TruePlant
from mmctrl.signals.reference import ArmSinusoids, Line, Reference
from mmctrl.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("module, names", [(plant, plant.PLANT), (common, common.TICK)])
def test_declared_headers_match_their_slot_numbers(module: object, names: tuple[str, ...]) -> None:
    assert names[: len(sparse.SPARSE)] == sparse.SPARSE  # the sparse kernels read every layout
    assert len(set(names)) == len(names)
    for slot, name in enumerate(names):
        assert getattr(module, name, getattr(sparse, name, None)) == slot, name


@pytest.mark.parametrize("module", [ticks_ctc, ticks_bsc, ticks_nn, ticks_smnn])
def test_tick_declarations_number_their_own_slots_after_the_common_ones(module: object) -> None:
    spec = module.SPEC  # type: ignore[attr-defined]
    numbers = [*spec.out_slots.values(), *spec.state_slots.values(), *spec.scratch_slots.values()]
    assert numbers == list(range(len(common.TICK), len(common.TICK) + len(spec.header)))
    assert list(spec.out_slots) == list(spec.extras.names)
    assert list(spec.state_slots) == list(spec.states.names)
    assert list(spec.scratch_slots) == list(spec.scratch.names)
    for name in spec.entries:  # every entry point is a function of the module, in ENTRIES
        assert callable(getattr(module, name)) and name in ticks.ENTRIES
    assert spec.scalars[: len(common.SCALARS)] == common.SCALARS


def test_a_declaration_refuses_scalars_that_skip_the_common_ones() -> None:
    with pytest.raises(ValueError, match="must start with"):
        common.Spec("t", scalars=("lyapunov", "V_kin"))


@pytest.mark.parametrize("name", ["ctc", "bsc", "nn", "smnn", "hsmnn"])
def test_the_declared_slots_hold_the_segments_offsets(dual_arm: Robot, name: str) -> None:
    """The header entries of a built controller: every extra's offset in ``out`` (where its
    logged signal is read), every state's within W_X (where the Python views are)."""
    ctrl = make_controller(name, ReducedDynamics(dual_arm), path="interpreted")
    spec = type(ctrl).tick
    assert ctrl.has_tick and ctrl.tick is spec
    starts = {signal: start for signal, start, _, _ in ctrl._slots}
    for extra, slot in spec.out_slots.items():
        assert ctrl._ip[slot] == starts[extra], extra
    for state, slot in spec.state_slots.items():
        assert ctrl._ip[slot] == ctrl._states[state].start, state
    if spec.parameters:  # W_PAR holds the declared params fields in order
        stored = ctrl._view(common.W_PAR, 0, len(spec.parameters))
        assert stored.tolist() == [getattr(ctrl.params, p) for p in spec.parameters]


def run_pd(robot: Robot, path: str) -> tuple[np.ndarray, np.ndarray]:
    ctrl = PD(ReducedDynamics(robot), path=path)
    assert ctrl.path == path
    ref = Reference(Line((0.0, 0.0), 0.0, 0.5), ArmSinusoids.zeros(0))
    coords0 = robot.coordinates((0.2, -0.3, 0.1))
    log = simulate(TruePlant(robot), ctrl, ref, coords0, duration=2.0)
    return log.tau, log.signals["lyapunov"]


def test_the_contributing_example_runs_on_every_path(base_only: Robot) -> None:
    """The PD controller of CONTRIBUTING.md: its tick compiled and interpreted give the same
    log bit for bit, and its numpy formulas agree."""
    paths = ["interpreted", "numpy"] + (["compiled"] if numba_available() else [])
    runs = {path: run_pd(base_only, path) for path in paths}
    tau, lyap = runs["interpreted"]
    if "compiled" in runs:
        np.testing.assert_array_equal(runs["compiled"][0], tau)
        np.testing.assert_array_equal(runs["compiled"][1], lyap)
    np.testing.assert_allclose(runs["numpy"][0], tau, rtol=1e-9, atol=1e-9)
    assert lyap[-1] < 0.5 * lyap[0]  # the error shrinks (no model terms: it does not vanish)


def test_paths_that_cannot_run_are_refused(base_only: Robot) -> None:
    with pytest.raises(PathUnavailable, match="unknown path"):
        PD(ReducedDynamics(base_only), path="fast")


def private_imports(source: str) -> list[str]:
    """``from .x import _name`` across modules, in one file's source."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            found += [a.name for a in node.names if a.name.startswith("_") and a.name[1] != "_"]
    return found


def private_attributes(source: str) -> list[str]:
    """``obj._attr`` where ``obj`` is not ``self``, ``cls`` or a private name of the module."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_"):
            if node.attr.startswith("__"):
                continue
            owner = node.value
            if isinstance(owner, ast.Name) and (
                owner.id in ("self", "cls", "sys", "os", "etree") or owner.id.startswith("_")
            ):
                continue  # its own, or a library's (lxml's etree._Element, os._exit are public)
            if isinstance(owner, ast.Call) and ast.unparse(owner.func) == "super":
                continue
            found.append(f"{ast.unparse(owner)}.{node.attr} (line {node.lineno})")
    return found


def test_no_private_names_across_modules() -> None:
    """No module imports another's private names or reads another object's private
    attributes (``self._x`` and ``cls._x`` are the module's own)."""
    for path in sorted((ROOT / "mmctrl").rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        assert private_imports(source) == [], path
        assert private_attributes(source) == [], path


def test_shared_law_formulas_are_the_same_bits_on_floats_and_arrays() -> None:
    """The base laws' formulas written once (``common.speed_command``, ``kanayama_turn``,
    ``tsai_numerator``, ``sinc_and_derivative``): the ticks call them on floats,
    ``kinematic.py`` on arrays; each array entry must be the float call's result."""
    rng = np.random.default_rng(13)
    cols = rng.uniform(-2.0, 2.0, (17, 50))
    for fn in (common.speed_command, common.kanayama_turn, common.tsai_numerator):
        size = fn.__code__.co_argcount
        on_arrays = np.array(fn(*cols[:size]))
        on_floats = np.array([fn(*col) for col in cols[:size].T.tolist()]).T
        np.testing.assert_array_equal(on_arrays, on_floats, err_msg=fn.__name__)
    # just below the limit the series is the closed form of sin(x)/x and its derivative
    x = common.SERIES_LIMIT * (1.0 - 1e-9)
    closed = (np.sin(x) / x, (x * np.cos(x) - np.sin(x)) / x**2)
    np.testing.assert_allclose(common.sinc_and_derivative(x), closed, rtol=1e-9, atol=1e-11)
    assert common.sinc_and_derivative(0.0) == (1.0, 0.0)
    x = 0.7
    s, c = math.sin(x), math.cos(x)
    assert common.sinc_and_derivative(x) == (s / x, (x * c - s) / (x * x))


def test_a_tick_status_raises_the_numpy_paths_exception(base_only: Robot) -> None:
    pd = PD(ReducedDynamics(base_only), path="interpreted")
    out = np.zeros(pd._out_size)
    pd._check_status(common.OK, out)  # nothing
    with pytest.raises(np.linalg.LinAlgError, match="Singular"):
        pd._check_status(common.SINGULAR, out)


@pytest.mark.skipif(not numba_available(), reason="numba does not import")
def test_the_listed_shared_kernels_are_compiled_inlined_and_the_others_are_not() -> None:
    # matvec called across modules costs the RK4 step a reference count per array; inlined
    # by numba it runs as written in its caller (the same bits: test_pinned_metrics)
    assert sparse.INLINE and all(callable(getattr(sparse, name)) for name in sparse.INLINE)
    space = plant.FAMILY.compiled().rk4_first.py_func.__globals__
    for name in ("matvec", "lift", "project", "cholesky_solve", "all_finite"):
        expected = "always" if name in sparse.INLINE else "never"
        assert space[name].targetoptions["inline"] == expected, name
    assert space["_set_inputs"].targetoptions["inline"] == "never"


def test_direct_hands_back_plain_functions_and_the_compiled_entry_for_the_types_given(
    base_only: Robot,
) -> None:
    def add_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> int:
        for i in range(a.shape[0]):
            out[i] = a[i] + b[i]
        return a.shape[0]

    assert direct(add_into, np.zeros(2), np.zeros(2), np.zeros(2)) is add_into
    if not numba_available():
        return
    stepper = TruePlant(base_only, path="compiled").shared_stepper()
    assert stepper is not None
    stepper.load(np.array([0.1, -0.2, 0.3, 0.5, -0.5]), np.array([0.4, -0.1]))
    dyn, pack = stepper.plant.dynamics, stepper.pack
    M = pin.crba(dyn.model, dyn.data, pack.q)
    b = pin.nonLinearEffects(dyn.model, dyn.data, pack.q, pack.v)
    kern = stepper.kern.rk4_stage
    entry = direct(kern, 1, M, b, pack.ip, pack.w)
    assert entry is not kern and not hasattr(entry, "overloads")  # not the dispatcher
    w_entry, w_kern = pack.w.copy(), pack.w.copy()
    assert entry(1, M, b, pack.ip.copy(), w_entry) == kern(1, M, b, pack.ip.copy(), w_kern)
    assert np.array_equal(w_entry, w_kern, equal_nan=True)


def test_the_cache_stamp_changes_with_any_source_it_covers(tmp_path: Path) -> None:
    """numba checks a cached kernel against its own file only; the cache folder's stamp
    covers every kernel source, so an edit to one (sparse.py, a tick's slot numbers in
    common.py) gives every kernel that inlines or reads it a fresh cache."""
    from mmctrl.kernels import family

    files = [tmp_path / "sparse.py", tmp_path / "ctc.py"]
    for f in files:
        f.write_text("x = 1\n", encoding="utf-8")
    before = family.source_stamp(files)
    assert family.source_stamp(files[::-1]) == before  # the order of the list is not stamped
    files[0].write_text("x = 2\n", encoding="utf-8")
    assert family.source_stamp(files) != before
    files[0].write_text("x = 1\n", encoding="utf-8")
    assert family.source_stamp(files) == before  # contents, not modification times


@pytest.mark.needs_numba
def test_compiled_kernels_are_cached_under_the_stamped_folder() -> None:
    from mmctrl.kernels import family

    kernels = ticks.FAMILY.compiled()
    folder = family.cache_folder(ticks_ctc)
    stamp = family.source_stamp(sorted(Path(family.__file__).parent.rglob("*.py")))
    assert folder.name == f"mmctrl-{stamp}"  # every file of mmctrl/kernels/, sparse.py too
    assert family.cache_folder(sparse) == folder
    for name in ("ctc_torque", "smnn_tick"):
        assert Path(getattr(kernels, name).stats.cache_path).is_relative_to(folder)


def test_prune_caches_removes_old_sources_caches_only(tmp_path: Path) -> None:
    """The caches of earlier kernel sources go (each edit of the sources starts a folder of
    about 4 MB); the current sources' folder, the ``keep`` most recent others, folders
    written within the grace period and anything not named ``mmctrl-*`` stay."""
    import os

    from mmctrl.kernels.family import _kernel_sources, prune_caches, source_stamp

    now = 1e9
    current = tmp_path / f"mmctrl-{source_stamp(_kernel_sources())}"
    ages = {"a": 10, "b": 20, "c": 30, "d": 40, "e": 0.5}  # days
    for name, days in {**ages, "current": 100}.items():
        folder = current if name == "current" else tmp_path / f"mmctrl-{name * 16}"
        (folder / "k").mkdir(parents=True)
        (folder / "k" / "x.nbc").write_bytes(b"0" * 10)
        os.utime(folder, (now - days * 86400, now - days * 86400))
    (tmp_path / "sparse.project-81.py311.nbi").write_bytes(b"")  # numba's own: kept
    removed = prune_caches(keep=2, grace_s=86400.0, now=now, base=tmp_path)
    assert sorted(p.name for p in removed) == [f"mmctrl-{c * 16}" for c in "bcd"]
    left = sorted(p.name for p in tmp_path.iterdir())
    assert current.name in left  # 100 days old, but the current sources' folder
    assert {f"mmctrl-{c * 16}" for c in "ae"} <= set(left)  # the two newest others
    assert "sparse.project-81.py311.nbi" in left
    removed = prune_caches(keep=0, grace_s=86400.0, now=now, base=tmp_path)
    assert [p.name for p in removed] == [f"mmctrl-{'a' * 16}"]  # e: written half a day ago
    assert len(prune_caches(keep=0, grace_s=0.0, now=now, base=tmp_path)) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        current.name,
        "sparse.project-81.py311.nbi",
    ]
