"""The figures are drawn in a worker process while the command goes on (issue 27: ``run``
with figures within 1.5x of ``--no-figures``), and nothing about the files changes: the
same names and bytes, written atomically by the command; the worker never outlives the
command (SIGKILL, Ctrl-C) and leaves no file of its own.

Each test here is one short command in a subprocess (a process of its own is what the
worker needs: a fork of a single-threaded command)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the figures' worker is forked on Linux only"
)

RUN = ["run", "case-b", "--controller", "ctc", "--quiet", "--force"]

#: runs ``mmctrl`` (argv[2:]) in this process; prints whether matplotlib was imported here
#: and the worker's pid (``render`` set to ``fail``: the worker's drawing raises)
SCRIPT = """
import json, sys
from mmctrl.reports import figure_worker
pids = []
start = figure_worker.FigureDrawer._start
def spy(self):
    start(self)
    pids.append(self.worker_pid)
figure_worker.FigureDrawer._start = spy
if sys.argv[1] == "fail":
    from mmctrl.reports import plotting
    def fail(results, files=None):
        raise RuntimeError("a bug in a figure")
    plotting.render_figures = fail  # the fork inherits it: the worker's drawing fails
from mmctrl.cli import main
code = main(sys.argv[2:])
print(json.dumps({"code": code, "pids": pids, "matplotlib": "matplotlib" in sys.modules}))
"""


def _script(mode: str, argv: list[str]) -> dict[str, object]:
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, mode, *argv],
        capture_output=True,
        text=True,
        timeout=300,
        env={k: v for k, v in os.environ.items() if k != "MMCTRL_FIGURE_WORKER"},
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _pngs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.png"))}


def test_run_draws_its_figures_in_a_worker_the_same_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The command forks a worker, never imports matplotlib itself, and writes the bytes
    the command's own drawing writes (``MMCTRL_FIGURE_WORKER=0``), listed in its manifest."""
    from mmctrl.cli import main

    argv = [*RUN, "--duration", "0.2"]
    seen = _script("draw", [*argv, "--out", str(tmp_path / "worker")])
    assert seen["code"] == 0 and len(seen["pids"]) == 1 and seen["pids"][0] is not None  # type: ignore[arg-type]
    assert seen["matplotlib"] is False
    assert not psutil.pid_exists(seen["pids"][0])  # type: ignore[index]
    monkeypatch.setenv("MMCTRL_FIGURE_WORKER", "0")
    assert main([*argv, "--out", str(tmp_path / "here")]) == 0
    worker, here = _pngs(tmp_path / "worker"), _pngs(tmp_path / "here")
    # one controller: no performance comparison
    assert set(worker) == {f"{k}.png" for k in ("xy", "sse", "effort", "errors",
                                                "velocities", "torques")}  # fmt: skip
    assert worker == here
    listed = json.loads((tmp_path / "worker" / ".mmctrl-manifest.json").read_text())["files"]
    assert set(worker) <= set(listed)
    assert not [p for p in (tmp_path / "worker").iterdir() if ".tmp-" in p.name]


def test_a_failing_worker_leaves_the_drawing_to_the_command(tmp_path: Path) -> None:
    """The worker's drawing raises: the command draws the figures itself (a bug in a
    figure would raise there, one line), and writes every one."""
    seen = _script("fail", [*RUN, "--duration", "0.1", "--out", str(tmp_path)])
    assert seen["code"] == 0 and seen["pids"] and seen["matplotlib"] is True
    assert len(_pngs(tmp_path)) == 6  # one controller: no performance figure


def _worker_of(proc: subprocess.Popen[bytes], timeout: float = 60.0) -> psutil.Process:
    parent = psutil.Process(proc.pid)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        children = parent.children()
        if children:
            return children[0]
        time.sleep(0.01)
    raise AssertionError("no figure worker appeared")


def _gone(worker: psutil.Process, timeout: float = 10.0) -> bool:
    _, alive = psutil.wait_procs([worker], timeout=timeout)
    return not alive


def _complete_pngs(folder: Path) -> None:
    for path in folder.glob("*.png"):  # a file under its name is complete
        data = path.read_bytes()
        assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82"), path


@pytest.mark.parametrize("when", ["simulating", "drawing"])
def test_a_sigkilled_run_leaves_no_worker_and_no_half_figure(tmp_path: Path, when: str) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mmctrl.cli", *RUN, "--duration", "1", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    helpers: list[psutil.Process] = []
    try:
        worker = _worker_of(proc)
        if when == "drawing":  # the results were handed over: metrics.json follows the logs
            deadline = time.monotonic() + 120
            while not (out / "metrics.json").exists() and time.monotonic() < deadline:
                time.sleep(0.005)
            deadline = time.monotonic() + 30  # the worker's helper, drawing with it
            while not helpers and time.monotonic() < deadline and proc.poll() is None:
                with contextlib.suppress(psutil.Error):
                    helpers = worker.children()
                time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert _gone(worker), "the figure worker outlived the killed command"
    if when == "drawing":
        assert helpers, "no helper seen drawing"
        assert all(_gone(h) for h in helpers), "the worker's helper outlived the command"
    _complete_pngs(out)


@pytest.mark.parametrize("when", ["simulating", "drawing"])
def test_ctrl_c_stops_the_worker_with_the_command(tmp_path: Path, when: str) -> None:
    """SIGINT to the whole process group, as a terminal sends it: the command ends with 130
    and its one line, the worker (which ignores it) is stopped with it, no traceback;
    ``drawing``: while the command waits for its figures (its logs written)."""
    out = tmp_path / "out"
    duration = "120" if when == "simulating" else "1"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mmctrl.cli", *RUN[:-2], "--duration", duration, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group, the test's is not signalled
    )
    try:
        worker = _worker_of(proc)
        if when == "simulating":
            time.sleep(0.5)
        else:
            deadline = time.monotonic() + 120
            while not (out / "metrics.json").exists() and time.monotonic() < deadline:
                time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = err.decode()
    assert proc.returncode == 130, text
    assert "Traceback" not in text and "interrupted" in text
    assert _gone(worker)
    if when == "simulating":
        assert not list(out.glob("*.png"))  # interrupted: no figures
    _complete_pngs(out)
