"""The first-run compile notice and progress bars that start after compilation."""

from __future__ import annotations

import importlib.util
import io
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mmctrl.cli import progress

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _fresh_notice(monkeypatch):
    monkeypatch.setattr(progress, "_printed", progress.threading.Event())


def _kernel_module(folder: Path, name: str):
    """A fresh module with one plain function ``f`` (compiled by the tests)."""
    path = folder / f"{name}.py"
    path.write_text("def f(x):\n    return x + 1.0\n", encoding="utf-8")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.needs_numba
def test_notice_printed_once_while_numba_compiles(tmp_path):
    from numba import njit

    module = _kernel_module(tmp_path, "notice_once")
    out = io.StringIO()
    with progress.compile_notice(stream=out):
        njit(module.f)(1.0)
    with progress.compile_notice(stream=out):
        njit(module.f)(2.0)  # a second compilation: no second notice
    assert out.getvalue() == progress.COMPILE_NOTICE + "\n"


@pytest.mark.needs_numba
def test_no_notice_when_nothing_compiles_or_when_disabled(tmp_path):
    from numba import njit

    module = _kernel_module(tmp_path, "notice_disabled")
    out = io.StringIO()
    with progress.compile_notice(stream=out):
        time.sleep(0.2)  # slow, but not compiling (e.g. a warm cache, pure Python)
    with progress.compile_notice(False, stream=out):
        njit(module.f)(1.0)
    assert out.getvalue() == ""


@pytest.mark.needs_numba
def test_no_notice_while_a_kernel_loads_slowly_from_the_cache(tmp_path, monkeypatch):
    """Loading a cached kernel runs numba's CompileResult._rebuild (in numba's compiler
    module); on a loaded machine that takes long enough to be seen, and is no compilation
    (the cause of the notice on warm runs under load)."""
    from numba import njit
    from numba.core import config
    from numba.core.registry import cpu_target

    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "cache"))
    module = _kernel_module(tmp_path, "notice_cached")
    njit(cache=True)(module.f)(1.0)  # compiled and cached
    codegen = type(cpu_target.target_context.codegen())
    unserialize = codegen.unserialize_library

    def slow_unserialize(self, *args, **kwargs):  # called by CompileResult._rebuild
        time.sleep(0.6)  # a loaded machine
        return unserialize(self, *args, **kwargs)

    monkeypatch.setattr(codegen, "unserialize_library", slow_unserialize)
    out = io.StringIO()
    loaded = njit(cache=True)(module.f)
    with progress.compile_notice(stream=out):
        assert loaded(1.0) == 2.0
    assert sum(loaded.stats.cache_hits.values()) == 1 and not loaded.stats.cache_misses
    assert out.getvalue() == ""


class _Bar:
    made: list[_Bar] = []

    def __init__(self, **kwargs):
        self.kwargs, self.n, self.closed = kwargs, kwargs.get("initial", 0), False
        self.created = time.perf_counter()
        _Bar.made.append(self)

    def update(self, d):
        self.n += d

    def close(self):
        self.closed = True


def test_bar_opens_after_the_first_control_period():
    _Bar.made = []
    update = progress.progress_factory(True, bar=_Bar)("hsmnn", 300)
    update(0, 300)  # tick 0: the plant's kernels still have to compile
    assert _Bar.made == []
    time.sleep(0.05)  # "compiling"
    before = time.perf_counter()
    for k in range(1, 301):
        update(k, 300)
    (bar,) = _Bar.made
    assert bar.created >= before and bar.kwargs["initial"] == 1 and bar.kwargs["total"] == 300
    assert bar.n == 300 and bar.closed
    assert progress.progress_factory(False) is None


#: run mmctrl's CLI and print, last, how many signatures numba compiled meanwhile
_COUNTING = """
import sys
from numba.core import event
compiled = []
class Count(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Count())
from mmctrl.cli import main
code = main(sys.argv[1:])
print("compiled:", ",".join(compiled))
sys.exit(code)
"""


@pytest.mark.needs_numba
def test_no_compilation_after_warmup(tmp_path):
    """``mmctrl warmup``, then in a second process a scenario it did not run (another robot,
    controller, actuator and sensor features, the command filter): no compile notice, and
    numba compiles nothing."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("MMCTRL_PURE_PYTHON", None)
    warm = [sys.executable, "-m", "mmctrl.cli", "warmup"]
    done = subprocess.run(warm, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    cmd = [sys.executable, "-c", _COUNTING, "run", "case-a", "--controller", "hsmnn"]
    cmd += ["--duration", "0.01", "--no-figures", "--out", str(tmp_path)]
    for item in (
        "plant.actuators.limits=urdf",
        "plant.actuators.latency=2",
        "plant.actuators.lag=0.005",
        "plant.sensors.noise.eta=0.01",
        "plant.sensors.encoder_counts.arms=65536",
        "command_filter=true",  # the command filter's path through the same ticks
    ):
        cmd += ["--set", item]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert progress.COMPILE_NOTICE not in done.stderr
    assert done.stdout.splitlines()[-1] == "compiled: "
