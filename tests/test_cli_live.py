"""``mmctrl run --live``: a meshcat server on 127.0.0.1 only, gone when the run ends."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import pytest

psutil = pytest.importorskip("psutil")


def _server_processes() -> list[psutil.Process]:
    found = []
    for proc in psutil.process_iter(["cmdline"]):
        cmd = " ".join(proc.info.get("cmdline") or [])
        if "mmctrl.viz._server" in cmd:
            found.append(proc)
    return found


def test_live_run_serves_on_loopback_and_cleans_up(tmp_path) -> None:  # type: ignore[no-untyped-def]
    before = {p.pid for p in _server_processes()}
    run = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mmctrl.cli",
            "run",
            "case-b",
            "--controller",
            "ctc",
            "--duration",
            "4",
            "--live",
            "--realtime",
            "1",
            "--port",
            "7310",
            "--out",
            str(tmp_path / "out"),
            "--quiet",
            "--no-figures",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert run.stderr is not None
        line = run.stderr.readline()
        match = re.search(r"http://127\.0\.0\.1:(\d+)/static/", line)
        assert match, line
        port = int(match.group(1))
        time.sleep(0.5)
        servers = [p for p in _server_processes() if p.pid not in before]
        assert servers, "no meshcat server process found while the run is live"
        listening = [
            c
            for p in servers
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert listening and all(c.laddr.ip == "127.0.0.1" for c in listening), listening
        assert port in {c.laddr.port for c in listening}
        out, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, err
    assert "ctc" in out
    time.sleep(0.5)
    assert not [p for p in _server_processes() if p.pid not in before and p.is_running()]
    assert not _port_listened(port)


def _port_listened(port: int) -> bool:
    return any(
        c.status == psutil.CONN_LISTEN and c.laddr and c.laddr.port == port
        for c in psutil.net_connections(kind="inet")
    )


def test_no_browser_within_the_wait_is_one_line_and_exit_2(tmp_path) -> None:  # type: ignore[no-untyped-def]
    before = {p.pid for p in _server_processes()}
    start = time.monotonic()
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "mmctrl.cli",
            "run",
            "case-b",
            "--controller",
            "ctc",
            "--duration",
            "0.5",
            "--live",
            "--wait-for-browser",
            "2",
            "--port",
            "0",
            "--out",
            str(tmp_path / "out"),
            "--quiet",
            "--no-figures",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert "Traceback" not in run.stderr
    assert len(lines) == 2, lines  # where to look, then the one-line error
    match = re.search(r"http://127\.0\.0\.1:(\d+)/static/", lines[0])
    assert match, lines
    assert lines[1].startswith("mmctrl: error: --live: no browser opened"), lines
    assert "2.0 s" in lines[1]
    assert time.monotonic() - start < 60
    deadline = time.monotonic() + 10.0  # a loaded machine may take a moment to reap
    while time.monotonic() < deadline and (
        [p for p in _server_processes() if p.pid not in before and p.is_running()]
        or _port_listened(int(match.group(1)))
    ):
        time.sleep(0.2)
    assert not [p for p in _server_processes() if p.pid not in before and p.is_running()]
    assert not _port_listened(int(match.group(1)))
    out = tmp_path / "out"
    # no results: at most the folder's lock file (mmctrl's bookkeeping) is there
    assert not out.exists() or {p.name for p in out.iterdir()} <= {".lock"}
