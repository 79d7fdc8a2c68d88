"""Hangs and input bounds (issue 28, items 5-8): every hang case is bounded (one line,
exit 2, under 20 s from a subprocess), every oversized input refused before the work
(under 5 s and 1 GB), every crafted input one line with exit 2, and every echoed value
cut to a bounded length. New names are imported inside the tests, so that each test
fails on its own on the code before them."""

from __future__ import annotations

import contextlib
import os
import re
import socket
import struct
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import test_trust_limits as trust_limits

from mmctrl.cli import main
from mmctrl.studies import assembly

HANG_S = 20.0  # a bounded wait, from the command's start to its exit
SIZE_S = 5.0  # an oversized input, refused before the work
RSS_BYTES = 1_000_000_000
SWEEP = ["sweep", "case-b", "--samples", "1", "--vary", "dt=uniform(0.001, 0.002)"]


def run_cli(args: list[str], cwd: Path, wall: float) -> tuple[int, str, float, int]:
    """``mmctrl ARGS`` in a subprocess (tests/test_trust_limits.py's runner): exit code,
    stderr, wall time [s] and peak RSS [bytes]; a child still running at twice ``wall`` is
    killed."""
    return trust_limits.run_cli(args, cwd, kill_after=2 * wall)


def assert_one_line(args: list[str], cwd: Path, wall: float, *needles: str) -> str:
    """The command exits 2 within ``wall`` seconds and under 1 GB with one line on
    stderr holding every needle (no traceback, nothing at interpreter exit)."""
    code, err, took, peak = run_cli(args, cwd, wall)
    lines = err.splitlines()
    assert code == 2, err[-2000:]
    assert len(lines) == 1 and lines[0].startswith("mmctrl: error: "), err[-2000:]
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert took < wall, f"{took:.1f} s"
    assert peak < RSS_BYTES, f"{peak / 1e6:.0f} MB"
    return lines[0]


def call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(argv)
    return code, capsys.readouterr().err


def assert_clean(code: int, err: str, *needles: str, most: int = 600) -> str:
    """Exit 2 and one short line holding every needle."""
    lines = err.splitlines()
    assert code == 2, err[:2000]
    assert len(lines) == 1 and lines[0].startswith("mmctrl: error: "), err[:2000]
    assert len(err) < most, f"{len(err)} bytes: {err[:300]}"
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ hostile schedulers


@contextlib.contextmanager
def listener(answer: Callable[[socket.socket], None]) -> Iterator[str]:
    """A TCP listener on 127.0.0.1 (only) that accepts every connection and hands it to
    ``answer``, the connection then held open; yields its ``tcp://`` address."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    server.settimeout(0.2)
    held: list[socket.socket] = []
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            held.append(conn)
            with contextlib.suppress(OSError):
                answer(conn)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(2)
        for conn in held:
            conn.close()
        server.close()


def _silent(conn: socket.socket) -> None:
    """Accept and never answer."""


def _garbage(conn: socket.socket) -> None:
    conn.sendall(b"\xff" * 64)


def _tebibyte_frame(conn: socket.socket) -> None:
    conn.sendall(struct.pack("<Q", 1 << 40))  # Dask's frame header: 1 TiB follows


def _bad_msgpack(conn: socket.socket) -> None:
    body = b"\xc1" * 32
    conn.sendall(struct.pack("<Q", len(body)) + body)


@pytest.mark.parametrize("answer", [_silent, _garbage, _tebibyte_frame, _bad_msgpack])
def test_sweep_on_a_hostile_scheduler_is_one_bounded_line(
    tmp_path: Path, answer: Callable[[socket.socket], None]
) -> None:
    pytest.importorskip("distributed")
    with listener(answer) as address:
        args = [*SWEEP, "--out", str(tmp_path / "s"), "--scheduler", address]
        assert_one_line(args, tmp_path, HANG_S, "cannot connect to the Dask scheduler", address)
    assert not (tmp_path / "s" / "runs.csv").exists()  # refused before the sweep started


def test_tune_on_a_silent_scheduler_is_one_bounded_line(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    with listener(_silent) as address:
        args = [
            *("tune", "case-b", "--controllers", "ctc", "--trials", "2", "--duration", "0.1"),
            *("--objective", "sse_position", "--out", str(tmp_path / "t")),
            *("--scheduler", address),
        ]
        line = assert_one_line(args, tmp_path, HANG_S, "no Dask handshake within", address)
    assert "SCHEDULER_TIMEOUT" in line
    assert not (tmp_path / "t" / "study.db").exists()  # refused before the study


def test_the_handshake_check_passes_a_real_scheduler() -> None:
    distributed = pytest.importorskip("distributed")
    from mmctrl import limits
    from mmctrl.studies.sweep.engines import check_scheduler, dask_client

    with distributed.LocalCluster(
        n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        assert check_scheduler(cluster.scheduler_address) == limits.SCHEDULER_TIMEOUT
        client = dask_client(cluster.scheduler_address, timeout=3)
        try:
            assert client.status == "running"
        finally:
            client.close()


# ------------------------------------------------------------------ MuJoCo steps


def test_a_tiny_mujoco_timestep_is_refused_before_the_run(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    args = [
        *("run", "case-b", "--controller", "ctc", "--plant", "mujoco", "--duration", "0.05"),
        *("--quiet", "--no-figures", "--out", str(tmp_path / "o")),
        *("--set", "plant.mujoco.timestep=1e-300"),
    ]
    line = assert_one_line(
        args, tmp_path, HANG_S, "plant.mujoco.timestep", "MuJoCo steps per control period"
    )
    assert "over the limit of 1000" in line and "--set limits.mujoco_steps=" in line
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_mujoco_steps_limit_counts_and_raises(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.errors import ParameterError
    from mmctrl.limits import MAX_MUJOCO_STEPS, MAX_SETTLE_STEPS, check_mujoco_steps

    assert check_mujoco_steps(dt=1e-3, timestep=1e-6, settle_time=0.1) == MAX_MUJOCO_STEPS
    with pytest.raises(ParameterError, match="10000 MuJoCo steps.*max_steps=10000"):
        check_mujoco_steps(dt=1e-3, timestep=1e-7, settle_time=0.0)
    assert check_mujoco_steps(dt=1e-3, timestep=1e-7, settle_time=0.0, max_steps=10_000) == 10_000
    with pytest.raises(ParameterError, match=f"over the limit of {MAX_SETTLE_STEPS}"):
        check_mujoco_steps(dt=1e-3, timestep=1e-6, settle_time=10.0)
    # the scenario key raises it; its own range refuses nonsense
    base = ["run", "case-b", "--controller", "ctc", "--plant", "mujoco", "--duration", "0.001"]
    code, err = call([*base, "--set", "limits.mujoco_steps=0", "--out", str(tmp_path)], capsys)
    assert_clean(code, err, "limits.mujoco_steps")


def test_the_mujoco_plant_checks_its_steps_before_stepping() -> None:
    pytest.importorskip("mujoco")
    from mmctrl.errors import ParameterError
    from mmctrl.plants.mujoco import MujocoPlant, MujocoSettings
    from mmctrl.studies.scenario import load_scenario

    robot = assembly.load_robot(load_scenario("case-b"))
    with pytest.raises(ParameterError, match="MAX_SETTLE_STEPS"):
        MujocoPlant(robot, settings=MujocoSettings(timestep=1e-300)).reset([0.0] * robot.nv)
    plant = MujocoPlant(robot, settings=MujocoSettings(timestep=1e-5, settle_time=0.0))
    plant.reset([0.0] * robot.nv)
    with pytest.raises(ParameterError, match="over the limit of 1000; .*max_steps=100000"):
        plant.advance([0.0] * robot.n, 1.0)  # 100,000 steps: refused before the first


# ------------------------------------------------------------------ TOML sizes


def test_gains_from_dev_zero_refused_without_reading(tmp_path: Path) -> None:
    args = ["compare", "case-b", "--controllers", "ctc", "--duration", "0.01", "--quiet"]
    args += ["--no-figures", "--no-studies", "--out", str(tmp_path / "o"), "--gains", "/dev/zero"]
    assert_one_line(args, tmp_path, SIZE_S, "--gains /dev/zero", "not a regular file")


def test_oversized_toml_refused_before_parsing(tmp_path: Path) -> None:
    from mmctrl.limits import MAX_TOML_BYTES

    big = tmp_path / "big.toml"  # a valid scenario, padded past the limit with a comment
    text = (Path(__file__).parents[1] / "mmctrl" / "scenarios" / "case-b.toml").read_text()
    big.write_text(text + "#" * MAX_TOML_BYTES + "\n")
    args = ["run", str(big), "--controller", "ctc", "--quiet", "--out", str(tmp_path / "o")]
    assert_one_line(args, tmp_path, SIZE_S, str(big), f"over the limit of {MAX_TOML_BYTES}")
    gains = tmp_path / "best.toml"  # 4 MB: the array of issue 28
    gains.write_text("[controllers.ctc]\nK4 = [" + ",".join(["1.5"] * 1_000_000) + "]\n")
    args = ["compare", "case-b", "--controllers", "ctc", "--duration", "0.01", "--quiet"]
    args += ["--no-figures", "--no-studies", "--out", str(tmp_path / "c"), "--gains", str(gains)]
    line = assert_one_line(args, tmp_path, SIZE_S, "MAX_TOML_BYTES")
    assert len(line) < 300


def test_a_fifo_scenario_is_refused_without_blocking(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fifo = tmp_path / "scenario.toml"
    os.mkfifo(fifo)
    code, err = call(["run", str(fifo), "--controller", "ctc", "--out", str(tmp_path)], capsys)
    assert_clean(code, err, "not a regular file")


# ------------------------------------------------------------------ crafted TOML


def _gains(tmp_path: Path, body: str) -> list[str]:
    path = tmp_path / "best.toml"
    path.write_text(f"[controllers.ctc]\n{body}\n")
    return ["compare", "case-b", "--controllers", "ctc", "--duration", "0.01", "--quiet"] + [
        *("--no-figures", "--no-studies", "--out", str(tmp_path / "o"), "--gains", str(path))
    ]


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("K4 = " + "[" * 5000 + "]" * 5000, "nested deeper than"),
        ("K4 = " + "{a = " * 5000 + "1" + "}" * 5000, "nested deeper than"),
        ("K4 = " + "9" * 330, "does not fit in 64 bits"),
        ("K4 = " + "9" * 5000, "not TOML"),
        ("K4 = [" + ",".join(["1.5"] * 100_000) + "]", "expected a number"),
        ("K4 = '" + "x" * 500_000 + "'", "expected a number"),
    ],
    ids=["deep-arrays", "deep-tables", "330-digits", "5000-digits", "long-array", "long-text"],
)
def test_crafted_gains_are_one_short_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], body: str, needle: str
) -> None:
    code, err = call(_gains(tmp_path, body), capsys)
    assert_clean(code, err, "--gains", needle)


def test_a_deeply_nested_scenario_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("[" + ".".join(["a"] * 5000) + "]\nx = 1\n")
    code, err = call(["run", str(path), "--controller", "ctc", "--out", str(tmp_path)], capsys)
    assert_clean(code, err, "nested deeper than", most=1000)


@pytest.mark.parametrize(
    ("value", "needle"),
    [
        ("controllers.ctc.K4=" + "[" * 5000 + "]" * 5000, "nested deeper than"),
        ("controllers.ctc.K4=" + "9" * 330, "does not fit in 64 bits"),
        ("seed=" + "9" * 330, "does not fit in 64 bits"),
        ("dt=" + "9" * 5000, "must be a finite number"),
        ("controllers.ctc.K4=nan", "must be a finite number"),
        ("controllers.ctc.K4=-1e999", "must be a finite number"),
        ('controllers.ctc.kinematic="' + "x" * 100_000 + '"', "must be one of"),
        ("x" * 100_000 + "=1", "unknown key"),
        ('robot.urdf="' + "x" * 100_000 + '"', "file name too long"),
    ],
    ids=["deep", "330-digits", "seed", "5000-digits", "nan", "-inf", "text", "key", "path"],
)
def test_hostile_set_values_are_one_short_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str, needle: str
) -> None:
    argv = ["run", "case-b", "--controller", "ctc", "--duration", "0.01", "--quiet"]
    argv += ["--no-figures", "--out", str(tmp_path / "o"), "--set", value]
    code, err = call(argv, capsys)
    assert_clean(code, err, needle)


def test_an_absurd_link_mass_or_inertia_names_the_link_and_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = (Path(__file__).parents[1] / "urdf" / "differential_drive_base.urdf").read_text()
    assert '<mass value="10.0"/>' in source
    for old, new, needle in (
        (r'<mass value="10.0"/>', '<mass value="1e30"/>', "mass value [kg] must be"),
        (r'ixx="[^"]*"', 'ixx="1e30"', "ixx must be"),
    ):
        urdf = tmp_path / "heavy.urdf"
        urdf.write_text(re.sub(old, new, source, count=1))
        code, err = call(["inspect", str(urdf)], capsys)
        line = assert_clean(code, err, "link 'base_link'", needle)
        assert "1e+09" in line


# ------------------------------------------------------------------ echoed values


def test_echoed_values_are_cut_in_one_place() -> None:
    from mmctrl._ranges import POSITIVE, one_line
    from mmctrl.errors import ECHO_CHARS, MESSAGE_CHARS, clip, shown

    assert shown("abc") == "'abc'"
    long = shown(list(range(1_000_000)))
    assert len(long) <= ECHO_CHARS and long.startswith("[0, 1, 2") and long.endswith("999999]")
    assert shown(10**5000).startswith("<a int")  # too long to print at all
    assert len(clip("x" * 10_000)) <= ECHO_CHARS
    problem = POSITIVE.problem("y" * 1_000_000)
    assert problem is not None and len(problem) < 300
    assert len(one_line("z" * 5_000_000)) <= MESSAGE_CHARS


def test_clip_keeps_head_and_tail() -> None:
    from mmctrl.errors import clip

    text = "head " + "x" * 1000 + " tail"
    cut = clip(text, 100)
    assert cut.startswith("head ") and cut.endswith(" tail") and " ... " in cut
    assert len(cut) <= 100
    assert clip("short", 100) == "short"


def test_reading_user_text_is_bounded(tmp_path: Path) -> None:
    from mmctrl.errors import ScenarioError
    from mmctrl.limits import read_user_text

    path = tmp_path / "a.toml"
    path.write_bytes(b"\xef\xbb\xbfx = 1\n")
    assert read_user_text(path, "a") == "x = 1\n"  # a BOM is dropped
    with pytest.raises(ScenarioError, match="over the limit of 4 bytes"):
        read_user_text(path, "a", limit=4, error=ScenarioError)
    with pytest.raises(ScenarioError, match="is a folder"):
        read_user_text(tmp_path, "a", error=ScenarioError)
    with pytest.raises(ScenarioError, match="cannot read .No such file"):
        read_user_text(tmp_path / "none", "a", error=ScenarioError)
    path.write_bytes(b"x = '\xff'\n")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        read_user_text(path, "a", error=ScenarioError)
