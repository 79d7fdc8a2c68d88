"""The first-run compile notice and progress bars that start after compilation."""

from __future__ import annotations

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


def _in_fake_numba_compiler(seconds: float, *, module_body: bool = False) -> None:
    """Sleep in a function of a file named like numba's compiler (or in its module body,
    as while the module is imported)."""
    body = f"time.sleep({seconds})"
    text = (
        f"import time\n{body}\n"
        if module_body
        else f"import time\ndef compile_extra():\n    {body}\ncompile_extra()\n"
    )
    exec(compile(text, os.path.join("x", progress._COMPILER), "exec"), {})


def test_notice_printed_once_while_numba_compiles():
    out = io.StringIO()
    with progress.compile_notice(stream=out, poll=0.02):
        _in_fake_numba_compiler(0.3)
    with progress.compile_notice(stream=out, poll=0.02):
        _in_fake_numba_compiler(0.3)
    assert out.getvalue() == progress.COMPILE_NOTICE + "\n"


def test_no_notice_when_nothing_compiles_or_when_disabled():
    out = io.StringIO()
    with progress.compile_notice(stream=out, poll=0.02):
        time.sleep(0.2)  # slow, but not in numba's compiler (e.g. a warm cache, pure Python)
    with progress.compile_notice(False, stream=out, poll=0.02):
        _in_fake_numba_compiler(0.2)
    assert out.getvalue() == ""


def test_no_notice_while_numbas_compiler_module_is_only_imported():
    """A warm run imports numba.core.compiler when it loads the first cached kernel; on a
    loaded machine the import is slow enough to be seen, and is no compilation."""
    out = io.StringIO()
    with progress.compile_notice(stream=out, poll=0.02):
        _in_fake_numba_compiler(0.2, module_body=True)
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


def test_no_notice_on_a_warm_cache(tmp_path):
    """Run a short CLI run twice: the second loads the kernels and must not say compiling."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "mmctrl.cli", "run", "case-b", "--controller", "ctc"]
    cmd += ["--duration", "0.01", "--no-figures", "--out", str(tmp_path)]
    for _ in range(2):
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    assert progress.COMPILE_NOTICE not in done.stderr
