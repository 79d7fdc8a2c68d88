"""Malformed robot files: a one-line error and exit code 2, never a crash or a hang.

``mmctrl inspect`` runs in this process (``mmctrl_cli``, tests/conftest.py) but for the
cases in ``SUBPROCESS``, which go through ``python -m mmctrl.cli`` itself (the entry point,
the exit status the shell sees, a timeout on a hang).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import MmctrlCli

from mmctrl.model.robot import bundled_urdf

#: the cases run as a real command (the entity expansion is the one that could hang)
SUBPROCESS = ("billion-laughs",)

GOOD = bundled_urdf("dual-arm").read_text()


def _replace(old: str, new: str, count: int = 1) -> str:
    assert old in GOOD, old
    return GOOD.replace(old, new, count)


LAUGHS = (
    '<?xml version="1.0"?>\n<!DOCTYPE robot [\n<!ENTITY a "aaaaaaaaaa">\n'
    + "".join(f'<!ENTITY {c} "{("&" + p + ";") * 10}">\n' for p, c in zip("abcdefgh", "bcdefghi"))
    + ']>\n<robot name="&i;"><link name="base_link"/></robot>\n'
)
EXTERNAL = (
    '<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
    '<robot name="&x;"><link name="base_link"/></robot>\n'
)

BAD_FILES: dict[str, tuple[str, str]] = {
    "empty": ("", "empty"),
    "not-xml": ("this is not XML at all {", "well-formed"),
    "not-a-robot": ("<?xml version='1.0'?><html><body/></html>", "robot"),
    "unknown-joint-type": (_replace('type="continuous"', 'type="hinge"'), "hinge"),
    "missing-child-link": (
        _replace('<child link="right_arm_link1"/>', '<child link="ghost_link"/>'),
        "ghost_link",
    ),
    "missing-parent-link": (
        _replace('<parent link="right_arm_link1"/>', '<parent link="nowhere"/>'),
        "nowhere",
    ),
    "cycle": (
        _replace(
            '<parent link="base_link"/>\n    <child link="right_arm_link1"/>',
            '<parent link="right_arm_link2"/>\n    <child link="right_arm_link1"/>',
        ),
        "",
    ),
    "duplicate-link": (
        _replace('<link name="left_arm_tool"/>', '<link name="right_arm_tool"/>'),
        "right_arm_tool",
    ),
    "nan-mass": (_replace('<mass value="30.0"/>', '<mass value="nan"/>'), "base_link"),
    "negative-mass": (_replace('<mass value="30.0"/>', '<mass value="-30"/>'), "base_link"),
    "inertia-not-positive-definite": (
        _replace('ixx="5.85"', 'ixx="-5.85"'),
        "positive definite",
    ),
    "billion-laughs": (LAUGHS, "entit"),
    "external-entity": (EXTERNAL, "entit"),
}


def _inspect(path: Path, *extra: str) -> tuple[subprocess.CompletedProcess[str], float]:
    start = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "mmctrl.cli", "inspect", str(path), *extra],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return result, time.perf_counter() - start


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_file_gives_one_line_and_exit_2(
    case: str, tmp_path: Path, mmctrl_cli: MmctrlCli
) -> None:
    text, fragment = BAD_FILES[case]
    path = tmp_path / f"{case}.urdf"
    path.write_text(text)
    if case in SUBPROCESS:
        result, seconds = _inspect(path)
    else:
        start = time.perf_counter()
        result, seconds = mmctrl_cli("inspect", str(path)), time.perf_counter() - start
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(path) in lines[0] and fragment.lower() in lines[0].lower()
    assert "Traceback" not in result.stderr
    assert seconds < 10.0  # the interpreter start dominates; the check itself takes ms


@pytest.mark.parametrize(
    ("flags", "fragment"),
    [
        (("--wheels", "wheel_right_joint,front_wheel"), "wheel_left_joint"),
        (("--lock", "knee=0"), "right_arm_joint1"),
    ],
)
def test_bad_names_list_the_ones_that_exist(
    flags: tuple[str, ...], fragment: str, mmctrl_cli: MmctrlCli
) -> None:
    result = mmctrl_cli("inspect", str(bundled_urdf("dual-arm")), *flags)
    assert result.returncode == 2 and fragment in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


FUZZ_CHILD = textwrap.dedent(
    """
    import json, random, sys, tempfile, time, pathlib
    from mmctrl.errors import RobotDescriptionError
    from mmctrl.model.robot import bundled_urdf, load_robot

    good = bundled_urdf("dual-arm").read_text()
    rng = random.Random(int(sys.argv[1]))
    tokens = ["nan", "-1", "1e400", "abc", "0", "", "&x;", "<", "0 0 0"]
    folder = pathlib.Path(tempfile.mkdtemp())
    worst, outcomes = 0.0, {"ok": 0, "error": 0}
    for i in range(int(sys.argv[2])):
        text = good
        for _ in range(rng.randint(1, 3)):
            kind = rng.randrange(5)
            a = rng.randrange(len(text))
            b = min(len(text), a + rng.randint(1, 200))
            if kind == 0:
                text = text[:a] + text[b:]
            elif kind == 1:
                text = text[:a] + text[a:b] + text[a:]
            elif kind == 2:
                start = text.find('"', a)
                end = text.find('"', start + 1)
                if start > 0 and end > 0:
                    text = text[: start + 1] + rng.choice(tokens) + text[end:]
            elif kind == 3:
                text = text.replace(rng.choice(["link", "joint", "mass", "inertia", "origin"]),
                                    rng.choice(["lnk", "joint", "robot", "visual", "axis"]), 1)
            else:
                text = text[:a]
        path = folder / f"fuzz{i}.urdf"
        path.write_text(text)
        start = time.perf_counter()
        try:
            load_robot(path, visuals=False)
            outcomes["ok"] += 1
        except RobotDescriptionError as exc:
            assert "\\n" not in str(exc), str(exc)
            outcomes["error"] += 1
        except Exception as exc:
            print(json.dumps({"input": i, "type": type(exc).__name__, "error": str(exc)[:300]}))
            raise
        worst = max(worst, time.perf_counter() - start)
    print(json.dumps({"worst_seconds": worst, **outcomes}))
    """
)


def test_randomly_corrupted_urdfs_never_crash_the_loader() -> None:
    result = subprocess.run(
        [sys.executable, "-c", FUZZ_CHILD, "0", "300"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["worst_seconds"] < 2.0
    assert summary["ok"] + summary["error"] == 300 and summary["error"] > 100
