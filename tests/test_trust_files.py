"""No local file leaves the machine through a replay: every leak of the trust issue as a test.

A secret file lies outside the robot's folder; each test points the robot (or a log) at it in
one way and checks that the command refuses (exit 2, one line, no traceback) or drops the
texture with a one-line warning, and that the secret's bytes, raw or base64 (the replay page
holds its scene as base64 msgpack), are in no output file. The positive controls (a mesh and
a texture inside the trusted folders *are* embedded) show that the leak detector works.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import os
import re
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mmctrl.cli import build_parser, main
from mmctrl.errors import MmctrlError, ScenarioError
from mmctrl.model.resources import AssetWarning, UntrustedFileError, dae_with_textures
from mmctrl.model.robot import load_robot
from mmctrl.signals.log import SimulationLog
from mmctrl.studies import assembly
from mmctrl.studies.scenario import Scenario

pytest.importorskip("meshcat")

SECRET = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n# TOPSECRET-7f3a9c-do-not-leak\n"
MARKER = b"TOPSECRET-7f3a9c"
INSIDE = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n# INSIDE-MARKER-4411\n"
# a 1x1 PNG
PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg=="
)

URDF = """<?xml version="1.0"?>
<robot name="mm">
  <link name="base_link">
    <visual><origin xyz="0 0 0.15"/><geometry><box size="0.6 0.4 0.2"/></geometry></visual>
    <visual><geometry><mesh filename="{mesh}"/></geometry></visual>
    <inertial><mass value="20"/>
      <inertia ixx="0.4" iyy="0.6" izz="0.9" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="wheel_l">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry>
    </visual>
    <inertial><mass value="1"/>
      <inertia ixx="0.003" iyy="0.005" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="wheel_r">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry>
    </visual>
    <inertial><mass value="1"/>
      <inertia ixx="0.003" iyy="0.005" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.2"/><mass value="2"/>
      <inertia ixx="0.03" iyy="0.03" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wheel_l_joint" type="continuous"><parent link="base_link"/><child link="wheel_l"/>
    <origin xyz="0 0.23 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="wheel_r_joint" type="continuous"><parent link="base_link"/><child link="wheel_r"/>
    <origin xyz="0 -0.23 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="arm_j1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0.1 0 0.25"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
</robot>
"""

DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_images>{images}</library_images>
  <library_effects><effect id="fx"><profile_COMMON><technique sid="common"><phong>
    <diffuse><color>0.9 0.1 0.1 1</color></diffuse></phong></technique></profile_COMMON></effect>
  </library_effects>
  <library_materials><material id="mat"><instance_effect url="#fx"/></material></library_materials>
  <library_geometries><geometry id="tet"><mesh>
    <source id="pos"><float_array id="pos-a" count="12">0 0 0 0.2 0 0 0 0.2 0 0 0 0.2</float_array>
      <technique_common><accessor source="#pos-a" count="4" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="vtx"><input semantic="POSITION" source="#pos"/></vertices>
    <triangles material="mat" count="4"><input semantic="VERTEX" source="#vtx" offset="0"/>
      <p>0 2 1 0 1 3 0 3 2 1 2 3</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="scene"><node id="n">
    <instance_geometry url="#tet"><bind_material><technique_common>
      <instance_material symbol="mat" target="#mat"/></technique_common></bind_material>
    </instance_geometry></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""

#: :data:`DAE` whose material draws image ``d`` (a texture a replay must carry to draw it)
DAE_TEXTURED = (
    DAE.replace(
        "<phong>\n    <diffuse><color>0.9 0.1 0.1 1</color></diffuse></phong>",
        '<phong><diffuse><texture texture="samp" texcoord="UV"/></diffuse></phong>',
    )
    .replace(
        '<profile_COMMON><technique sid="common">',
        '<profile_COMMON><newparam sid="surf"><surface type="2D"><init_from>d</init_from></surface>'
        '</newparam><newparam sid="samp"><sampler2D><source>surf</source></sampler2D></newparam>'
        '<technique sid="common">',
    )
    .replace(
        '<vertices id="vtx">',
        '<source id="uv"><float_array id="uv-a" count="8">0 0 1 0 0 1 1 1</float_array>'
        '<technique_common><accessor source="#uv-a" count="4" stride="2"><param name="S" '
        'type="float"/><param name="T" type="float"/></accessor></technique_common></source>'
        '<vertices id="vtx">',
    )
    .replace(
        '<input semantic="VERTEX" source="#vtx" offset="0"/>',
        '<input semantic="VERTEX" source="#vtx" offset="0"/>'
        '<input semantic="TEXCOORD" source="#uv" offset="0" set="0"/>',
    )
)
assert (
    'texture="samp"' in DAE_TEXTURED
    and "<sampler2D>" in DAE_TEXTURED
    and "TEXCOORD" in DAE_TEXTURED
)


# ------------------------------------------------------------------------------ helpers


def _payloads(data: bytes) -> list[bytes]:
    """A file's bytes and every base64 run in it, decoded (twice: data URIs inside msgpack)."""
    out = [data]
    for _ in range(2):
        found = []
        for chunk in out:
            for token in re.findall(rb"[A-Za-z0-9+/]{24,}={0,2}", chunk):
                with contextlib.suppress(binascii.Error, ValueError):
                    found.append(base64.b64decode(token + b"=" * (-len(token) % 4)))
        out += found
    return out


def leaked(folder: Path, marker: bytes = MARKER) -> list[str]:
    """Files under ``folder`` that hold ``marker``, raw or in base64 at any alignment."""
    encodings = [marker] + [base64.b64encode(b"x" * k + marker)[4:-4] for k in range(3)]
    bad = []
    for path in folder.rglob("*"):
        if path.is_file() and any(
            e in p for p in _payloads(path.read_bytes()) for e in encodings if e
        ):
            bad.append(str(path))
    return bad


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mmctrl: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture()
def world(tmp_path: Path) -> Path:
    """``secret.obj`` (and ``secret.txt``) outside ``robot/``; ``robot/inside.obj`` inside."""
    (tmp_path / "secret.obj").write_bytes(SECRET)
    (tmp_path / "secret.txt").write_bytes(SECRET)
    robot = tmp_path / "robot"
    robot.mkdir()
    (robot / "inside.obj").write_bytes(INSIDE)
    (tmp_path / "out").mkdir()
    return tmp_path


def write_urdf(folder: Path, mesh: str, name: str = "mm.urdf") -> Path:
    path = folder / name
    path.write_text(URDF.format(mesh=mesh), encoding="utf-8")
    return path


def fake_log(path: Path, spec: dict, robot_source: Path | str, n: int = 5) -> Path:
    """A short, well-formed log of ``robot_source`` standing still, naming ``spec``."""
    robot = load_robot(robot_source, visuals=False)
    m = len(robot.arm_joints)
    log = SimulationLog(
        t=np.linspace(0.0, 0.1, n),
        coords=np.zeros((n, robot.nv)),
        eta=np.zeros((n, robot.n)),
        tau=np.zeros((n, robot.n)),
        ref_pose=np.zeros((n, 3)),
        ref_velocity=np.zeros((n, 2)),
        q_d=np.zeros((n, m)),
        dq_d=np.zeros((n, m)),
        signals={},
        meta={"robot_spec": spec, "controller": "ctc", "scenario": "trust"},
    )
    return log.save(path)


def replay(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["replay", *args])
    return code, capsys.readouterr().err


# ------------------------------------------------------------------- meshes in a replay


def test_a_relative_mesh_beside_the_urdf_is_found_and_drawn(
    world: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = write_urdf(world / "robot", "inside.obj")
    robot = load_robot(urdf)
    meshes = [str(go.meshPath) for go in robot.visual_model.geometryObjects]
    assert str((world / "robot" / "inside.obj").resolve()) in meshes
    log = fake_log(world / "robot" / "ctc.npz", {"source": str(urdf)}, urdf)
    code, err = replay([str(log), "-o", str(world / "out" / "r.html")], capsys)
    assert code == 0, err
    # positive control: the detector finds a mesh that may be embedded
    assert leaked(world / "out", b"INSIDE-MARKER-4411") == [str(world / "out" / "r.html")]


@pytest.mark.parametrize("kind", ["absolute", "file-uri", "dotdot"])
def test_a_mesh_outside_the_urdf_folder_is_refused(
    world: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    mesh = {
        "absolute": str(world / "secret.obj"),
        "file-uri": f"file://{world / 'secret.obj'}",
        "dotdot": "../secret.obj",
    }[kind]
    urdf = write_urdf(world / "robot", mesh)
    log = fake_log(world / "robot" / "ctc.npz", {"source": str(urdf)}, urdf)
    out = world / "out" / "r.html"
    code, err = replay([str(log), "-o", str(out)], capsys)
    assert code == 2
    line = one_line_error(err)
    assert "secret.obj" in line and "--package-dir" in line and "package_dirs=" not in line
    assert not out.exists()
    assert leaked(world / "out") == []
    with pytest.raises(UntrustedFileError, match="outside the URDF's folder"):
        load_robot(urdf)


def test_physics_alone_never_opens_a_visual_mesh(world: Path) -> None:
    """Outside, missing: without drawing, visual meshes are not needed and not read."""
    for mesh in (str(world / "secret.obj"), "missing.obj", "package://nowhere/m.obj"):
        urdf = write_urdf(world / "robot", mesh)
        robot = load_robot(urdf, visuals=False)
        assert robot.visual_model is None and robot.radius == pytest.approx(0.1)
        with pytest.raises(UntrustedFileError):
            load_robot(urdf)


def test_run_without_a_replay_does_not_need_the_visual_meshes(world: Path) -> None:
    urdf = write_urdf(world / "robot", "missing.obj")
    scenario = world / "sc.toml"
    scenario.write_text(_scenario_text(urdf.name), encoding="utf-8")
    (world / "robot" / "sc.toml").write_text(scenario.read_text(), encoding="utf-8")
    result = subprocess.run(
        [sys.executable, "-m", "mmctrl.cli", "run", "robot/sc.toml", "--no-figures", "--quiet"]
        + ["--out", "out/run"],
        cwd=world,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    result = subprocess.run(
        [sys.executable, "-m", "mmctrl.cli", "run", "robot/sc.toml", "--no-figures", "--quiet"]
        + ["--out", "out/run2", "--replay", "out/run2/r.html"],
        cwd=world,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    line = one_line_error(result.stderr)
    assert "missing.obj" in line and "--package-dir" in line
    assert not (world / "out" / "run2" / "metrics.json").exists()  # refused before running


def _scenario_text(urdf: str, extra: str = "") -> str:
    return f"""name = "trust"
duration = 0.01
dt = 0.001
[robot]
urdf = "{urdf}"
{extra}
[reference.base]
type = "line"
start = [0.0, 0.0]
heading_deg = 0.0
speed = 0.2
[initial]
pose = [0.0, 0.05, 0.0]
[controllers.ctc]
kinematic = "kanayama"
"""


# ------------------------------------------------------------------------ package folders


@pytest.fixture()
def package(world: Path) -> Path:
    """``pkgs/mypkg/meshes/m.obj`` (the inside mesh) and a URDF naming it ``package://``."""
    meshes = world / "pkgs" / "mypkg" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "m.obj").write_bytes(INSIDE)
    write_urdf(world / "robot", "package://mypkg/meshes/m.obj")
    return world / "pkgs"


def _mesh_paths(robot: object) -> list[str]:
    return [str(go.meshPath) for go in robot.visual_model.geometryObjects]  # type: ignore[attr-defined]


def test_a_package_mesh_without_its_folder_names_the_flag(world: Path, package: Path) -> None:
    with pytest.raises(UntrustedFileError) as info:
        load_robot(world / "robot" / "mm.urdf")
    message = str(info.value)
    assert "mypkg" in message and "--package-dir" in message and "[robot] package_dirs" in message
    assert "package_dirs=" not in message and "\n" not in message


def test_package_dir_flag_resolves_a_package_mesh(
    world: Path, package: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = world / "robot" / "mm.urdf"
    assert main(["inspect", str(urdf), "--json"]) == 0  # physics needs no visual mesh
    capsys.readouterr()
    target = str((package / "mypkg" / "meshes" / "m.obj").resolve())
    assert target in _mesh_paths(load_robot(urdf, package_dirs=[package]))
    # the package folder itself (ROS style, DIR/rest when DIR is the package)
    assert target in _mesh_paths(load_robot(urdf, package_dirs=[package / "mypkg"]))
    log = fake_log(world / "robot" / "ctc.npz", {"source": str(urdf)}, urdf)
    out = world / "out" / "r.html"
    code, err = replay([str(log), "-o", str(out)], capsys)
    assert code == 2 and "mypkg" in one_line_error(err)
    code, err = replay([str(log), "-o", str(out), "--package-dir", str(package)], capsys)
    assert code == 0, err
    assert leaked(world / "out", b"INSIDE-MARKER-4411")


def test_ros_package_path_resolves_a_package_mesh(
    world: Path, package: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_PACKAGE_PATH", os.pathsep.join(["/nonexistent", str(package)]))
    robot = load_robot(world / "robot" / "mm.urdf")
    assert str((package / "mypkg" / "meshes" / "m.obj").resolve()) in _mesh_paths(robot)


def test_scenario_package_dirs_are_relative_to_the_scenario_file(
    world: Path, package: Path
) -> None:
    (world / "robot" / "sc.toml").write_text(
        _scenario_text("mm.urdf", 'package_dirs = ["../pkgs"]'), encoding="utf-8"
    )
    from mmctrl.studies.scenario import load_scenario

    scenario = load_scenario(world / "robot" / "sc.toml")
    assert scenario.robot_spec()["package_dirs"] == [str((world / "pkgs").resolve())]
    robot = assembly.build(scenario, visuals=True).robot
    assert str((package / "mypkg" / "meshes" / "m.obj").resolve()) in _mesh_paths(robot)
    assert assembly.build(scenario).robot.visual_model is None  # no drawing: no visual meshes
    with pytest.raises(ScenarioError, match="robot.package_dirs"):
        Scenario.from_dict({**scenario.table, "robot": {"urdf": "x.urdf", "package_dirs": 3}})


def test_a_symlink_inside_a_package_folder_pointing_outside_is_refused(
    world: Path, package: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mesh = package / "mypkg" / "meshes" / "m.obj"
    mesh.unlink()
    mesh.symlink_to(world / "secret.obj")
    urdf = world / "robot" / "mm.urdf"
    with pytest.raises(UntrustedFileError, match="outside"):
        load_robot(urdf, package_dirs=[package])
    log = fake_log(world / "robot" / "ctc.npz", {"source": str(urdf)}, urdf)
    out = world / "out" / "r.html"
    code, err = replay([str(log), "-o", str(out), "--package-dir", str(package)], capsys)
    assert code == 2
    assert "secret.obj" in one_line_error(err)
    assert not out.exists() and leaked(world / "out") == []


def test_every_robot_loading_subcommand_takes_package_dir() -> None:
    parser = build_parser()
    for argv in (
        ["inspect", "dual-arm"],
        ["run", "case-b"],
        ["compare", "case-b"],
        ["replay", "a.npz", "-o", "a.html"],
        ["sweep", "case-b", "--samples", "1", "--vary", "seed=choice(1)", "--out", "x"],
    ):
        args = parser.parse_args([*argv, "--package-dir", "a", "--package-dir", "b"])
        assert args.package_dir == ["a", "b"]


# -------------------------------------------------------------------------- DAE textures


def test_dae_textures_outside_the_folders_are_dropped_with_one_warning(
    world: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """robot/sub/tex.dae names the secret absolutely, as a file:// URI and as ../../secret.txt
    (which is where it lies), and a real texture inside the URDF's folder."""
    images = (
        f'<image id="a"><init_from>{world / "secret.txt"}</init_from></image>'
        '<image id="b"><init_from>../../secret.txt</init_from></image>'
        f'<image id="c"><init_from>file://{world / "secret.txt"}</init_from></image>'
        '<image id="d"><init_from>../tex.png</init_from></image>'
    )
    (world / "robot" / "tex.png").write_bytes(PNG)
    (world / "robot" / "sub").mkdir()
    dae = world / "robot" / "sub" / "tex.dae"
    dae.write_text(DAE_TEXTURED.format(images=images), encoding="utf-8")
    assert (dae.parent / "../../secret.txt").resolve() == (world / "secret.txt").resolve()
    urdf = write_urdf(world / "robot", "sub/tex.dae")
    log = fake_log(world / "robot" / "ctc.npz", {"source": str(urdf)}, urdf)
    out = world / "out" / "r.html"
    code, err = replay([str(log), "-o", str(out)], capsys)
    assert code == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("mmctrl: warning: ")]
    assert len(warnings) == 1 and "dropped" in warnings[0] and "secret.txt" in warnings[0]
    assert len(err.strip().splitlines()) == 1
    assert leaked(world / "out") == []
    pages = b"".join(_payloads(out.read_bytes()))
    assert base64.b64encode(PNG) in pages  # the texture inside the folder is kept
    assert b"secret.txt" not in pages  # the dropped images are gone from the embedded DAE
    # without roots, textures come only from the mesh's own folder tree
    with pytest.warns(AssetWarning, match="outside"):
        text, resources = dae_with_textures(dae, None)
    assert resources == {} and "secret.txt" not in text


def test_a_dae_texture_that_is_no_image_is_dropped(world: Path) -> None:
    (world / "robot" / "notimage.png").write_bytes(SECRET)
    dae = world / "robot" / "t.dae"
    dae.write_text(
        DAE.format(images='<image id="a"><init_from>notimage.png</init_from></image>'),
        encoding="utf-8",
    )
    with pytest.warns(AssetWarning, match="not a PNG"):
        text, resources = dae_with_textures(dae, [(world / "robot").resolve()])
    assert resources == {} and "notimage.png" not in text


# ---------------------------------------------------------------------- untrusted logs


def test_an_untrusted_log_naming_an_outside_urdf_is_refused(
    world: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    elsewhere = world / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "secret.obj").write_bytes(SECRET)
    urdf = write_urdf(elsewhere, "secret.obj")  # its mesh is beside it: fine for *its* owner
    logs = world / "mail"
    logs.mkdir()
    log = fake_log(logs / "ctc.npz", {"source": str(urdf)}, urdf)
    out = world / "out" / "r.html"
    code, err = replay([str(log), "-o", str(out)], capsys)
    assert code == 2
    line = one_line_error(err)
    assert "robot URDF" in line and "--package-dir" in line
    assert not out.exists() and leaked(world / "out") == []
    # package folders the log lists are confined the same way
    spec = {"source": "diff-drive-base", "package_dirs": [str(elsewhere)]}
    log = fake_log(logs / "ctc.npz", spec, "diff-drive-base")
    code, err = replay([str(log), "-o", str(out)], capsys)
    assert code == 2 and "package folder" in one_line_error(err)
    # a bundled robot is fine
    log = fake_log(logs / "ctc.npz", {"source": "diff-drive-base"}, "diff-drive-base")
    code, err = replay([str(log), "-o", str(out)], capsys)
    assert code == 0, err


def _patched_sizes(path: Path, member: str, size: int) -> None:
    """Make ``member`` of a zip declare ``size`` unpacked bytes (local and central headers)."""
    data = bytearray(path.read_bytes())
    name = member.encode()
    # (signature, offset of the unpacked size, offset of the name length, of the name)
    for signature, at, length_at, name_at in (
        (b"PK\x03\x04", 22, 26, 30),
        (b"PK\x01\x02", 24, 28, 46),
    ):
        start = 0
        while (start := data.find(signature, start)) >= 0:
            (length,) = struct.unpack_from("<H", data, start + length_at)
            if data[start + name_at : start + name_at + length] == name:
                struct.pack_into("<I", data, start + at, size)
            start += 4
    path.write_bytes(bytes(data))


def _npy_header(shape: tuple[int, ...]) -> bytes:
    header = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}"
    header += " " * (-(10 + len(header) + 1) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin-1")


def _bomb(path: Path, real_bytes: int) -> Path:
    """An .npz whose ``t`` is ``real_bytes`` of zeros (deflated to almost nothing)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        archive.writestr("meta.npy", _npy_header(()) + b"\0" * 8)
        with archive.open("t.npy", "w") as fh:
            fh.write(_npy_header((real_bytes // 8,)))
            chunk = bytes(1 << 24)
            for _ in range(real_bytes // len(chunk)):
                fh.write(chunk)
    return path


def _measured(argv: list[str], cwd: Path) -> tuple[int, str, float, float]:
    """(exit code, stderr, seconds, peak resident MB) of the CLI in a fresh subprocess."""
    probe = (
        "import resource, subprocess, sys, time\n"
        "start = time.monotonic()\n"
        "r = subprocess.run([sys.executable, '-m', 'mmctrl.cli', *sys.argv[1:]],"
        " capture_output=True, text=True)\n"
        "took = time.monotonic() - start\n"
        "rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024\n"
        "print(r.returncode, took, rss)\n"
        "sys.stderr.write(r.stderr)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe, *argv], cwd=cwd, capture_output=True, text=True, timeout=60
    )
    code, took, rss = result.stdout.split()
    return int(code), result.stderr, float(took), float(rss)


def test_a_zip_bomb_log_is_refused_quickly_with_little_memory(world: Path) -> None:
    real = _bomb(world / "real.npz", (1 << 30) + (1 << 24))  # 1.02 GiB of zeros, a few MB
    assert real.stat().st_size < 8 << 20
    declared = _bomb(world / "declared.npz", 1 << 24)
    _patched_sizes(declared, "t.npy", 0xFFFF_FFF0)  # declares 4 GB
    for path in (real, declared):
        start = time.monotonic()
        code, err, took, rss = _measured(["replay", str(path), "-o", "out/r.html"], world)
        assert code == 2, err
        line = one_line_error(err)
        assert "--max-log-mb" in line
        assert took < 5.0 and time.monotonic() - start < 10.0, took
        assert rss < 1024, rss
        print(f"{path.name}: refused in {took:.2f} s, peak RSS {rss:.0f} MB")
    assert not (world / "out" / "r.html").exists()


def test_log_headers_and_pickles_are_checked_before_loading(world: Path) -> None:
    base = fake_log(world / "ok.npz", {"source": "diff-drive-base"}, "diff-drive-base")
    SimulationLog.load(base)
    # an array header that declares far more than its member holds
    lying = world / "lying.npz"
    with zipfile.ZipFile(base) as src, zipfile.ZipFile(lying, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "t.npy":
                data = _npy_header((10**10,)) + data[-40:]
            dst.writestr(info.filename, data)
    with pytest.raises(MmctrlError, match="does not fit"):
        SimulationLog.load(lying)
    # an object (pickled) array, an unexpected member name, too many members
    import io

    buffer = io.BytesIO()
    np.save(buffer, np.array([object()], dtype=object), allow_pickle=True)
    cases = {
        "pickle": {"t.npy": buffer.getvalue()},
        "name": {"../evil.npy": b""},
        "count": {f"signal__{i}.npy": b"" for i in range(300)},
    }
    for case, members in cases.items():
        bad = world / f"{case}.npz"
        with zipfile.ZipFile(base) as src, zipfile.ZipFile(bad, "w") as dst:
            for info in src.infolist():
                if info.filename not in members:
                    dst.writestr(info.filename, src.read(info))
            for name, payload in members.items():
                dst.writestr(name, payload)
        with pytest.raises(MmctrlError, match="not a usable mmctrl simulation log"):
            SimulationLog.load(bad)


def test_run_with_package_dir_draws_the_package_mesh(world: Path, package: Path) -> None:
    (world / "robot" / "sc.toml").write_text(_scenario_text("mm.urdf"), encoding="utf-8")
    argv = [sys.executable, "-m", "mmctrl.cli", "run", "robot/sc.toml", "--no-figures"]
    argv += ["--quiet", "--out", "out/run", "--replay", "out/run/r.html"]
    result = subprocess.run(argv, cwd=world, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--package-dir" in one_line_error(result.stderr)
    result = subprocess.run(
        [*argv, "--package-dir", "pkgs"], cwd=world, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert leaked(world / "out", b"INSIDE-MARKER-4411") == [str(world / "out" / "run" / "r.html")]
    assert leaked(world / "out") == []


def test_an_unreadable_mesh_is_one_line_without_cpp_details(world: Path) -> None:
    (world / "robot" / "bad.stl").write_text("solid x\n garbage\n", encoding="utf-8")
    urdf = write_urdf(world / "robot", "bad.stl")
    with pytest.raises(MmctrlError) as info:
        load_robot(urdf)
    message = str(info.value)
    assert "bad.stl" in message and "\n" not in message
    assert "From file" not in message and ".cpp" not in message and "Hint" not in message
