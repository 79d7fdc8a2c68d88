"""Every error path of every subcommand: one line on stderr, exit 2, no traceback.

The numeric scenario keys come from the validator's own table (``NUMERIC_KEYS``, expanded
over the built-in scenarios) and the controllers' parameter declarations, so a new key is
covered without touching this file. Each is tried with NaN, +-inf, +-1e308, 0, a negative
number, text and a boolean: exit 2 with one line whenever the key's range refuses the
value, exit 0 or 2 otherwise (a short run). Most of it runs in this process
(``mmctrl.cli.main``); a hypothesis sample goes through ``python -m mmctrl.cli``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmctrl import cli
from mmctrl._ranges import ANY, COUNT, DURATION, FPS, LENGTH, PORT, SECONDS, SEED
from mmctrl.cli import main
from mmctrl.controllers import CONTROLLERS
from mmctrl.studies.scenario import BUILTIN_SCENARIOS, NUMERIC_KEYS, load_scenario, numeric_values

# TOML text of a --set value -> the value the key's range judges
BAD_VALUES: dict[str, Any] = {
    "nan": math.nan,
    "inf": math.inf,
    "-inf": -math.inf,
    "1e308": 1e308,
    "-1e308": -1e308,
    "0": 0,
    "-1": -1,
    '"abc"': "abc",
    "true": True,
}
SHORT = ["--duration", "0.002", "--quiet", "--no-figures"]


def _scenario_keys() -> list[tuple[str, str, Any, str]]:
    """``(scenario, key, range, shape)`` for every numeric key a built-in scenario holds."""
    out = []
    for name in BUILTIN_SCENARIOS:
        if name not in ("case-a", "case-b"):
            continue  # other robots need example-robot-data; the keys are the same
        for key, value, rng, shape in numeric_values(load_scenario(name).table):
            if key == "duration":
                continue  # --duration, below, replaces it
            if isinstance(value, list):
                out.append((name, f"{key}.0", rng, "scalar"))
            out.append((name, key, rng, shape))
    seen = {(name, key) for name, key, _, _ in out}
    for pattern, (rng, shape) in NUMERIC_KEYS.items():  # keys the scenarios do not hold
        if "*" in pattern or pattern == "duration":
            continue  # robot.lock.*: --lock below takes the same range
        for name in ("case-a", "case-b"):  # (a key a table does not allow: exit 2)
            if (name, pattern) not in seen:
                out.append((name, pattern, rng, shape))
    return out


def _controller_keys() -> list[tuple[str, str, Any, str]]:
    """``(scenario, key, range, shape)`` for every numeric parameter of every controller."""
    out = []
    case_b_controllers = load_scenario("case-b").controller_names
    for controller, (_, params) in CONTROLLERS.items():
        scenario = "case-b" if controller in case_b_controllers else "case-a"
        for f in dataclasses.fields(params):
            spec = f.metadata.get("mmctrl_check", {})
            if spec.get("kind") in ("number", "gain", "integer"):
                shape = "either" if spec["kind"] == "gain" else "scalar"
                out.append((scenario, f"controllers.{controller}.{f.name}", spec["range"], shape))
    return out


KEYS = _scenario_keys() + _controller_keys()


def _refused(rng: Any, shape: str, value: Any) -> bool:
    """Whether the key's own range refuses ``value`` (a list-valued key refuses a number)."""
    return shape == "vector" or rng.problem(value) is not None


@functools.cache
def _first_controller(scenario: str) -> str:
    """The first controller of a built-in scenario (ctc in case-b), read once: ``_argv``
    runs for every key and value, here and at collection (``_subprocess_cases``)."""
    return load_scenario(scenario).controller_names[0]


def _argv(scenario: str, key: str, text: str, out: Path) -> list[str]:
    parts = key.split(".")
    if parts[0] == "controllers" and len(parts) > 1:
        controller = parts[1]
    else:
        controller = _first_controller(scenario)
    return ["run", scenario, "--controller", controller, *SHORT, "--out", str(out)] + [
        "--set",
        f"{key}={text}",
    ]


def _call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = int(exc.code or 0)
    return code, capsys.readouterr().err


@pytest.fixture
def one_parser(monkeypatch: pytest.MonkeyPatch) -> None:
    """One parser for a test's hundreds of commands: building it (argparse's formatters
    and gettext look-ups, ~17 ms) was half of these tests' time. Parsing does not change a
    parser (no action of mmctrl's mutates its default) and every command still goes
    through ``main``; the parser's own building is run by every other test."""
    monkeypatch.setattr(cli, "build_parser", functools.cache(cli.build_parser))


def _assert_clean(code: int, err: str, refused: bool, what: str) -> None:
    assert "Traceback" not in err, what
    assert code in (0, 2), f"{what}: exit {code}: {err}"
    if refused:
        assert code == 2, f"{what}: accepted"
    if code == 2:
        assert len(err.strip().splitlines()) == 1, f"{what}: {err}"
        assert "../shared" not in err and "MODEL.md" not in err


def test_the_key_list_covers_every_numeric_table_key() -> None:
    patterns = {p.split(".")[0] for p in NUMERIC_KEYS}
    assert {"duration", "dt", "substeps", "seed", "robot", "reference", "initial"} <= patterns
    assert any(k.startswith("uncertainty.0.friction") for _, k, _, _ in KEYS)
    assert any(k == "controllers.hsmnn.hidden" for _, k, _, _ in KEYS)


@pytest.mark.usefixtures("one_parser")
def test_every_numeric_key_with_every_bad_value(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """In this process: all keys x all values; refused values exit 2 before any run."""
    monkeypatch.setenv("MMCTRL_PURE_PYTHON", "1")  # a 2-step run needs no compilation
    for scenario, key, rng, shape in KEYS:
        for text, value in BAD_VALUES.items():
            refused = _refused(rng, shape, value)
            if not refused and key.startswith("uncertainty.") and text == "0":
                continue  # valid and the same as the scenario's own run: spare the time
            code, err = _call(_argv(scenario, key, text, tmp_path / "out"), capsys)
            _assert_clean(code, err, refused, f"{scenario} --set {key}={text}")
            if refused:
                assert err.startswith(f"mmctrl: error: --set {key}={text}: "), err
                assert "scenarios/" not in err  # not the built-in file's path


# --------------------------------------------------------------- command-line numbers

NUMBERS = [*list(BAD_VALUES)[:7], "abc", "2.5", "3"]
RANGES = {
    "--duration": DURATION,
    "--fps": FPS,
    "--realtime": SECONDS,
    "--port": PORT,
    "--wait-for-browser": SECONDS,
    "--radius": LENGTH,
    "--half-track": LENGTH,
    "--joint": ANY,
    "--lock": ANY,
    "--samples": COUNT,
    "--workers": COUNT,
    "--seed": SEED,
}


def _number_refused(option: str, text: str) -> bool:
    rng = RANGES[option]
    try:
        value: Any = int(text) if rng.integer else float(text)
    except ValueError:
        return True
    return rng.problem(value) is not None


def _cli_cases(tmp: Path) -> list[tuple[list[str], str]]:
    """``(argv with {} for the number, option)`` for every number each subcommand takes."""
    run = ["run", "case-b", "--controller", "ctc", *SHORT[2:], "--out", str(tmp / "o")]
    fast = ["--duration", "0.002"]
    compare = ["compare", "case-b", "--controllers", "ctc", "--no-studies", "--out", str(tmp)]
    sweep = ["sweep", "case-b", "--out", str(tmp / "s"), "--vary", "nope=uniform(1,2)"]
    inspect = ["inspect", "diff-drive-base"]
    return [
        ([*run, "--duration", "{}"], "--duration"),
        ([*run, *fast, "--fps", "{}"], "--fps"),
        ([*run, *fast, "--realtime", "{}"], "--realtime"),
        ([*run, *fast, "--port", "{}"], "--port"),
        ([*run, *fast, "--wait-for-browser", "{}"], "--wait-for-browser"),
        ([*compare, *fast, *SHORT[2:], "--fps", "{}"], "--fps"),
        ([*compare, "--duration", "{}", *SHORT[2:]], "--duration"),
        ([*inspect, "--radius", "{}"], "--radius"),
        ([*inspect, "--half-track", "{}"], "--half-track"),
        ([*inspect, "--joint", "wheel_right_joint={}"], "--joint"),
        ([*inspect, "--lock", "wheel_right_joint={}"], "--lock"),
        (["replay", str(tmp / "none.npz"), "-o", str(tmp / "r.html"), "--fps", "{}"], "--fps"),
        ([*sweep, "--samples", "{}"], "--samples"),
        ([*sweep, "--samples", "2", "--workers", "{}"], "--workers"),
        ([*sweep, "--samples", "2", "--seed", "{}"], "--seed"),
        ([*sweep, "--samples", "2", "--duration", "{}"], "--duration"),
    ]


@pytest.mark.usefixtures("one_parser")
def test_every_command_line_number(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MMCTRL_PURE_PYTHON", "1")
    for argv, option in _cli_cases(tmp_path):
        for text in NUMBERS:
            refused = _number_refused(option, text)
            code, err = _call([a.replace("{}", text) for a in argv], capsys)
            _assert_clean(code, err, refused, f"{argv[0]} {option} {text}")
            if refused and option not in ("--joint", "--lock"):
                assert f"argument {option}: must be " in err, err


def _subprocess_cases() -> list[tuple[list[str], bool]]:
    tmp = Path("out")  # relative to the subprocess's cwd
    cases = [
        (_argv(s, k, text, tmp), _refused(r, sh, value))
        for s, k, r, sh in KEYS
        if s == "case-b"
        for text, value in BAD_VALUES.items()
    ]
    cases += [
        ([a.replace("{}", text) for a in argv], _number_refused(option, text))
        for argv, option in _cli_cases(tmp)
        for text in NUMBERS
    ]
    return cases


@settings(max_examples=30, deadline=None, derandomize=True)
@given(case=st.sampled_from(_subprocess_cases()))
def test_through_the_real_command_line(case: tuple[list[str], bool]) -> None:
    """``python -m mmctrl.cli`` itself: no traceback, one line, exit 2 (or a clean run)."""
    argv, refused = case
    env = dict(os.environ, MMCTRL_PURE_PYTHON="1")
    with tempfile.TemporaryDirectory() as cwd:
        proc = subprocess.run(
            [sys.executable, "-W", "default", "-m", "mmctrl.cli", *argv],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
            cwd=cwd,
        )
    _assert_clean(proc.returncode, proc.stderr, refused, " ".join(argv))


# ------------------------------------------------------------------ the reported cases

RUN = ["run", "case-b", "--controller", "ctc", *SHORT]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--set", "controllers.hsmnn.hidden=1e308"], "HSMNNParams.hidden must be an integer"),
        (["--set", "controllers.hsmnn.init_scale=1e308"], "init_scale must be a finite number"),
        (["--set", "controllers.nn.V_init=1e308"], "NNParams.V_init must be a finite number"),
        (
            ["--set", "uncertainty.0.time=0", "--set", "uncertainty.0.link_inertia.base_link=-1"],
            "--set uncertainty.0.link_inertia.base_link=-1: must be a finite number >= 0",
        ),
        (["--set", "uncertainty.0.friction=1e308"], ">= 0 and <= 1e+09, got 1e+308"),
        (["--set", "uncertainty.0.friction=-1"], "friction=-1: must be a finite number >= 0"),
        (["--set", "uncertainty.0.disturbance=-1e308"], "in [-1e+09, 1e+09], got -1e+308"),
        (["--set", "uncertainty.0.link_mass.base_link=1e308"], "got 1e+308"),
        (["--set", "uncertainty.0.link_inertia.base_link=1e308"], "got 1e+308"),
        (["--set", "substeps=true"], "--set substeps=true: must be an integer >= 1"),
        (["--set", "dt=abc"], "--set dt=abc: must be a finite number > 0, got 'abc'"),
        (["--fps", "0", "--replay", "r.html"], "argument --fps: must be a finite number > 0"),
        (["--fps", "nan", "--replay", "r.html"], "got 'nan'"),
        (["--fps", "-5", "--replay", "r.html"], "got '-5'"),
        (["--duration", "1e308"], "control steps, more than 2^53"),
    ],
)
def test_reported_cases_are_one_line_errors(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    extra: list[str],
    message: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    code, err = _call([*RUN, "--out", "out", *extra], capsys)
    _assert_clean(code, err, True, " ".join(extra))
    assert message in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "r.html").exists()


def test_inspect_refuses_an_infinite_joint(capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _call(["inspect", "dual-arm", "--joint", "right_arm_joint1=inf"], capsys)
    _assert_clean(code, err, True, "--joint inf")
    assert "--joint 'right_arm_joint1=inf': must be a finite number" in err


def test_output_paths_are_checked_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("file").write_text("mine\n")
    Path("folder").mkdir()
    cases = [
        (["--out", "file"], "--out file: exists and is not a folder"),
        (["--out", "file/sub"], "is not a folder"),
        (["--out", "o", "--replay", "folder"], "--replay folder: is a folder"),
        (["--out", "o", "--replay", "file/r.html"], "is not a folder"),
    ]
    for extra, message in cases:
        for command in (RUN, ["compare", "case-b", "--controllers", "ctc", *SHORT]):
            code, err = _call([*command, *extra], capsys)
            _assert_clean(code, err, True, " ".join(extra))
            assert message in err
    assert Path("file").read_text() == "mine\n" and not Path("o").exists()
    code, err = _call(["sweep", "case-b", "--samples", "1", "--vary", "dt=uniform(1,2)",
                       "--out", "file"], capsys)  # fmt: skip
    assert code == 2 and "--out file: exists and is not a folder" in err

    def refuse(*args: Any, **kwargs: Any) -> str:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("mmctrl.cli.common.tempfile.mkdtemp", refuse)
    code, err = _call([*RUN, "--out", "ro/out"], capsys)
    _assert_clean(code, err, True, "unwritable")
    assert "cannot write in" in err and "Permission denied" in err


def test_replay_refuses_folders_and_missing_logs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for argv, message in [
        (["replay", str(tmp_path), "-o", str(tmp_path / "r.html")], "is a folder"),
        (["replay", str(tmp_path / "no.npz"), "-o", str(tmp_path / "r.html")], "does not exist"),
        (["replay", str(tmp_path / "no.npz"), "-o", str(tmp_path)], "does not exist"),
    ]:
        code, err = _call(argv, capsys)
        _assert_clean(code, err, True, " ".join(argv))
        assert message in err


def test_a_scenario_file_with_a_bom_loads(tmp_path: Path) -> None:
    text = (Path(load_scenario("case-b").source)).read_text(encoding="utf-8")
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert load_scenario(path).name == "case-b"


def test_mesh_errors_are_one_line_naming_the_mesh(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mmctrl.model.robot import bundled_urdf

    (tmp_path / "bad.stl").write_text("not a mesh\n")
    mesh = str(tmp_path / "bad.stl")
    text = bundled_urdf("diff-drive-base").read_text()
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text.replace('<box size="0.8 0.8 0.2"/>', f'<mesh filename="{mesh}"/>', 1))
    code, err = _call(
        [*RUN, "--out", str(tmp_path / "o"), "--set", f'robot.urdf="{urdf}"',
         "--replay", str(tmp_path / "r.html")],
        capsys,
    )  # fmt: skip
    _assert_clean(code, err, True, "bad mesh")
    assert mesh in err and "From file" not in err and "at line" not in err and ".cpp" not in err


def test_warnings_wait_for_the_outcome_and_bugs_are_one_line(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import warnings

    import numpy as np

    from mmctrl.errors import ParameterError

    def overflow_then(exc: Exception) -> Any:
        def run(args: Any) -> int:
            with np.errstate(over="warn"):
                np.float64(1e308) * 10
            warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
            raise exc

        return run

    monkeypatch.setattr(
        "mmctrl.cli.inspect.list_command", overflow_then(ParameterError("bad value"))
    )
    code, err = _call(["list"], capsys)
    assert code == 2 and err == "mmctrl: error: bad value\n"
    monkeypatch.setattr("mmctrl.cli.inspect.list_command", overflow_then(KeyError("oops")))
    code, err = _call(["list"], capsys)
    assert code == 1 and err.count("\n") == 1 and "internal error: KeyError" in err
    assert "please report" in err and "Traceback" not in err

    def overflow_then_ok(args: Any) -> int:
        warnings.warn("overflow encountered", RuntimeWarning, stacklevel=1)
        return 0

    monkeypatch.setattr("mmctrl.cli.inspect.list_command", overflow_then_ok)
    code, err = _call(["list"], capsys)
    assert code == 0 and err == "mmctrl: warning: RuntimeWarning: overflow encountered\n"


def test_sweep_refuses_distributions_no_run_could_use() -> None:
    from mmctrl.errors import ScenarioError
    from mmctrl.studies.sweep import parse_distribution, validate_key

    sc = load_scenario("case-b")
    validate_key(sc, "controllers.hsmnn.k_v", parse_distribution("uniform(0, 20)"))
    validate_key(sc, "controllers.hsmnn.hidden", parse_distribution("choice(4, 8)"))
    for key, dist, message in [
        ("controllers.hsmnn.k_v", "uniform(2, 1e308)", "k_v must be a finite number > 0"),
        ("controllers.hsmnn.hidden", "choice(4, 1e308)", "hidden must be an integer"),
        ("controllers.hsmnn.hidden", "uniform(2, 5)", "hidden must be an integer"),
        ("uncertainty.0.friction.0", "uniform(-5, -1)", "must be a finite number >= 0"),
        ("dt", "normal(-1, 0.1)", "must be a finite number > 0"),
    ]:
        with pytest.raises(ScenarioError, match=message) as info:
            validate_key(sc, key, parse_distribution(dist))
        assert str(info.value).startswith(f"--vary {key}=")


def test_live_without_a_browser_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from mmctrl.viz import live

    class NoBrowser:  # the viewer's interface, without starting a server
        url = "http://127.0.0.1:7000/static/"

        def __init__(self, *args: Any, **kwargs: Any) -> None: ...
        def __enter__(self) -> NoBrowser:
            return self

        def __exit__(self, *exc: Any) -> None: ...
        def set_reference_path(self, path: Any) -> None: ...
        def wait_for_browser(self, timeout: float) -> None:
            raise live.ServerTimeoutError(f"no browser opened {self.url} within {timeout} s")

    monkeypatch.setattr(live, "LiveViewer", NoBrowser)
    argv = [*RUN, "--out", str(tmp_path / "o"), "--live", "--wait-for-browser", "2"]
    code, err = _call(argv, capsys)
    assert code == 2 and "Traceback" not in err
    assert err.splitlines()[-1] == (
        "mmctrl: error: --live: no browser opened http://127.0.0.1:7000/static/ within 2.0 s"
    )


@pytest.mark.usefixtures("one_parser")
def test_every_key_with_a_value_of_the_wrong_kind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Tables, texts and lists given a number, a text, a list or a boolean: no bug."""
    from mmctrl.studies import scenario as sc

    monkeypatch.setenv("MMCTRL_PURE_PYTHON", "1")
    keys = [
        *sc._TOP,
        *(f"robot.{k}" for k in sc._ROBOT),
        *(f"reference.{k}" for k in ("base", "arms")),
        "reference.base.type",
        *(f"initial.{k}" for k in sc._INITIAL),
        "uncertainty.0",
        *(f"uncertainty.0.{k}" for k in sc._EVENT),
        "controllers.ctc",
        *(f"controllers.ctc.{f.name}" for f in dataclasses.fields(CONTROLLERS["ctc"][1])),
        "report.claims",
    ]
    for key in keys:
        for text in ("1", '"x"', "[1]", "true", "{a = 1}"):
            code, err = _call(_argv("case-b", key, text, tmp_path / "o"), capsys)
            _assert_clean(code, err, False, f"--set {key}={text}")


def test_sweep_checks_its_scheduler_address_before_connecting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = ["sweep", "case-b", "--samples", "1", "--vary", "dt=uniform(0.001, 0.002)"]
    code, err = _call([*sweep, "--out", str(tmp_path), "--scheduler", "bogus"], capsys)
    assert code == 2 and err == "mmctrl: error: --scheduler 'bogus': expected tcp://HOST:PORT\n"


def test_a_study_value_the_controller_refuses_stops_compare_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = Path(load_scenario("case-b").source).read_text(encoding="utf-8")
    path = tmp_path / "study.toml"
    path.write_text(text.replace("values = [2.0, 5.0, 10.0, 20.0, 40.0]", "values = [2, 1e308]", 1))
    argv = ["compare", str(path), "--studies", "--out", str(tmp_path / "o"), *SHORT]
    code, err = _call(argv, capsys)
    _assert_clean(code, err, True, "study 1e308")
    assert "report.study.0.values: controllers.hsmnn: HSMNNParams.k_v must be" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["nope"],
        ["list", "extra"],
        ["inspect"],
        ["inspect", "no-such-robot"],
        ["run"],
        ["run", "no-such-scenario"],
        ["run", "case-b", "--bogus"],
        ["compare", "case-b", "--controllers", ","],
        ["replay", "log.npz"],
        ["sweep", "case-b", "--out", "o"],
        ["sweep", "case-b", "--samples", "2", "--out", "o", "--vary", "dt"],
    ],
)
def test_usage_errors_of_every_subcommand_are_one_line(
    argv: list[str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    code, err = _call(argv, capsys)
    _assert_clean(code, err, True, " ".join(argv))
