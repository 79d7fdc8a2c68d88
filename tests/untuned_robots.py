"""Robots and scenarios nobody tuned the controllers for, written by the tests (issue 24).

* :func:`tri_arm_urdf`: a dual 3-link-arm differential-drive platform whose URDF gives
  its arm joints 200 N m / 10 rad/s (wheels 15 N m / 30 rad/s), driven along a
  figure-eight with payload steps (:func:`tri_arm_scenario`);
* :func:`fetch_like_urdf`: a Fetch-like robot with Fetch's numbers (fetch_ros's
  ``fetch_description/robots/fetch.urdf``: 70.13 kg base, 8.85 N m / 17.4 rad/s wheels of
  r = 0.0613 m (the wheel meshes' radius) 0.37476 m apart, the torso lift's 450 N / 0.1 m/s
  over 0 to 0.38615 m, the head's 0.32 / 0.68 N m, the arm's 33.82 to 7.36 N m and ranges,
  its link masses); from rest onto a 0.4 m/s circle, 1.5 kg payload at 3 s
  (:func:`fetch_like_scenario`). No file of Fetch's is copied: the numbers are rewritten
  here, the geometry simplified (boxes and cylinders; joint offsets along the chain).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["fetch_like_scenario", "fetch_like_urdf", "tri_arm_scenario", "tri_arm_urdf"]


def _inertial(mass: float, xyz: str, ixx: float, iyy: float, izz: float) -> str:
    return (
        f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>'
    )


def _wheel(side: str, y: float, radius: float, mass: float, effort: float, speed: float) -> str:
    cyl = f'<geometry><cylinder radius="{radius}" length="0.04"/></geometry>'
    org = '<origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>'
    return f"""
  <joint name="{side}_wheel_joint" type="continuous">
    <parent link="base_link"/><child link="{side}_wheel_link"/>
    <origin xyz="0 {y} 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="{effort}" velocity="{speed}"/>
  </joint>
  <link name="{side}_wheel_link">
    {_inertial(mass, "0 0 0", mass * radius**2 / 4, mass * radius**2 / 2, mass * radius**2 / 4)}
    <visual>{org}{cyl}</visual><collision>{org}{cyl}</collision>
  </link>"""


def _rod(mass: float, length: float) -> str:
    """A link along +x: its inertial (a slender rod of ``mass`` and ``length``)."""
    i = mass * length**2 / 12
    return _inertial(mass, f"{length / 2} 0 0", 1e-3 * mass, i, i)


def _link(name: str, mass: float, length: float) -> str:
    geo = f'<geometry><box size="{length} 0.05 0.05"/></geometry>'
    org = f'<origin xyz="{length / 2} 0 0" rpy="0 0 0"/>'
    return (
        f'<link name="{name}">{_rod(mass, length)}<visual>{org}{geo}</visual>'
        f"<collision>{org}{geo}</collision></link>"
    )


def _joint(
    name: str, parent: str, child: str, xyz: str, axis: str, lim: tuple[float, float, float, float]
) -> str:
    lower, upper, effort, speed = lim
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
        f'<limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="{speed}"/></joint>'
    )


def _base(name: str, mass: float, box: tuple[float, float, float], cz: float) -> str:
    a, b, c = box
    ixx, iyy, izz = (
        mass * (b * b + c * c) / 12,
        mass * (a * a + c * c) / 12,
        mass * (a * a + b * b) / 12,
    )
    geo = f'<geometry><box size="{a} {b} {c}"/></geometry>'
    org = f'<origin xyz="0 0 {cz}" rpy="0 0 0"/>'
    return (
        f'<?xml version="1.0"?>\n<robot name="{name}">\n  <link name="base_link">'
        f"{_inertial(mass, f'0 0 {cz}', ixx, iyy, izz)}<visual>{org}{geo}</visual>"
        f"<collision>{org}{geo}</collision></link>"
    )


def tri_arm_urdf(folder: Path) -> Path:
    """The dual 3-link-arm platform (45 kg, r = 0.1 m, half-track 0.3 m; arms of 0.4,
    0.35, 0.25 m and 3, 2, 1 kg, pitch-pitch-pitch, 200 N m / 10 rad/s, +-2.8 rad)."""
    parts = [_base("tri_arm_platform", 45.0, (0.8, 0.5, 0.25), 0.12)]
    parts += [
        _wheel("right", -0.3, 0.1, 1.5, 15.0, 30.0),
        _wheel("left", 0.3, 0.1, 1.5, 15.0, 30.0),
    ]
    lim = (-2.8, 2.8, 200.0, 10.0)
    for arm, y in (("right", -0.2), ("left", 0.2)):
        parent = "base_link"
        xyz = f"0.2 {y} 0.3"
        for k, (length, mass) in enumerate(((0.4, 3.0), (0.35, 2.0), (0.25, 1.0)), start=1):
            child = f"{arm}_arm_link{k}"
            parts.append(_joint(f"{arm}_arm_joint{k}", parent, child, xyz, "0 1 0", lim))
            parts.append(_link(child, mass, length))
            parent, xyz = child, f"{length} 0 0"
    parts.append("</robot>\n")
    path = folder / "tri_arm_platform.urdf"
    path.write_text("\n".join(parts))
    return path


def tri_arm_scenario(folder: Path, urdf: Path, duration: float = 12.0) -> Path:
    """A figure-eight (0.8 m lobes, 16 s period) from rest on its start, the arms waving
    (0.5 rad, 0.8 rad/s), payload steps of 2 kg on each hand at 3 s and 2 kg more at 7 s."""
    text = f"""
name = "tri-arm-eight"
description = "A dual 3-link-arm platform nobody tuned for, on a figure-eight with payload steps."
duration = {duration}
dt = 0.001
seed = 0

[robot]
urdf = "{urdf}"

[reference.base]
type = "lemniscate"
center = [0.0, 0.0]
size = 0.8
period = 16.0

[reference.arms.right_arm]
offset = [0.3, -0.6, 0.4]
amplitude = 0.5
frequency = 0.8
phase = [0.0, 1.0, 2.0]

[reference.arms.left_arm]
offset = [0.3, -0.6, 0.4]
amplitude = 0.5
frequency = 0.8
phase = [0.0, 1.0, 2.0]

[initial]
pose = [0.0, 0.0, 45.0]
arms = {{ right_arm = [0.3, -0.17926, 0.85465], left_arm = [0.3, -0.17926, 0.85465] }}

[[uncertainty]]
time = 3.0
link_mass = {{ right_arm_link3 = 2.0, left_arm_link3 = 2.0 }}

[[uncertainty]]
time = 7.0
link_mass = {{ right_arm_link3 = 2.0, left_arm_link3 = 2.0 }}

[controllers.ctc]
[controllers.bsc]
[controllers.nn]
[controllers.smnn]
[controllers.hsmnn]
"""
    path = folder / "tri-arm-eight.toml"
    path.write_text(text)
    return path


#: Fetch's arm joints (fetch.urdf): name, axis, offset from the previous joint [m],
#: lower, upper [rad] (None: continuous), effort [N m], velocity [rad/s], child mass [kg]
FETCH_ARM = (
    ("shoulder_pan_joint", "0 0 1", "0.119525 0 0.34858", -1.6056, 1.6056, 33.82, 1.256, 2.5587),
    ("shoulder_lift_joint", "0 1 0", "0.117 0 0.06", -1.221, 1.518, 131.76, 1.454, 2.6615),
    ("upperarm_roll_joint", "1 0 0", "0.219 0 0", -6.2832, 6.2832, 76.94, 1.571, 2.3311),
    ("elbow_flex_joint", "0 1 0", "0.133 0 0", -2.251, 2.251, 66.18, 1.521, 2.1299),
    ("forearm_roll_joint", "1 0 0", "0.197 0 0", -6.2832, 6.2832, 29.35, 1.571, 1.6563),
    ("wrist_flex_joint", "0 1 0", "0.1245 0 0", -2.16, 2.16, 25.7, 2.268, 1.725),
    ("wrist_roll_joint", "1 0 0", "0.1385 0 0", -6.2832, 6.2832, 7.36, 2.268, 0.1354),
)
#: the next joint's offset along x, for each link's rod (the last: the gripper's 0.16645)
_FETCH_NEXT = (0.117, 0.219, 0.133, 0.197, 0.1245, 0.1385, 0.16645)


def fetch_like_urdf(folder: Path) -> Path:
    """A Fetch-like robot with Fetch's masses and limits (module docstring); the base's
    axle 0.0553 m up as Fetch's, a 1.5175 kg gripper link at the wrist."""
    parts = [_base("fetch_like", 70.1294, (0.5, 0.5, 0.35), 0.2)]
    parts += [
        _wheel("r", -0.18738, 0.0613, 4.3542, 8.85, 17.4),
        _wheel("l", 0.18738, 0.0613, 4.3542, 8.85, 17.4),
    ]
    geo = '<geometry><box size="0.2 0.2 0.5"/></geometry>'
    parts.append(
        '<joint name="torso_lift_joint" type="prismatic"><parent link="base_link"/>'
        '<child link="torso_lift_link"/><origin xyz="-0.086875 0 0.377425" rpy="0 0 0"/>'
        '<axis xyz="0 0 1"/><limit lower="0" upper="0.38615" effort="450.0" velocity="0.1"/>'
        '</joint><link name="torso_lift_link">'
        + _inertial(10.7796, "0 0 0.2935", 0.3, 0.3, 0.05)
        + f'<visual><origin xyz="0 0 0.25" rpy="0 0 0"/>{geo}</visual></link>'
    )
    parts.append(
        _joint(
            "head_pan_joint",
            "torso_lift_link",
            "head_pan_link",
            "0.053125 0 0.603",
            "0 0 1",
            (-1.57, 1.57, 0.32, 1.57),
        )
        + '<link name="head_pan_link">'
        + _inertial(2.2556, "0.0321 0.0161 0.039", 0.013, 0.013, 0.012)
        + "</link>"
        + _joint(
            "head_tilt_joint",
            "head_pan_link",
            "head_tilt_link",
            "0.14253 0 0.058",
            "0 1 0",
            (-0.76, 1.45, 0.68, 1.57),
        )
        + '<link name="head_tilt_link">'
        + _inertial(0.9087, "0.0081 0.0025 0.0113", 0.0016, 0.0016, 0.002)
        + "</link>"
    )
    parent = "torso_lift_link"
    for (name, axis, xyz, lower, upper, effort, speed, mass), length in zip(FETCH_ARM, _FETCH_NEXT):
        child = name.replace("_joint", "_link")
        if name == "shoulder_pan_joint":
            xyz = "0.119525 0 0.34858"
        parts.append(_joint(name, parent, child, xyz, axis, (lower, upper, effort, speed)))
        parts.append(_link(child, mass, length))
        parent = child
    parts.append(
        '<joint name="gripper_axis" type="fixed"><parent link="wrist_roll_link"/>'
        '<child link="gripper_link"/><origin xyz="0.16645 0 0" rpy="0 0 0"/></joint>'
        '<link name="gripper_link">'
        + _inertial(1.5175, "-0.09 0 0", 0.0013, 0.0019, 0.0024)
        + "</link>"
    )
    parts.append("</robot>\n")
    path = folder / "fetch_like.urdf"
    path.write_text("\n".join(parts))
    return path


def fetch_like_scenario(
    folder: Path, urdf: Path, engine: str = "reduced", duration: float = 10.0
) -> Path:
    """From rest on a 0.4 m/s circle of 2 m radius (its start point and heading), the arm
    held in a tucked pose, the torso at 0.1 m; a 1.5 kg payload in the gripper at 3 s."""
    pose = "[0.0, 0.3, 0.0, 1.0, 0.0, 0.5, 0.0]"
    text = f"""
name = "fetch-like-circle"
description = "A Fetch-like robot from rest onto a 0.4 m/s circle, 1.5 kg payload at 3 s."
duration = {duration}
dt = 0.001
seed = 0

[robot]
urdf = "{urdf}"

[reference.base]
type = "circle"
center = [0.0, 2.0]
radius = 2.0
speed = 0.4

[reference.arms.torso]
offset = 0.1

[reference.arms.arm]
offset = {pose}

[initial]
pose = [0.0, 0.0, 0.0]
arms = {{ torso = 0.1, arm = {pose} }}

[[uncertainty]]
time = 3.0
link_mass = {{ gripper_link = 1.5 }}

[plant]
engine = "{engine}"

[controllers.ctc]
[controllers.bsc]
[controllers.nn]
[controllers.smnn]
[controllers.hsmnn]
"""
    path = folder / f"fetch-like-{engine}.toml"
    path.write_text(text)
    return path
