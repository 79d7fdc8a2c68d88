"""Outputs are never lost, mixed or misleading (issue 11, points 4 and 5).

* every file is written atomically; a SIGKILLed ``compare`` leaves no report or replay
  older than the metrics beside it, and the next command cleans up after it;
* one ``run``/``compare`` per ``--out`` folder at a time (the second is refused, exit 2);
* a user's file, or an input of the command, is never overwritten without ``--force``;
* Ctrl-C keeps the controllers that had finished and marks the rest ``interrupted`` (130);
* a diverged run is not scored: ``null`` in JSON, "—" in tables, claims on it read
  ``not comparable (...)``, and the command exits with 3.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from mmctrl.cli import main
from mmctrl.outputs import MANIFEST, atomic_path
from mmctrl.report import MISSING

DIVERGE = ["--set", "uncertainty.0.time=0", "--set", "uncertainty.0.disturbance=[-1e9, 1e9]"]
FAST = ["--no-figures", "--quiet"]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "mmctrl.cli", *args]


def _one_line_error(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("mmctrl: error: ") and "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------ atomic files


def test_atomic_path_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "a.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".txt"
        tmp.write_text("new")
    assert target.read_text() == "new"


@pytest.mark.parametrize("when", ["first change", "new metrics"])
def test_sigkill_during_compare_leaves_no_report_older_than_the_metrics(
    tmp_path: Path, when: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    base = ["compare", "case-b", "--controllers", "ctc,hsmnn", "--out", str(out), "--no-studies"]
    replay = ["--replay", str(out / "replay.html"), "--fps", "5"]
    assert main([*base, *FAST, *replay, "--duration", "0.1"]) == 0
    capsys.readouterr()
    old = time.time() - 1000
    for f in out.iterdir():
        os.utime(f, (old, old))
    names = ("report.md", "report.html", "replay.html")
    first = {n: (out / n).stat().st_mtime_ns for n in (*names, "metrics.json")}

    proc = subprocess.Popen(
        _cli(*base, *FAST, *replay, "--duration", "2"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            now = {n: _mtime(out / n) for n in first}
            if when == "first change" and now != first:
                break
            if when == "new metrics" and now["metrics.json"] not in (None, first["metrics.json"]):
                break
            time.sleep(0.002)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    assert proc.returncode == -signal.SIGKILL  # killed while writing, not after it finished
    metrics = _mtime(out / "metrics.json")
    for name in names:
        t = _mtime(out / name)
        if t is not None:  # a report or replay left must be this run's, not the old one
            assert metrics is not None and t >= metrics > first["metrics.json"], name
    if metrics is None or metrics == first["metrics.json"]:
        assert all(_mtime(out / n) in (None, first[n]) for n in names)
    # the next command into the folder works (the killed run's files are mmctrl's) and
    # removes what the killed process left under temporary names
    assert main([*base, *FAST, "--duration", "0.1"]) == 0
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]
    assert not (out / "replay.html").exists()  # stale: this compare wrote no replay
    listed = json.loads((out / MANIFEST).read_text())["files"]
    assert "replay.html" not in listed and "report.md" in listed


def _mtime(path: Path) -> int | None:
    try:
        return path.stat().st_mtime_ns
    except FileNotFoundError:
        return None


# ------------------------------------------------------------------ one command per folder


def _holds_lock(pid: int, lock: Path) -> bool:
    try:
        inode = lock.stat().st_ino
        text = Path("/proc/locks").read_text()
    except OSError:
        return False
    return any(
        f" {pid} " in line and line.split()[5].endswith(f":{inode}") for line in text.splitlines()
    )


@pytest.mark.skipif(not Path("/proc/locks").exists(), reason="needs Linux /proc/locks")
def test_second_concurrent_compare_on_one_out_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["compare", "case-b", "--controllers", "ctc", "--out", str(out), "--no-studies"]
    first = subprocess.Popen(
        _cli(*args, *FAST, "--duration", "1"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not _holds_lock(first.pid, out / ".lock"):
            assert first.poll() is None and time.monotonic() < deadline, "never took the lock"
            time.sleep(0.005)
        first.send_signal(signal.SIGSTOP)  # hold it there while the second one tries
        try:
            code = main([*args, *FAST, "--duration", "0.1"])
        finally:
            first.send_signal(signal.SIGCONT)
        assert code == 2
        line = _one_line_error(capsys.readouterr().err)
        assert "another mmctrl command (run, compare or sweep) is writing to this folder" in line
        _, err = first.communicate(timeout=60)
        assert first.returncode == 0, err
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    data = json.loads((out / "metrics.json").read_text())
    assert data["duration"] == 1.0  # the first compare's results, untouched by the second


def test_run_refuses_a_folder_a_sweep_holds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.sweep.spec import locked as _locked  # the lock a sweep holds on its --out

    with _locked(tmp_path):
        code = main(["run", "case-b", "--controller", "ctc", "--out", str(tmp_path), *FAST])
    assert code == 2
    assert "is writing to this folder" in _one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "metrics.json").exists()


# ------------------------------------------------------------------ overwrite protection


def test_replay_onto_a_user_file_is_refused_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    keep = tmp_path / "keep.txt"
    keep.write_text("the user's notes\n")
    args = ["run", "case-b", "--controller", "ctc", "--duration", "0.05", *FAST]
    code = main([*args, "--out", str(tmp_path / "out"), "--replay", str(keep)])
    assert code == 2
    line = _one_line_error(capsys.readouterr().err)
    assert str(keep) in line and "--force" in line
    assert keep.read_text() == "the user's notes\n"
    assert not (tmp_path / "out" / "metrics.json").exists()  # refused before running
    code = main([*args, "--out", str(tmp_path / "out"), "--replay", str(keep), "--force"])
    assert code == 0
    assert keep.read_text().startswith("<!DOCTYPE html>")


def test_user_files_in_out_are_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "metrics.json").write_text("{}")  # not written by mmctrl
    args = ["run", "case-b", "--controller", "ctc", "--duration", "0.05", *FAST]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "metrics.json" in _one_line_error(capsys.readouterr().err)
    assert (tmp_path / "metrics.json").read_text() == "{}"


def test_replay_output_onto_its_own_input_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["run", "case-b", "--controller", "ctc", "--duration", "0.05", *FAST]
    assert main([*args, "--out", str(out)]) == 0
    log = out / "ctc.npz"
    before = log.read_bytes()
    capsys.readouterr()
    assert main(["replay", str(log), "-o", str(log)]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "input" in line and "--force" in line
    assert log.read_bytes() == before


# ------------------------------------------------------------------ Ctrl-C


def test_ctrl_c_during_compare_keeps_the_finished_controllers(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _cli(
            "compare",
            "case-b",
            "--controllers",
            "ctc,hsmnn,nn",
            "--duration",
            "40",
            "--out",
            str(out),
            "--no-studies",
            "--no-figures",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen: list[str] = []
    started = threading.Event()

    def watch() -> None:
        assert proc.stderr is not None
        while chunk := proc.stderr.read(1):
            seen.append(chunk)
            if "hsmnn" in "".join(seen[-64:]):
                started.set()
        started.set()

    reader = threading.Thread(target=watch, daemon=True)
    reader.start()
    try:
        assert started.wait(60)
        assert proc.poll() is None, "".join(seen)
        proc.send_signal(signal.SIGINT)  # hsmnn is running: ctc has finished
        proc.wait(60)
        assert proc.stdout is not None
        stdout = proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(5)
    err = "".join(seen)
    assert proc.returncode == 130, err
    assert "interrupted: wrote the results of ctc" in err and "Traceback" not in err
    data = json.loads((out / "metrics.json").read_text())["controllers"]
    assert data["ctc"]["status"] == "ok" and data["ctc"]["sse_position"] > 0
    for name in ("hsmnn", "nn"):
        assert data[name]["status"] == "interrupted"
        assert data[name]["sse_position"] is None and data[name]["effort"] is None
    assert (out / "ctc.npz").is_file() and (out / "ctc.csv").is_file()
    assert not (out / "hsmnn.npz").exists() and not (out / "report.md").exists()
    assert "interrupted" in stdout


# ------------------------------------------------------------------ divergence


def test_diverged_runs_are_not_scored_and_claims_on_them_not_judged(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["compare", "case-b", "--controllers", "ctc,hsmnn", "--duration", "0.2", *DIVERGE]
    code = main([*args, "--out", str(out), "--no-studies", *FAST, "--json"])
    assert code == 3
    data = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "metrics.json").read_text())
    for m in (data["controllers"]["ctc"], saved["controllers"]["ctc"]):
        assert m["status"] == "diverged"
        for key in ("sse_position", "sse_velocity", "effort", "final_position_error"):
            assert m[key] is None
        assert m["t_end"] == 0.0 and "beyond bounds" in m["cause"]
    claim = next(c for c in data["claims"] if c["claim"] == "hsmnn.sse_position < ctc.sse_position")
    assert claim["holds"] is None
    assert claim["verdict"].startswith("not comparable (hsmnn diverged at t = 0 s: state beyond")
    assert "; ctc diverged at t = 0 s: " in claim["verdict"]
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    assert (
        "`hsmnn.sse_position < ctc.sse_position`: not comparable (hsmnn diverged at t = 0 s" in md
    )
    # the four scored metrics and the three actuator columns
    assert f"| ctc |{f' {MISSING} |' * 7} diverged |" in md
    assert ": holds" not in md and ": **does not hold**" not in md
    assert "not comparable (hsmnn diverged at t = 0 s" in html
    assert f"<td>{MISSING}</td>" in html

    # `run` prints "—" and the cause, and exits with 3 as well
    code = main(["run", "case-b", "--controller", "ctc", "--duration", "0.2", *DIVERGE, *FAST])
    captured = capsys.readouterr()
    assert code == 3
    assert f"SSE position {MISSING:>10}" in captured.out
    assert "diverged at t = 0 s: state beyond bounds" in captured.out
    assert "diverged" in captured.err and "Traceback" not in captured.err


def test_sweep_summary_says_how_many_rows_it_skipped(tmp_path: Path) -> None:
    from mmctrl.sweep.report import summarize, summary_lines, write_report
    from mmctrl.sweep.table import METRICS

    def row(sample: int, status: str) -> dict[str, object]:
        value = 1.0 + sample if status == "ok" else None
        return {
            "sample": sample,
            "controller": "ctc",
            "status": status,
            "wall_s": 0.1,
            **dict.fromkeys(METRICS, value),  # the readings (sse_total, ...) included
        }

    rows = [row(0, "ok"), row(1, "ok"), row(2, "diverged"), row(3, "error")]
    spec = {"controllers": ["ctc"], "samples": 4, "scenario": "x", "scenario_source": "x"}
    summary = summarize(rows, spec)
    assert summary["controllers"]["ctc"]["skipped"] == 2
    assert "2 skipped (not comparable)" in summary_lines(summary)[0]
    text = write_report(summary, tmp_path).read_text()
    assert "skipped (their metrics are not comparable): ctc 2 skipped" in text


def test_claims_and_study_tables_with_unfinished_runs() -> None:
    from types import SimpleNamespace

    from mmctrl.claims import check_claims, claim_verdict
    from mmctrl.metrics import not_run
    from mmctrl.report import _study_table

    ok = {"sse_position": 1.0, "status": "ok", "t_end": 1.0, "cause": ""}
    diverged = {
        "sse_position": None,
        "status": "diverged",
        "t_end": 0.012,
        "cause": "torque [nan] is not finite",
    }
    results = {
        "a": SimpleNamespace(metrics=ok),
        "ctc": SimpleNamespace(metrics=diverged),
        "b": SimpleNamespace(metrics=not_run()),
    }
    c1, c2, c3 = check_claims(
        [
            "a.sse_position < ctc.sse_position",
            "b.sse_position < a.sse_position",
            "a.effort < x.effort",
        ],
        results,
    )
    assert claim_verdict(c1) == (
        "not comparable (ctc diverged at t = 0.012 s: torque [nan] is not finite)"
    )
    assert claim_verdict(c2) == "not comparable (b interrupted)"
    assert claim_verdict(c3) == "controller not run"
    study = SimpleNamespace(title="", controller="ctc", parameter="k", values=(1, 2))
    m = {**dict.fromkeys(("sse_velocity", "effort", "final_position_error")), **diverged}
    _, table = _study_table(study, [(1, m)])
    assert table[1] == ["1", MISSING, MISSING, MISSING, MISSING, "diverged"]


def test_a_new_run_removes_the_old_reports_before_the_old_metrics(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Killed between two removals, the folder must never hold a report without the metrics
    it was made from: the reports, replays and figures go first, the metrics last."""
    from mmctrl.outputs import OutputFolder

    names = ["metrics.json", "replay.html", "report.html", "report.md", "figures/sse.png"]
    (tmp_path / "figures").mkdir()
    with OutputFolder(tmp_path) as folder:  # a first run writes them all
        folder.plan(names)
        folder.begin()
        for name in names:
            (tmp_path / name).write_text("old")
            folder.wrote(tmp_path / name)
        folder.finish()
    removed: list[str] = []
    with OutputFolder(tmp_path) as folder:
        real = OutputFolder._remove

        def spy(self: OutputFolder, rel: str) -> None:
            removed.append(rel)
            real(self, rel)

        monkeypatch.setattr(OutputFolder, "_remove", spy)
        folder.plan(["metrics.json"])
        folder.begin()
    assert removed and removed[-1] == "metrics.json"
    assert set(removed) == set(names)
