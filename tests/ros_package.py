"""A Fetch-like ROS package made in a test folder (issue 26): ``NAME/package.xml``,
``NAME/robots/NAME.urdf`` with ``package://NAME/meshes/...`` STL collision meshes and
COLLADA visuals, mesh-only driving wheels (a cylinder of radius :data:`WHEEL_RADIUS`), a
torso lift with a prismatic cover that mimics it (the bellows), a two-joint head, a
three-joint arm and a gripper finger link whose inertia breaks the triangle inequality
(as Fetch's ``r_gripper_finger_link`` does)."""

from __future__ import annotations

from pathlib import Path

NAME = "fetchlike_description"
WHEEL_RADIUS = 0.06  # [m] of the wheel mesh (a cylinder)

PACKAGE_XML = f"""<?xml version="1.0"?>
<package format="2">
  <name>{NAME}</name>
  <version>0.0.1</version>
  <description>A Fetch-like robot for the tests</description>
  <maintainer email="nobody@example.com">nobody</maintainer>
  <license>BSD</license>
  <buildtool_depend>catkin</buildtool_depend>
</package>
"""


def _inertial(mass: float, i: float = 0.01) -> str:
    return (
        f'<inertial><mass value="{mass}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" '
        'ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def _link(name: str, mass: float, visual: str | None = None, collision: str | None = None) -> str:
    parts = [f'<link name="{name}">', _inertial(mass)]
    if visual:
        parts.append(
            f'<visual><geometry><mesh filename="package://{NAME}/meshes/{visual}"/></geometry>'
            "</visual>"
        )
    if collision:
        parts.append(
            f'<collision><geometry><mesh filename="package://{NAME}/meshes/{collision}"/>'
            "</geometry></collision>"
        )
    parts.append("</link>")
    return "".join(parts)


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: str,
    axis: str,
    limit: str = "",
    extra: str = "",
) -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>{limit}{extra}</joint>'
    )


def _urdf(mimic: bool) -> str:
    wheel = (
        f'<link name="{{side}}_wheel_link">{_inertial(4.0, 0.005)}'
        f'<visual><geometry><mesh filename="package://{NAME}/meshes/wheel.dae"/></geometry>'
        "</visual>"
        f'<collision><geometry><mesh filename="package://{NAME}/meshes/wheel.stl"/></geometry>'
        "</collision></link>"
    )
    bellows_extra = '<mimic joint="torso_lift_joint" multiplier="0.5"/>' if mimic else ""
    finger = (
        '<link name="gripper_finger_link"><inertial><mass value="0.1"/>'
        '<inertia ixx="0.002" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    )
    body = [
        _link("base_link", 60.0, "base.dae", "base.stl"),
        wheel.format(side="r"),
        wheel.format(side="l"),
        _joint(
            "r_wheel_joint",
            "continuous",
            "base_link",
            "r_wheel_link",
            "0 -0.19 0.06",
            "0 1 0",
            '<limit effort="8.85" velocity="17.4"/>',
        ),
        _joint(
            "l_wheel_joint",
            "continuous",
            "base_link",
            "l_wheel_link",
            "0 0.19 0.06",
            "0 1 0",
            '<limit effort="8.85" velocity="17.4"/>',
        ),
        _link("torso_lift_link", 10.0, "box.dae", "box.stl"),
        _joint(
            "torso_lift_joint",
            "prismatic",
            "base_link",
            "torso_lift_link",
            "-0.09 0 0.38",
            "0 0 1",
            '<limit effort="450" lower="0" upper="0.386" velocity="0.1"/>',
        ),
        _link("bellows_link", 0.2),
        _joint(
            "bellows_joint",
            "prismatic",
            "base_link",
            "bellows_link",
            "-0.09 0 0.3",
            "0 0 -1",
            '<limit effort="5" lower="0" upper="0.4" velocity="0.1"/>',
            bellows_extra,
        ),
        _link("head_pan_link", 2.0, "box.dae", "box.stl"),
        _joint(
            "head_pan_joint",
            "revolute",
            "torso_lift_link",
            "head_pan_link",
            "0.05 0 0.6",
            "0 0 1",
            '<limit effort="0.32" lower="-1.57" upper="1.57" velocity="1.57"/>',
        ),
        _link("head_tilt_link", 1.0),
        _joint(
            "head_tilt_joint",
            "revolute",
            "head_pan_link",
            "head_tilt_link",
            "0.14 0 0.06",
            "0 1 0",
            '<limit effort="0.68" lower="-0.76" upper="1.45" velocity="1.57"/>',
        ),
        _link("shoulder_pan_link", 2.5, "box.dae", "box.stl"),
        _joint(
            "shoulder_pan_joint",
            "revolute",
            "torso_lift_link",
            "shoulder_pan_link",
            "0.12 0 0.35",
            "0 0 1",
            '<limit effort="33.82" lower="-1.6" upper="1.6" velocity="1.256"/>',
        ),
        _link("shoulder_lift_link", 2.0),
        _joint(
            "shoulder_lift_joint",
            "revolute",
            "shoulder_pan_link",
            "shoulder_lift_link",
            "0.12 0 0.06",
            "0 1 0",
            '<limit effort="131.76" lower="-1.2" upper="1.5" velocity="1.454"/>',
        ),
        _link("elbow_flex_link", 1.5),
        _joint(
            "elbow_flex_joint",
            "revolute",
            "shoulder_lift_link",
            "elbow_flex_link",
            "0.35 0 0",
            "0 1 0",
            '<limit effort="66.18" lower="-2.25" upper="2.25" velocity="1.521"/>',
        ),
        finger,
        '<joint name="finger_joint" type="fixed"><parent link="elbow_flex_link"/>'
        '<child link="gripper_finger_link"/><origin xyz="0.3 0 0"/></joint>',
    ]
    return '<?xml version="1.0"?>\n<robot name="fetchlike">\n' + "\n".join(body) + "\n</robot>\n"


def make_package(root: Path, *, mimic: bool = True) -> Path:
    """The package ``root/NAME`` (made once per ``root``) and its URDF's path.

    ``mimic``: the bellows joint carries ``<mimic joint="torso_lift_joint"/>`` (Fetch's own
    URDF has none)."""
    import trimesh

    package = root / NAME
    (package / "robots").mkdir(parents=True, exist_ok=True)
    (package / "meshes").mkdir(exist_ok=True)
    (package / "package.xml").write_text(PACKAGE_XML, encoding="utf-8")
    wheel = trimesh.creation.cylinder(radius=WHEEL_RADIUS, height=0.05, sections=48)
    wheel.apply_transform(trimesh.transformations.rotation_matrix(1.5707963267948966, [1, 0, 0]))
    box = trimesh.creation.box(extents=(0.5, 0.4, 0.3))
    for name, mesh in (("wheel", wheel), ("base", box), ("box", box)):
        mesh.export(package / "meshes" / f"{name}.stl")
        (package / "meshes" / f"{name}.dae").write_bytes(trimesh.exchange.dae.export_collada(mesh))
    urdf = package / "robots" / f"{NAME.removesuffix('_description')}.urdf"
    urdf.write_text(_urdf(mimic), encoding="utf-8")
    return urdf
