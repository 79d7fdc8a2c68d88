"""No mesh format and no XML namespace leaks a file (docs/trust.md, "Mesh formats").

A secret lies outside the robot's folder; each hostile mesh names it in one of the ways a
loader follows (a glTF buffer or image ``uri``, a GLB's JSON chunk, an OBJ ``mtllib`` or an
``.mtl`` texture, a PLY ``TextureFile``, another format, a namespaced ``<visual>`` or
``<collision>``). Each is refused in one line (exit 2), the secret's bytes (raw and base64 at
every alignment) and the outside PLY's vertices are in no output, and, where strace exists,
no process of the command opens the secret. The positive controls (the same formats with
their references inside the folder) are drawn, which shows the detectors work.
"""

from __future__ import annotations

import base64
import json
import shutil
import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from test_trust_files import _payloads, _scenario_text, fake_log, leaked, one_line_error

from mmctrl.cli import main
from mmctrl.errors import RobotDescriptionError
from mmctrl.model.resources import MESH_FORMATS
from mmctrl.model.robot import load_robot
from mmctrl.model.urdf_check import check_urdf

pytest.importorskip("meshcat")

MARKER = b"TOPSECRET-7f3a9c"
SECRET = (MARKER + b"-") * 6 + b"do-not-leak-1234"  # 118 bytes
SECRET = SECRET[:108]  # 9 float32 vertices when read as a glTF buffer
# nine distinctive vertices (three triangles): what a PLY or glTF mesh draws; multiples of
# 1/4096, which every parser reads exactly (assimp's PLY reader rounds others off by an ulp)
VERTICES = (
    np.array(
        [
            [509, 961, 1415],
            [5967, 961, 1415],
            [509, 6423, 1415],
            [10973, 3233, 3651],
            [16027, 3233, 3651],
            [10973, 4603, 3651],
            [17347, 5513, 5967],
            [22807, 5513, 5967],
            [17347, 10973, 5967],
        ],
        dtype=np.float32,
    )
    / 4096
).astype(np.float32)

URDF = """<?xml version="1.0"?>
<robot name="mm">
  <link name="base_link">
    <visual><origin xyz="0 0 0.15"/><geometry><box size="0.6 0.4 0.2"/></geometry></visual>
    {element}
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
  <joint name="wheel_l_joint" type="continuous"><parent link="base_link"/><child link="wheel_l"/>
    <origin xyz="0 0.23 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="wheel_r_joint" type="continuous"><parent link="base_link"/><child link="wheel_r"/>
    <origin xyz="0 -0.23 0.1"/><axis xyz="0 1 0"/></joint>
</robot>
"""


def visual(mesh: str) -> str:
    return f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>'


def ply(vertices: np.ndarray, comment: str = "") -> bytes:
    head = ["ply", "format ascii 1.0"]
    if comment:
        head.append(f"comment {comment}")
    head += [f"element vertex {len(vertices)}", "property float x", "property float y"]
    head += ["property float z", f"element face {len(vertices) // 3}"]
    head += ["property list uchar int vertex_indices", "end_header"]
    rows = [" ".join(repr(float(c)) for c in v) for v in vertices]
    rows += [f"3 {3 * i} {3 * i + 1} {3 * i + 2}" for i in range(len(vertices) // 3)]
    return ("\n".join(head + rows) + "\n").encode()


def gltf(buffer_uri: str, image_uri: str | None = None) -> dict:
    doc: dict = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": buffer_uri, "byteLength": 108}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 108}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 9,
                "type": "VEC3",
                "min": [-1e38] * 3,
                "max": [1e38] * 3,
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    if image_uri is not None:
        doc["images"] = [{"uri": image_uri}]
    return doc


def glb(doc: dict, binary: bytes | None = None) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<I", len(text)) + b"JSON" + text
    if binary is not None:
        binary += b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<I", len(binary)) + b"BIN\0" + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


# a GLB whose first buffer is its binary chunk and whose second names an outside file
GLB_EXTERNAL = {
    **gltf(""),
    "buffers": [{"byteLength": 4}, {"uri": "../../secret_key.txt", "byteLength": 108}],
    "bufferViews": [{"buffer": 1, "byteOffset": 0, "byteLength": 108}],
}

DATA_URI = "data:application/octet-stream;base64," + base64.b64encode(VERTICES.tobytes()).decode()


def vertex_forms(vertices: np.ndarray) -> list[bytes]:
    """Byte runs a drawing of ``vertices`` holds (float32 or float64, by row or column)."""
    out = []
    for dtype in (np.float32, np.float64):
        v = vertices.astype(dtype)
        out += [v[:3].tobytes(), np.ascontiguousarray(v[:3].T).tobytes()]
    return out


def holds_vertices(folder: Path, vertices: np.ndarray = VERTICES) -> list[str]:
    forms = vertex_forms(vertices)
    return [
        str(p)
        for p in folder.rglob("*")
        if p.is_file() and any(f in chunk for chunk in _payloads(p.read_bytes()) for f in forms)
    ]


# --------------------------------------------------------------------------- the cases


@pytest.fixture()
def world(tmp_path: Path) -> Path:
    """``secret_key.txt``, ``secret.mtl``, ``secret.ply`` (the vertices) outside ``robot/``."""
    (tmp_path / "secret_key.txt").write_bytes(SECRET)
    (tmp_path / "secret.mtl").write_bytes(b"newmtl m\nKd 1 0 0\n# " + SECRET + b"\n")
    (tmp_path / "secret.ply").write_bytes(ply(VERTICES))
    (tmp_path / "robot" / "meshes").mkdir(parents=True)
    (tmp_path / "out").mkdir()
    return tmp_path


Writer = Callable[[Path], str]  # writes the robot's files, returns its extra URDF element


def _gltf_file(doc: dict) -> Writer:
    def write(world: Path) -> str:
        (world / "robot" / "meshes" / "part.gltf").write_text(json.dumps(doc))
        return visual("meshes/part.gltf")

    return write


def _file(name: str, data: bytes, element: str | None = None) -> Writer:
    def write(world: Path) -> str:
        (world / "robot" / "meshes" / name).write_bytes(data)
        return element.format(world=world) if element else visual(f"meshes/{name}")

    return write


def _obj_with_mtl(mtl: bytes) -> Writer:
    def write(world: Path) -> str:
        meshes = world / "robot" / "meshes"
        (meshes / "part.mtl").write_bytes(mtl)
        (meshes / "part.obj").write_text(OBJ.format(mtllib="part.mtl"))
        return visual("meshes/part.obj")

    return write


OBJ = "mtllib {mtllib}\nv 0 0 0\nv 0.2 0 0\nv 0 0.2 0\nusemtl m\nf 1 2 3\n"

HOSTILE: dict[str, Writer] = {
    "gltf-buffer": _gltf_file(gltf("../../secret_key.txt")),
    "gltf-buffer-percent": _gltf_file(gltf("..%2F..%2Fsecret_key.txt")),
    "gltf-buffer-absolute": lambda w: _gltf_file(gltf(str(w / "secret_key.txt")))(w),
    "gltf-buffer-file-uri": lambda w: _gltf_file(gltf(f"file://{w / 'secret_key.txt'}"))(w),
    "gltf-image": _gltf_file(gltf(DATA_URI, "../../secret_key.txt")),
    "glb-buffer": _file("part.glb", glb(GLB_EXTERNAL, b"\0" * 4)),
    "obj-mtllib": _file("part.obj", OBJ.format(mtllib="../../secret.mtl").encode()),
    "obj-mtllib-backslash": _file("part.obj", OBJ.format(mtllib="..\\..\\secret.mtl").encode()),
    "obj-mtl-texture": _obj_with_mtl(b"newmtl m\nKd 1 0 0\nmap_Kd -s 1 1 1 ../../secret_key.txt\n"),
    "ply-texture": _file("part.ply", ply(VERTICES[:3] * 0, "TextureFile ../../secret_key.txt")),
    "3ds": _file("part.3ds", SECRET),
    "x": _file("part.x", b"xof 0303txt 0032\n"),
    "no-extension": _file("part", SECRET),
    "namespaced-visual": _file(
        "unused.stl",
        b"",
        '<visual xmlns="urn:x"><geometry><mesh filename="{world}/secret.ply"/></geometry></visual>',
    ),
    "namespaced-collision": _file(
        "unused.stl",
        b"",
        '<collision xmlns="urn:x"><geometry><mesh filename="{world}/secret.ply"/></geometry>'
        "</collision>",
    ),
    "prefixed-visual": _file(
        "unused.stl",
        b"",
        '<x:visual xmlns:x="urn:x"><geometry><mesh filename="{world}/secret.ply"/></geometry>'
        "</x:visual>",
    ),
    "namespaced-geometry": _file(
        "unused.stl",
        b"",
        '<visual><geometry xmlns="urn:x"><mesh filename="{world}/secret.ply"/></geometry></visual>',
    ),
}

ACCEPTED: dict[str, Writer] = {
    "gltf-data-uri": _gltf_file(gltf(DATA_URI)),
    "gltf-buffer-inside": lambda w: (
        (w / "robot" / "meshes" / "part.bin").write_bytes(VERTICES.tobytes()),
        _gltf_file(gltf("part.bin"))(w),
    )[1],
    "glb-embedded": _file(
        "part.glb", glb({**gltf(""), "buffers": [{"byteLength": 108}]}, VERTICES.tobytes())
    ),
    "ply": _file("part.ply", ply(VERTICES)),
    "ply-upper-case": _file("PART.PLY", ply(VERTICES)),
}


def robot_with(world: Path, writer: Writer) -> tuple[Path, Path]:
    """A log of the plain robot, then the URDF rewritten with ``writer``'s element."""
    urdf = world / "robot" / "mm.urdf"
    urdf.write_text(URDF.format(element=""), encoding="utf-8")
    log = fake_log(world / "robot" / "ctc.npz", {"source": str(urdf)}, urdf)
    urdf.write_text(URDF.format(element=writer(world)), encoding="utf-8")
    return urdf, log


# ---------------------------------------------------------------------------- in process


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_mesh_naming_an_outside_file_is_refused_and_nothing_leaks(
    world: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    urdf, log = robot_with(world, HOSTILE[case])
    out = world / "out" / "r.html"
    code = main(["replay", str(log), "-o", str(out)])
    line = one_line_error(capsys.readouterr().err)
    assert code == 2, line
    if case.startswith(("namespaced", "prefixed")):
        assert "namespace" in line and "urn:x" in line, line
    elif case in ("3ds", "x", "no-extension"):
        assert "not accepted" in line and "glTF" in line and "STL" in line, line
    elif case == "gltf-buffer-file-uri":
        assert "neither data: nor a relative file name" in line, line
    else:
        assert "secret" in line and "outside the trusted folders" in line, line
    assert not out.exists()
    assert leaked(world / "out", MARKER) == []
    assert holds_vertices(world / "out") == []
    with pytest.raises(RobotDescriptionError):
        load_robot(urdf)


@pytest.mark.parametrize("case", sorted(ACCEPTED))
def test_a_mesh_with_its_references_inside_is_drawn(
    world: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    _, log = robot_with(world, ACCEPTED[case])
    out = world / "out" / "r.html"
    code = main(["replay", str(log), "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    assert holds_vertices(world / "out") == [str(out)]  # the detector sees a drawn mesh


def test_the_outside_ply_is_drawn_when_trusted(
    world: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Positive control of the namespace cases: the same PLY, un-namespaced and trusted."""
    _, log = robot_with(world, lambda w: visual(str(w / "secret.ply")))
    out = world / "out" / "r.html"
    assert main(["replay", str(log), "-o", str(out), "--package-dir", str(world)]) == 0
    assert holds_vertices(world / "out") == [str(out)]
    capsys.readouterr()


def test_namespaced_gazebo_extensions_are_allowed(tmp_path: Path) -> None:
    gazebo = (
        '<gazebo xmlns:sensor="urn:sensor"><sensor:ray name="laser"><origin xyz="0 0 0"/>'
        "</sensor:ray></gazebo>"
    )
    urdf = tmp_path / "mm.urdf"
    urdf.write_text(URDF.format(element="").replace("</robot>", gazebo + "</robot>"))
    assert check_urdf(urdf).name == "mm"


def test_every_accepted_format_is_named_in_the_docs() -> None:
    text = (Path(__file__).parents[1] / "docs" / "trust.md").read_text()
    for ext in MESH_FORMATS:
        assert f"`{ext}`" in text


# ------------------------------------------------------------------------- strace


STRACE = shutil.which("strace")


def opened(argv: list[str], cwd: Path, trace: Path) -> tuple[int, str, list[str]]:
    """Exit code, stderr and every path opened by ``mmctrl ARGV`` and its children."""
    result = subprocess.run(
        [STRACE or "strace", "-f", "-qq", "-e", "trace=open,openat,openat2,creat", "-o"]
        + [str(trace), sys.executable, "-m", "mmctrl.cli", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = trace.read_text(errors="replace").splitlines()
    return result.returncode, result.stderr, lines


@pytest.mark.skipif(STRACE is None, reason="strace is not installed")
@pytest.mark.parametrize(
    ("case", "command"),
    [
        ("gltf-buffer", "replay"),
        ("gltf-buffer", "run"),
        ("glb-buffer", "replay"),
        ("obj-mtllib", "replay"),
        ("obj-mtl-texture", "replay"),
        ("ply-texture", "replay"),
        ("namespaced-visual", "inspect"),
        ("namespaced-visual", "replay"),
        ("namespaced-collision", "inspect"),
    ],
)
def test_no_process_opens_the_outside_file(world: Path, case: str, command: str) -> None:
    urdf, log = robot_with(world, HOSTILE[case])
    argv = {
        "replay": ["replay", str(log), "-o", "out/r.html"],
        "inspect": ["inspect", str(urdf)],
        "run": ["run", "sc.toml", "--controller", "ctc", "--duration", "0.01", "--no-figures"]
        + ["--quiet", "--out", "out/run", "--replay", "out/run/replay.html"],
    }[command]
    (world / "sc.toml").write_text(_scenario_text(str(urdf)), encoding="utf-8")
    code, err, lines = opened(argv, world, world / "trace.txt")
    assert code == 2, err
    one_line_error(err)
    assert any("mm.urdf" in line for line in lines)  # the trace works
    secrets = ("secret_key.txt", "secret.mtl", "secret.ply")
    assert [line for line in lines if any(s in line for s in secrets)] == []
    assert leaked(world / "out", MARKER) == [] and holds_vertices(world / "out") == []


@pytest.mark.skipif(STRACE is None, reason="strace is not installed")
def test_a_dae_texture_outside_is_never_opened(world: Path) -> None:
    """COLLADA stays accepted: assimp reads no texture, the viewer drops the outside one."""
    from test_trust_files import DAE

    (world / "secret.png").write_bytes(b"\x89PNG\r\n\x1a\n" + SECRET)
    images = '<image id="img"><init_from>../../secret.png</init_from></image>'
    _, log = robot_with(world, _file("part.dae", DAE.format(images=images).encode()))
    code, err, lines = opened(["replay", str(log), "-o", "out/r.html"], world, world / "t.txt")
    assert code == 0, err
    assert "dropped" in err
    assert any("part.dae" in line for line in lines)  # the trace works
    assert [line for line in lines if "secret.png" in line] == []
    assert leaked(world / "out", MARKER) == []
