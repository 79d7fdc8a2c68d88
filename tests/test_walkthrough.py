"""A new user's walk-through, through the command line only, with documented flags.

The custom-robot part runs in every suite (each command through ``mmctrl.cli.main`` in this
process, from the user's folder: ``mmctrl_cli``): a URDF of one's own with two passive
casters and a ``package://`` visual mesh in a package folder named with ``--package-dir``,
inspected, then compared with two controllers and replayed. The fresh-clone part (``git
clone`` and ``make demo``, which creates a virtual environment and installs into it) runs
only with ``MMCTRL_WALKTHROUGH_CLONE=1``: too slow for the suite CI runs.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from conftest import CliResult, MmctrlCli

try:
    from test_trust_files import leaked
except ImportError:  # tests/ imported as a package
    from tests.test_trust_files import leaked  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parents[1]
MARKER = b"WALKTHROUGH-SHELL-5c1e"

# A 1x1x0.3 m shell drawn over the base: a mesh the physics never needs.
SHELL_OBJ = (
    b"# " + MARKER + b"\n"
    b"v -0.3 -0.2 0.1\nv 0.3 -0.2 0.1\nv 0.3 0.2 0.1\nv -0.3 0.2 0.1\nv 0 0 0.4\n"
    b"f 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n"
)


def _inertial(mass: float, i: float) -> str:
    return (
        f'<inertial><mass value="{mass}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" '
        'ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def _caster(where: str, x: float) -> str:
    """A vertical swivel on the base and a small continuous wheel below it (a passive caster)."""
    return f"""
  <link name="caster_{where}_swivel_link">{_inertial(0.2, 1e-4)}</link>
  <link name="caster_{where}_wheel_link">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.04" length="0.02"/>
      </geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.04" length="0.02"/>
      </geometry></collision>
    {_inertial(0.1, 1e-4)}
  </link>
  <joint name="caster_{where}_swivel" type="continuous">
    <parent link="base_link"/><child link="caster_{where}_swivel_link"/>
    <origin xyz="{x} 0 0.08"/><axis xyz="0 0 1"/></joint>
  <joint name="caster_{where}_wheel" type="continuous">
    <parent link="caster_{where}_swivel_link"/><child link="caster_{where}_wheel_link"/>
    <origin xyz="-0.03 0 -0.04"/><axis xyz="0 1 0"/></joint>"""


def _wheel(side: str, y: float) -> str:
    return f"""
  <link name="wheel_{side}">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.05"/>
      </geometry></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.05"/>
      </geometry></collision>
    {_inertial(1.0, 0.004)}
  </link>
  <joint name="wheel_{side}_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_{side}"/>
    <origin xyz="0 {y} 0.1"/><axis xyz="0 1 0"/></joint>"""


URDF = f"""<?xml version="1.0"?>
<robot name="walkthrough_mm">
  <link name="base_link">
    <visual><origin xyz="0 0 0.15"/><geometry><box size="0.6 0.4 0.1"/></geometry></visual>
    <visual><geometry><mesh filename="package://my_robot_description/meshes/shell.obj"/>
      </geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><box size="0.6 0.4 0.1"/></geometry>
      </collision>
    {_inertial(20.0, 0.5)}
  </link>
  {_wheel("right", -0.23)}
  {_wheel("left", 0.23)}
  {_caster("front", 0.25)}
  {_caster("back", -0.25)}
  <link name="link1">
    <visual><origin xyz="0 0 0.2"/><geometry><box size="0.06 0.06 0.4"/></geometry></visual>
    <inertial><origin xyz="0 0 0.2"/><mass value="2"/>
      <inertia ixx="0.03" iyy="0.03" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="arm_joint1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0.1 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
</robot>
"""

SCENARIO = """name = "my-robot-line"
description = "A walk-through: my own robot with two passive casters follows a line."
duration = 0.5
dt = 0.001

[robot]
urdf = "my_robot.urdf"

[reference.base]
type = "line"
start = [0.0, 0.0]
heading_deg = 0.0
speed = 0.3

[initial]
pose = [0.0, 0.05, 0.0]

[controllers.ctc]
[controllers.hsmnn]
"""


def _documented_flags() -> set[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for page in sorted((ROOT / "docs").glob("*.md")):
        text += page.read_text(encoding="utf-8")
    return set(re.findall(r"(?<![\w-])(--?[a-z][a-z-]*)", text))


def test_a_custom_robot_with_casters_and_a_package_mesh(
    tmp_path: Path, mmctrl_cli: MmctrlCli, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # the user's folder: the paths below are relative to it
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)

    def _mmctrl(args: list[str], cwd: Path, used: set[str]) -> CliResult:
        assert cwd == tmp_path
        used.update(a.split("=", 1)[0] for a in args if a.startswith("-"))
        result = mmctrl_cli(*args)
        assert "Traceback" not in result.stderr, result.stderr
        return result

    meshes = tmp_path / "ws" / "src" / "my_robot_description" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "shell.obj").write_bytes(SHELL_OBJ)
    robot_dir = tmp_path / "my_robot"
    robot_dir.mkdir()
    (robot_dir / "my_robot.urdf").write_text(URDF, encoding="utf-8")
    (robot_dir / "line.toml").write_text(SCENARIO, encoding="utf-8")
    used: set[str] = set()

    # physics alone needs no visual mesh; inspect says the casters are locked, in one line
    result = _mmctrl(["inspect", "my_robot/my_robot.urdf"], tmp_path, used)
    assert result.returncode == 0, result.stderr
    casters = [line.strip() for line in result.stdout.splitlines() if "casters" in line]
    assert len(casters) == 1 and casters[0].startswith("casters: 2 detected and locked"), casters
    assert "caster_front_swivel" in casters[0] and "caster_back_wheel" in casters[0]
    assert result.stdout.startswith("walkthrough_mm:")

    # drawing without the package folder: one line naming the mesh and the flag, exit 2
    out = tmp_path / "results" / "line"
    compare = ["compare", "my_robot/line.toml", "--controllers", "ctc,hsmnn", "--out", str(out)]
    compare += ["--replay", str(out / "replay.html")]
    result = _mmctrl(compare, tmp_path, used)
    assert result.returncode == 2, result.stderr
    line = result.stderr.strip()
    assert "\n" not in line and "my_robot_description" in line and "--package-dir" in line

    # with --package-dir: two controllers, their logs, the report and a replay with the mesh
    result = _mmctrl([*compare, "--package-dir", "ws/src"], tmp_path, used)
    assert result.returncode == 0, result.stderr
    for name in ("ctc", "hsmnn"):
        assert (out / f"{name}.npz").is_file() and (out / f"{name}.csv").is_file()
    assert (out / "report.html").is_file() and (out / "report.md").is_file()
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    statuses = {name: m["status"] for name, m in metrics["controllers"].items()}
    assert statuses == {"ctc": "ok", "hsmnn": "ok"}, metrics
    assert leaked(out, MARKER) == [str(out / "replay.html")]

    # the logs replay on their own; a log opens only the files of folders named to trust
    # (docs/trust.md): the robot's folder and its package folder
    again = tmp_path / "results" / "again.html"
    replay = ["replay", str(out / "ctc.npz"), str(out / "hsmnn.npz"), "-o", str(again)]
    result = _mmctrl([*replay, "--package-dir", "ws/src"], tmp_path, used)
    assert result.returncode == 2 and "my_robot.urdf" in result.stderr, result.stderr
    result = _mmctrl(
        [*replay, "--package-dir", "my_robot", "--package-dir", "ws/src"], tmp_path, used
    )
    assert result.returncode == 0, result.stderr
    assert sorted(leaked(again.parent, MARKER)) == sorted([str(out / "replay.html"), str(again)])

    assert used <= _documented_flags(), sorted(used - _documented_flags())


def test_make_demo_installs_the_runtime_only_and_says_how_to_run_mmctrl(tmp_path: Path) -> None:
    """``make -n``: what ``make demo`` and ``make test`` would do in a fresh checkout."""
    if shutil.which("make") is None:
        pytest.skip("needs make")

    def plan(target: str) -> str:
        result = subprocess.run(
            ["make", "-n", "-C", str(ROOT), target, f"VENV={tmp_path / 'venv'}"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 0, result.stderr
        return result.stdout

    demo = plan("demo")
    # the exact versions of the lock, with their hashes, then mmctrl itself without deps
    assert "-m venv" in demo and "--require-hashes --no-deps -r requirements/runtime.lock" in demo
    assert "--no-deps --no-build-isolation -e ." in demo
    assert "dev.lock" not in demo  # no pytest, ruff, mypy for a demo
    assert "case-a/replay.html" in demo and "case-b/replay.html" in demo
    assert f"{tmp_path / 'venv'}/bin/mmctrl --help" in demo  # how to run it afterwards
    # every kernel compiled once, before the first comparison (and by `make setup`)
    warm = f"{tmp_path / 'venv'}/bin/mmctrl warmup"
    assert warm in demo and demo.index(warm) < demo.index("compare case-a")
    assert warm in plan("setup")
    assert "--require-hashes --no-deps -r requirements/dev.lock" in plan("test")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert ".venv/bin/mmctrl" in readme and "source .venv/bin/activate" in readme


@pytest.mark.slow
def test_fresh_clone_make_demo(tmp_path: Path) -> None:
    """``git clone`` of this repository, then ``make demo`` in it (creates .venv, installs)."""
    if os.environ.get("MMCTRL_WALKTHROUGH_CLONE") != "1":
        pytest.skip(
            "set MMCTRL_WALKTHROUGH_CLONE=1 to clone the repository and run make demo in it "
            "(creates a virtual environment and installs the dependencies: minutes)"
        )
    if shutil.which("git") is None or shutil.which("make") is None:
        pytest.skip("needs git and make")
    clone = tmp_path / "mmctrl"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")
    start = time.monotonic()
    result = subprocess.run(
        ["make", "demo"], cwd=clone, env=env, capture_output=True, text=True, timeout=3600
    )
    elapsed = time.monotonic() - start
    print(f"\nmake demo in a fresh clone: {elapsed:.0f} s")
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "compiled " in result.stdout  # mmctrl warmup compiled the kernels
    assert "compiling kernels (first run only" not in result.stdout + result.stderr
    for case in ("case-a", "case-b"):
        assert (clone / "results" / case / "report.html").is_file()
        assert (clone / "results" / case / "metrics.json").is_file()
        assert (clone / "results" / case / "replay.html").is_file()
    assert (clone / ".venv" / "bin" / "mmctrl").is_file()
    assert not (clone / ".venv" / "bin" / "pytest").exists()  # the runtime only
    # the installed command works as README says (.venv/bin/mmctrl)
    listed = subprocess.run(
        [str(clone / ".venv" / "bin" / "mmctrl"), "list"], env=env, capture_output=True, text=True
    )
    assert listed.returncode == 0 and "case-a" in listed.stdout, listed.stderr
