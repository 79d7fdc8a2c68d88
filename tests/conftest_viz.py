"""Helpers for the visualisation tests: a small robot, trajectories, headless Chromium.

Imported by ``tests/test_viz_*.py`` (not a pytest ``conftest``: the names stay local).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

# the headless Chromium's flags, one list with benchmarks/replay_size.py (tests import them here)
from mmctrl.viz.chromium import CHROMIUM_FLAGS, OFFLINE_FLAGS  # noqa: F401

#: The probe colour: no overlay, background or GUI element of meshcat comes close to it.
PROBE_RGB = (230 / 255, 30 / 255, 30 / 255)

MINI_URDF = """<?xml version="1.0"?>
<robot name="mini_mm">
  <material name="body"><color rgba="0.9 0.12 0.12 1"/></material>
  <material name="tyre"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="arm"><color rgba="0.2 0.3 0.9 1"/></material>
  <link name="base_link">
    <visual><origin xyz="0 0 0.15"/><geometry><box size="0.6 0.4 0.2"/></geometry>
      <material name="body"/></visual>
    <inertial><mass value="20"/>
      <inertia ixx="0.4" iyy="0.6" izz="0.9" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="wheel_l">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry>
      <material name="tyre"/></visual>
    <inertial><mass value="1"/>
      <inertia ixx="0.003" iyy="0.005" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="wheel_r">
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.05"/></geometry>
      <material name="tyre"/></visual>
    <inertial><mass value="1"/>
      <inertia ixx="0.003" iyy="0.005" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link1">
    <visual><origin xyz="0 0 0.2"/><geometry><box size="0.08 0.08 0.4"/></geometry>
      <material name="arm"/></visual>
    <inertial><origin xyz="0 0 0.2"/><mass value="2"/>
      <inertia ixx="0.03" iyy="0.03" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="link2">
    <visual><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.06 0.06"/></geometry>
      <material name="arm"/></visual>
    <visual><origin xyz="0.3 0 0"/><geometry><sphere radius="0.05"/></geometry>
      <material name="body"/></visual>
    <inertial><origin xyz="0.15 0 0"/><mass value="1"/>
      <inertia ixx="0.001" iyy="0.008" izz="0.008" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wheel_l_joint" type="continuous"><parent link="base_link"/><child link="wheel_l"/>
    <origin xyz="0 0.23 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="wheel_r_joint" type="continuous"><parent link="base_link"/><child link="wheel_r"/>
    <origin xyz="0 -0.23 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="arm_j1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0.1 0 0.25"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <joint name="arm_j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="30" velocity="2"/></joint>
</robot>
"""


def load_mini_robot(folder: Path) -> tuple[object, object]:
    """Write the URDF to ``folder`` and load (model, visual_model) with a planar root."""
    import pinocchio as pin

    path = folder / "mini_mm.urdf"
    path.write_text(MINI_URDF, encoding="utf-8")
    model = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
    visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL)
    return model, visual


def circle_trajectory(
    model: object, duration: float = 20.0, rate_hz: float = 1000.0, radius: float = 1.5, phase=0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base on 3/4 of a circle (tangent heading), arm joints as sines, wheels spinning.

    Returns ``t (N,)``, ``q (N, nq)`` and the reference ``xy (N, 2)`` (the path, shifted 5 cm).
    """
    n = int(round(duration * rate_hz)) + 1
    t = np.linspace(0.0, duration, n)
    th = 1.5 * np.pi * t / duration + phase
    x = radius * np.sin(th)
    y = radius * (1.0 - np.cos(th))
    q = np.zeros((n, model.nq))  # type: ignore[attr-defined]
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = x, y, np.cos(th), np.sin(th)
    for name, value in (("arm_j1", 0.8 * np.sin(t)), ("arm_j2", 0.5 * np.sin(2 * t))):
        q[:, model.idx_qs[model.getJointId(name)]] = value  # type: ignore[attr-defined]
    for name in ("wheel_l_joint", "wheel_r_joint"):
        i = model.idx_qs[model.getJointId(name)]  # type: ignore[attr-defined]
        q[:, i], q[:, i + 1] = np.cos(10 * th), np.sin(10 * th)
    ref = np.column_stack([x, y]) + 0.05
    return t, q, ref


# -- headless Chromium ------------------------------------------------------------------------


def chromium_or_skip() -> str:
    exe = shutil.which("chromium")
    if exe is None:
        pytest.skip("chromium not installed (`make browser` installs Debian's chromium)")
    return exe


def run_chromium(
    url: str,
    action: list[str],
    *,
    extra: list[str] | None = None,
    budget_ms: int = 2000,
    attempts: int = 2,
) -> subprocess.CompletedProcess[str]:
    """Run headless Chromium once (retry once if it hangs), fresh profile each time."""
    exe = chromium_or_skip()
    last: subprocess.CompletedProcess[str] | None = None
    for _ in range(attempts):
        with tempfile.TemporaryDirectory(prefix="mmctrl-chromium-") as profile:
            cmd = [
                "timeout",
                "60",
                exe,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--virtual-time-budget={budget_ms}",
                *(extra or []),
                *action,
                url,
            ]
            last = subprocess.run(
                cmd, capture_output=True, text=True, timeout=90, stdin=subprocess.DEVNULL
            )
        if last.returncode == 0:
            return last
    assert last is not None
    raise AssertionError(f"chromium failed (status {last.returncode}):\n{last.stderr[-2000:]}")


def screenshot(
    url: str, out: Path, *, extra: list[str] | None = None, budget_ms: int = 2000
) -> np.ndarray:
    """Screenshot ``url`` at 800x600 into ``out``; return the RGB pixels."""
    from PIL import Image

    run_chromium(url, [f"--screenshot={out}"], extra=extra, budget_ms=budget_ms)
    assert out.is_file(), "chromium wrote no screenshot"
    return np.asarray(Image.open(out).convert("RGB")).astype(int)


def colour_mask(img: np.ndarray, rgb: tuple[float, float, float], *, legend: bool = True):
    """Pixels whose hue is close to ``rgb`` (any shading); the legend corner is ignored."""
    target = np.asarray(rgb, dtype=float)
    target = target / np.linalg.norm(target)
    pix = img.astype(float)
    norm = np.linalg.norm(pix, axis=2)
    cos = (pix @ target) / np.maximum(norm, 1e-9)
    mask = (cos > 0.985) & (norm > 60)
    if legend:
        mask[:160, :260] = False  # legend box (its swatches use the robots' colours)
    return mask


def red_mask(img: np.ndarray, *, legend: bool = True) -> np.ndarray:
    """Pixels of the probe red, under any lighting: red dominant, green and blue low."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mask = (r > 90) & (g < 0.45 * r) & (b < 0.45 * r)
    if legend:
        mask = mask.copy()
        mask[:160, :260] = False
    return mask


def centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


TETRA_STL = """solid tet
facet normal 0 0 -1
 outer loop
  vertex 0 0 0
  vertex 0.2 0 0
  vertex 0 0.2 0
 endloop
endfacet
facet normal 0 -1 0
 outer loop
  vertex 0 0 0
  vertex 0.2 0 0
  vertex 0 0 0.2
 endloop
endfacet
facet normal -1 0 0
 outer loop
  vertex 0 0 0
  vertex 0 0.2 0
  vertex 0 0 0.2
 endloop
endfacet
facet normal 1 1 1
 outer loop
  vertex 0.2 0 0
  vertex 0 0.2 0
  vertex 0 0 0.2
 endloop
endfacet
endsolid tet
"""

TETRA_DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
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


def load_mesh_robot(folder: Path) -> tuple[object, object]:
    """A platform whose visuals are an STL (scaled x2) and a Collada mesh, absolute paths."""
    import pinocchio as pin

    (folder / "tet.stl").write_text(TETRA_STL, encoding="utf-8")
    (folder / "tet.dae").write_text(TETRA_DAE, encoding="utf-8")
    urdf = folder / "meshy.urdf"
    urdf.write_text(
        f"""<?xml version="1.0"?>
<robot name="meshy">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="base_link">
    <visual><geometry><mesh filename="{folder / "tet.stl"}" scale="2 2 2"/></geometry>
      <material name="grey"/></visual>
    <visual><origin xyz="0.5 0 0"/><geometry><mesh filename="{folder / "tet.dae"}"/></geometry>
    </visual>
    <inertial><mass value="1"/>
      <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
</robot>
""",
        encoding="utf-8",
    )
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelPlanar())
    visual = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL)
    return model, visual
