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

import contextlib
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
from mmctrl.reports.report import MISSING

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
        if t is not None:  # no report or replay left is older than the metrics it goes with
            assert metrics is not None and t >= metrics, name
            if t != first[name]:  # a new one: written after this run's new metrics
                assert metrics > first["metrics.json"], name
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
        assert (
            "another mmctrl command (run, compare, sweep or tune) is writing to this folder" in line
        )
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
    from mmctrl.studies.sweep.spec import locked as _locked  # the lock a sweep holds on its --out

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


def test_a_users_file_named_as_an_end_effector_figure_is_not_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The end-effector tasks' figures (``ee_<task>.png``) are planned like the others:
    a user's file of that name was silently replaced by tiago-ee's ``pen`` figure."""
    (tmp_path / "ee_pen.png").write_text("the user's notes")
    args = ["run", "tiago-ee", "--controller", "ctc", "--duration", "0.05", "--quiet"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "ee_pen.png" in _one_line_error(capsys.readouterr().err)
    assert (tmp_path / "ee_pen.png").read_text() == "the user's notes"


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
    from mmctrl.studies.sweep.report import summarize, summary_lines, write_report
    from mmctrl.studies.sweep.table import METRICS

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

    from mmctrl.reports.claims import check_claims, claim_verdict
    from mmctrl.reports.report import _study_table
    from mmctrl.sim.metrics import not_run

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


# ------------------------------------------------------------------ every command (issue 28)

TUNE = ["--controllers", "ctc", "--trials", "2", "--objective", "sse_position", "--quiet"]
VARY = ["--vary", "initial.pose.0=uniform(1.9, 2.1)"]
#: each subcommand that writes into --out D, with a short horizon and few trials or samples
COMMANDS: dict[str, list[str]] = {
    "run": ["run", "case-b", "--controller", "ctc", "--quiet"],
    "compare": ["compare", "case-b", "--controllers", "ctc", "--no-studies", "--quiet"],
    "sweep": ["sweep", "case-b", "--controllers", "ctc", "--samples", "2", *VARY]
    + ["--workers", "1", "--quiet"],
    "tune": ["tune", "case-b", *TUNE],
    "tune --test": ["tune", "case-b", *TUNE, *VARY, "--test", "2", "--no-figures"],
    "paper-fair": ["tune", "--study", "paper-fair", "--trials", "1", "--train", "1"]
    + ["--test", "1", "--plant", "reduced", "--quiet"],
}
#: (command, a file it writes in --out): the user's file there must survive the command
USER_FILES = [
    ("run", "metrics.json"),
    ("run", "ctc.npz"),
    ("run", "sse.png"),
    ("compare", "report.html"),
    ("compare", "report.md"),
    ("sweep", "report.html"),
    ("sweep", "report.md"),
    ("sweep", "summary.json"),
    ("sweep", "runs.csv"),
    ("sweep", "figures/sse_position.png"),
    ("tune", "report.html"),
    ("tune", "report.md"),
    ("tune", "summary.json"),
    ("tune", "best.toml"),
    ("tune", "figures/tuning_curve.png"),
    ("tune", "study.db"),
    ("tune --test", "heldout-tuned/runs.csv"),
    ("tune --test", "heldout-tuned/summary.json"),
    ("tune --test", "heldout-default/report.html"),
    ("paper-fair", "summary.json"),
    ("paper-fair", "report.html"),
    ("paper-fair", "reduced/case-b/best.toml"),
    ("paper-fair", "reduced/case-b/heldout-default/summary.json"),
]


def _command(name: str, out: Path, *more: str) -> list[str]:
    return [*COMMANDS[name], "--duration", "0.05", "--out", str(out), *more]


def _user_file(path: Path) -> bytes:
    """The user's own file at ``path``: a SQLite database for ``study.db``, else text."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.name == "study.db":
        import sqlite3

        with contextlib.closing(sqlite3.connect(path)) as db:
            db.execute("CREATE TABLE notes (text)")
            db.commit()
    else:
        path.write_text(f"the user's {path.name}\n")
    return path.read_bytes()


@pytest.mark.parametrize(("command", "name"), USER_FILES, ids=[f"{c}:{n}" for c, n in USER_FILES])
def test_a_users_file_in_out_is_never_overwritten(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str, name: str
) -> None:
    out = tmp_path / "out"
    before = _user_file(out / name)
    assert main(_command(command, out)) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert name.rsplit("/", 1)[-1] in line and "--force" in line, line
    assert (out / name).read_bytes() == before
    # refused before anything ran: no result beside it
    made = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert made <= {name, ".lock"}, made


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_force_overwrites_a_users_file_but_keeps_the_others(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    out = tmp_path / "out"
    target = out / "report.md"
    _user_file(target)
    keep = _user_file(out / "figures" / "holiday.png")
    notes = _user_file(out / "notes.txt")
    assert main(_command(command, out, "--force")) == 0
    capsys.readouterr()
    assert target.read_text().startswith("#")  # mmctrl's report now
    assert (out / "figures" / "holiday.png").read_bytes() == keep
    assert (out / "notes.txt").read_bytes() == notes
    assert main(_command(command, out)) == 0  # listed now: the same command again is fine


def test_tune_test_keeps_the_users_files_in_its_held_out_folders(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``tune --test`` once deleted heldout-tuned/figures/holiday.png (the sweep's
    --overwrite removed every PNG there); the --out given as a link to a folder is fine."""
    real = tmp_path / "real"
    holiday = _user_file(real / "heldout-tuned" / "figures" / "holiday.png")
    notes = _user_file(real / "heldout-default" / "notes.txt")
    out = tmp_path / "link"
    out.symlink_to(real, target_is_directory=True)
    assert main(_command("tune --test", out)) == 0
    capsys.readouterr()
    assert (real / "heldout-tuned" / "figures" / "holiday.png").read_bytes() == holiday
    assert (real / "heldout-default" / "notes.txt").read_bytes() == notes
    assert (real / "heldout-tuned" / "runs.csv").is_file() and (real / "best.toml").is_file()
    for path in real.rglob("*.json"):  # every JSON mmctrl wrote is strict JSON
        json.loads(path.read_text(), parse_constant=_no_constant)


#: (command, link in --out, what it points to): a link mmctrl would write, open, lock or
#: remove through is refused, --force or not
LINKS = [
    ("sweep", "summary.json", "file"),
    ("sweep", ".lock", "file"),
    ("sweep", "figures", "folder"),
    ("run", ".lock", "dangling"),
    ("run", MANIFEST, "file"),
    ("compare", "report.html", "file"),
    ("tune", "summary.json", "file"),
    ("tune", ".lock", "file"),
    ("tune", "study.db", "dangling"),
    ("tune", "study.db", "file"),
    ("tune", "study.db-journal", "dangling"),
    ("tune", "figures", "folder"),
    ("tune --test", "heldout-tuned", "folder"),
    ("paper-fair", "reduced", "folder"),
    ("paper-fair", "summary.json", "file"),
]


@pytest.mark.parametrize(("command", "name", "kind"), LINKS, ids=[":".join(x) for x in LINKS])
@pytest.mark.parametrize("force", [False, True], ids=["", "force"])
def test_links_in_out_are_refused(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    command: str,
    name: str,
    kind: str,
    force: bool,
) -> None:
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    victim = elsewhere / "victim.db"
    content = _user_file(victim)
    target = {"file": victim, "folder": elsewhere, "dangling": elsewhere / "new.db"}[kind]
    (out / name).symlink_to(target)
    assert main(_command(command, out, *(["--force"] if force else []))) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "symbolic link" in line and name in line, line
    assert victim.read_bytes() == content
    assert sorted(p.name for p in elsewhere.iterdir()) == ["victim.db"]  # nothing new there
    assert (out / name).is_symlink()


def test_replay_refuses_to_write_through_a_link(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main([*COMMANDS["run"], "--duration", "0.05", "--no-figures", "--out", str(out)]) == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("the user's\n")
    (out / "replay.html").symlink_to(victim)
    capsys.readouterr()
    for force in ([], ["--force"]):
        assert main(["replay", str(out / "ctc.npz"), "-o", str(out / "replay.html"), *force]) == 2
        assert "symbolic link" in _one_line_error(capsys.readouterr().err)
    assert victim.read_text() == "the user's\n"


# ------------------------------------------------------------------ special files (FIFOs)

#: (command, the FIFO's name in --out, or None: a FIFO given as an option's value)
FIFOS = [
    ("compare", None),  # compare --gains FIFO
    ("run", None),  # run FIFO.toml: the scenario
    ("tune", "tune.json"),
    ("tune", MANIFEST),
    ("tune", "study.db"),
    ("sweep", "sweep.json"),
    ("sweep", "runs.csv"),
    ("sweep", ".lock"),
    ("run", MANIFEST),
]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize(("command", "name"), FIFOS, ids=[f"{c}:{n}" for c, n in FIFOS])
def test_a_fifo_is_refused_at_once(tmp_path: Path, command: str, name: str | None) -> None:
    out = tmp_path / "out"
    out.mkdir()
    fifo = out / name if name is not None else tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    args = _command(command, out)
    if name is None and command == "compare":
        args += ["--gains", str(fifo)]
    elif name is None:
        args[1] = str(fifo)
    start = time.monotonic()
    try:
        proc = subprocess.run(_cli(*args), capture_output=True, text=True, timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{command} with a FIFO at {fifo.name}: still waiting after 20 s")
    assert time.monotonic() - start < 20
    assert proc.returncode == 2, proc.stderr
    line = _one_line_error(proc.stderr)
    assert fifo.name in line and "FIFO" in line, line


# ------------------------------------------------------------------ strict JSON


def _no_constant(name: str) -> None:
    raise AssertionError(f"not JSON: {name}")


def test_json_text_is_strict_json() -> None:
    from mmctrl.outputs import json_text

    data = {"a": float("-inf"), "b": [float("nan"), 1.5, {"c": float("inf")}], "d": "x"}
    text = json_text(data)
    assert json.loads(text, parse_constant=_no_constant) == {
        "a": None,
        "b": [None, 1.5, {"c": None}],
        "d": "x",
    }
    assert data["a"] == float("-inf")  # the caller's data is left as it was


def test_a_non_finite_trial_value_is_null_in_summary_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import mmctrl.studies.tune

    monkeypatch.setattr(mmctrl.studies.tune, "_score", lambda objective, row: float("-inf"))
    out = tmp_path / "out"
    assert main(_command("tune", out, "--no-figures")) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_constant)
    assert summary["controllers"]["ctc"]["best_objective"] is None
    assert main(_command("tune", out, "--no-figures", "--json")) == 0
    json.loads(capsys.readouterr().out, parse_constant=_no_constant)


def test_an_empty_plants_list_names_plants(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "case-b", "--plants", "", "--duration", "0.05", "--quiet"]) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert "--plants" in line and "--controllers" not in line
