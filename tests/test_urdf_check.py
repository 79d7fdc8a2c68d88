"""Tests of mmctrl.model.urdf_check: strict URDF reading and validation."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import os
import pathlib
import random
import re
import subprocess
import sys
import textwrap
import time

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mmctrl.errors import RobotDescriptionError
from mmctrl.model import urdf_check
from mmctrl.model.urdf_check import JointInfo, UrdfSummary, check_urdf, read_urdf_text

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
FAKE_PATH = "/robots/mini.urdf"

# A small wheeled manipulator: a base, two continuous wheels (cylinders), a revolute arm joint
# with limits and a massless tool frame on a fixed joint.
VALID_URDF = """\
<?xml version="1.0"?>
<robot name="mini_mm">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.4" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1"/>
      <geometry><box size="0.6 0.4 0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision><geometry><box size="0.6 0.4 0.2"/></geometry></collision>
  </link>
  <link name="wheel_left_link">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.0027" ixy="0" ixz="0" iyy="0.0027" iyz="0" izz="0.005"/>
    </inertial>
    <visual><geometry><cylinder radius="0.1" length="0.05"/></geometry></visual>
  </link>
  <link name="wheel_right_link">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.0027" ixy="0" ixz="0" iyy="0.0027" iyz="0" izz="0.005"/>
    </inertial>
    <collision><geometry><cylinder radius="0.1" length="0.05"/></geometry></collision>
  </link>
  <link name="arm_link">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0.1 0"/>
      <mass value="2"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
    <visual><geometry><sphere radius="0.05"/></geometry></visual>
    <collision><geometry><mesh filename="package://mini/arm.stl" scale="1 1 1"/></geometry>
    </collision>
  </link>
  <link name="tool_frame"/>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.22 0" rpy="-1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.22 0" rpy="-1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="10" velocity="20"/>
  </joint>
  <joint name="arm_joint" type="revolute">
    <parent link="base_link"/>
    <child link="arm_link"/>
    <origin xyz="0.1 0 0.2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="2"/>
    <dynamics damping="0.1" friction="0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="arm_link"/>
    <child link="tool_frame"/>
    <origin xyz="0.4 0 0"/>
  </joint>
</robot>
"""

INERTIAL_TEMPLATE = (
    '<inertial><mass value="{mass}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" '
    'iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>'
)


def _edit(old: str, new: str, text: str = VALID_URDF) -> str:
    """VALID_URDF with the single occurrence of ``old`` replaced by ``new``."""
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times"
    return text.replace(old, new)


def _add(extra: str) -> str:
    """VALID_URDF with ``extra`` inserted just before </robot>."""
    return _edit("</robot>", extra + "\n</robot>")


def _one_link_robot(link_body: str) -> str:
    return f'<robot name="r"><link name="only">{link_body}</link></robot>'


def _refusal(text: str, path: str | os.PathLike[str] = FAKE_PATH) -> str:
    with pytest.raises(RobotDescriptionError) as info:
        check_urdf(path, text)
    message = str(info.value)
    assert message.startswith(f"{os.fspath(path)}: ")
    assert "\n" not in message
    return message


# ------------------------------------------------------------------------------------------
# The valid robot


def test_valid_urdf_summary() -> None:
    summary = check_urdf(FAKE_PATH, VALID_URDF)
    assert isinstance(summary, UrdfSummary)
    assert summary.path == pathlib.Path(FAKE_PATH)
    assert summary.name == "mini_mm"
    assert summary.links == (
        "base_link",
        "wheel_left_link",
        "wheel_right_link",
        "arm_link",
        "tool_frame",
    )
    assert [j.name for j in summary.joints] == [
        "wheel_left_joint",
        "wheel_right_joint",
        "arm_joint",
        "tool_joint",
    ]
    assert summary.root_link == "base_link"
    assert summary.massless_links == ("tool_frame",)
    assert summary.total_mass == pytest.approx(14.0)
    assert summary.children_of("base_link") == ("wheel_left_link", "wheel_right_link", "arm_link")
    assert summary.children_of("tool_frame") == ()

    wheel = summary.joint("wheel_left_joint")
    assert wheel == JointInfo(
        name="wheel_left_joint",
        type="continuous",
        parent="base_link",
        child="wheel_left_link",
        axis=(0.0, 0.0, 1.0),
        origin_xyz=(0.0, 0.22, 0.0),
        origin_rpy=(-1.5707963, 0.0, 0.0),
    )
    assert wheel.limit_lower is None and wheel.limit_upper is None
    assert summary.joint("wheel_right_joint").limit_velocity == 20.0
    arm = summary.joint("arm_joint")
    assert (arm.type, arm.limit_lower, arm.limit_upper) == ("revolute", -2.5, 2.5)
    assert (arm.limit_effort, arm.limit_velocity) == (20.0, 2.0)
    tool = summary.joint("tool_joint")
    assert tool.axis == (1.0, 0.0, 0.0)  # the URDF default
    assert tool.origin_rpy == (0.0, 0.0, 0.0)


def test_summary_is_frozen_and_lookups_fail_clearly() -> None:
    summary = check_urdf(FAKE_PATH, VALID_URDF)
    with pytest.raises(dataclasses.FrozenInstanceError):
        summary.name = "other"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        summary.joints[0].name = "other"  # type: ignore[misc]
    with pytest.raises(RobotDescriptionError, match=r"no joint named 'nope'.*'arm_joint'"):
        summary.joint("nope")
    with pytest.raises(RobotDescriptionError, match="no link named 'nope'"):
        summary.children_of("nope")


def test_valid_urdf_from_file_and_pinocchio_agrees(tmp_path: pathlib.Path) -> None:
    file = tmp_path / "mini.urdf"
    file.write_text(VALID_URDF, encoding="utf-8")
    path, text = read_urdf_text(file)
    assert path == file and text == VALID_URDF
    summary = check_urdf(file)
    assert summary.path == file
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(file))
    assert model.nv == 3  # two wheels and the arm
    assert model.existJointName("arm_joint")


# Robots from example-robot-data that are physically consistent (most of its files are not:
# zero masses, zero or indefinite inertias; check_urdf refuses those).
EXAMPLE_ROBOTS = (
    "z1_description/urdf/z1.urdf",
    "xarm_description/urdf/xarm7.urdf",
    "solo_description/robots/solo12.urdf",
    "g1_description/urdf/g1_29dof_rev_1_0.urdf",
    "tiago_pro_description/robots/tiago_pro.urdf",
)


def _example_robot(relative: str) -> pathlib.Path:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    path = pathlib.Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not (path / relative).is_file():
        pytest.skip(f"{relative} is not in this example-robot-data")
    return path / relative


@pytest.mark.parametrize("relative", EXAMPLE_ROBOTS)
def test_real_robots_pass_and_pinocchio_sees_the_same(relative: str) -> None:
    pin = pytest.importorskip("pinocchio")
    path = _example_robot(relative)
    summary = check_urdf(path)
    model = pin.buildModelFromUrdf(str(path))
    assert sum(inertia.mass for inertia in model.inertias) == pytest.approx(summary.total_mass)
    assert model.njoints - 1 == sum(joint.type != "fixed" for joint in summary.joints)


@pytest.mark.parametrize(
    "text",
    [
        pytest.param("\ufeff" + VALID_URDF, id="byte-order-mark"),
        pytest.param(_edit('<?xml version="1.0"?>', ""), id="no-xml-declaration"),
        pytest.param(_edit("<robot ", "<!DOCTYPE robot>\n<robot "), id="bare-doctype"),
        pytest.param(_add("<!-- a comment with & and < inside -->"), id="comment"),
        pytest.param(
            _edit('type="fixed">', 'type="fixed">\n    <axis xyz="0 0 0"/>'),
            id="fixed-joint-zero-axis",
        ),
        pytest.param(_edit('name="mini_mm"', 'name="mini&amp;mm &#233;"'), id="char-references"),
        pytest.param(_add('<gazebo reference="base_link"><mu1>0.5</mu1></gazebo>'), id="gazebo"),
        pytest.param(
            _one_link_robot(
                INERTIAL_TEMPLATE.format(mass=1, ixx=1, ixy=0, ixz=0, iyy=1, iyz=0, izz=2)
            ),
            id="thin-disk-inertia-on-the-triangle-bound",
        ),
        pytest.param(
            _edit('xyz="0 0.22 0"', 'xyz="  0   0.22 0 "'),
            id="extra-spaces-in-vectors",
        ),
        pytest.param(
            _one_link_robot(
                INERTIAL_TEMPLATE.format(mass=1, ixx=0, ixy=0, ixz=0, iyy=0, iyz=0, izz=0)
            ),
            id="point-mass",
        ),
        pytest.param(
            _one_link_robot(
                INERTIAL_TEMPLATE.format(mass=0, ixx=0, ixy=0, ixz=0, iyy=0, iyz=0, izz=0)
            ),
            id="massless-inertial",
        ),
    ],
)
def test_valid_variants_pass(text: str) -> None:
    """Accepted, and summarised as a plain XML parse of the same document reads it."""
    import xml.etree.ElementTree as ET

    summary = check_urdf(FAKE_PATH, text)
    root = ET.fromstring(text.lstrip("\ufeff").replace("<!DOCTYPE robot>", ""))
    assert summary.name == root.get("name")
    assert summary.links == tuple(link.get("name") for link in root.iter("link"))
    assert tuple(j.name for j in summary.joints) == tuple(j.get("name") for j in root.iter("joint"))
    masses = [float(m.get("value")) for m in root.iter("mass")]
    assert summary.total_mass == pytest.approx(sum(masses))
    assert not summary.inertia_repairs


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        (dict(ixx=-0.4), (0.0, 0.5, 0.5)),  # negative moment clamped, then triangle-bounded
        (dict(ixx=0.1, iyy=0.1, izz=1.0), (0.1, 0.1, 0.2)),  # triangle inequality restored
    ],
)
def test_repair_mode_replaces_invalid_inertias(
    values: dict[str, float], expected: tuple[float, float, float]
) -> None:
    text = _inertia(**values)
    with pytest.raises(RobotDescriptionError):
        check_urdf(FAKE_PATH, text)
    summary = check_urdf(FAKE_PATH, text, repair_inertia=True)
    (repair,) = summary.inertia_repairs
    assert repair.link == "base_link"
    ixx, _, _, iyy, _, izz = repair.repaired
    assert sorted((ixx, iyy, izz)) == pytest.approx(sorted(expected))


def test_repair_mode_still_refuses_negative_mass() -> None:
    with pytest.raises(RobotDescriptionError, match="must be >= 0"):
        check_urdf(FAKE_PATH, _edit(ARM_MASS, '<mass value="-1"/>'), repair_inertia=True)


# ------------------------------------------------------------------------------------------
# Reading files


def test_read_missing_file(tmp_path: pathlib.Path) -> None:
    with pytest.raises(RobotDescriptionError, match="does not exist"):
        read_urdf_text(tmp_path / "absent.urdf")


def test_read_directory(tmp_path: pathlib.Path) -> None:
    with pytest.raises(RobotDescriptionError, match="is a directory"):
        read_urdf_text(tmp_path)


def test_read_unreadable(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    file = tmp_path / "secret.urdf"
    file.write_text(VALID_URDF, encoding="utf-8")
    real_open = os.open

    def denying_open(path: os.PathLike[str] | str, *args: int) -> int:
        if os.fspath(path) == os.fspath(file):
            raise PermissionError(13, "Permission denied", os.fspath(path))
        return real_open(path, *args)

    monkeypatch.setattr(urdf_check.os, "open", denying_open)
    with pytest.raises(RobotDescriptionError, match=r"cannot be read \(Permission denied\)"):
        read_urdf_text(file)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        pytest.param(b"", "is empty", id="empty"),
        pytest.param(b" \n\t\n", "is empty", id="whitespace-only"),
        pytest.param(b'<robot name="r\xe9"/>', "not UTF-8", id="latin-1"),
        pytest.param(b"\xff\xfe<\x00r\x00", "not UTF-8", id="utf-16"),
    ],
)
def test_read_bad_content(tmp_path: pathlib.Path, content: bytes, expected: str) -> None:
    file = tmp_path / "bad.urdf"
    file.write_bytes(content)
    with pytest.raises(RobotDescriptionError, match=expected) as info:
        read_urdf_text(file)
    assert str(info.value).startswith(f"{file}: ")
    with pytest.raises(RobotDescriptionError, match=expected):
        check_urdf(file)


def test_read_too_large_is_refused_without_reading(tmp_path: pathlib.Path) -> None:
    file = tmp_path / "huge.urdf"
    with file.open("wb") as handle:
        handle.truncate(urdf_check.MAX_URDF_BYTES + 1)  # sparse: nothing is written
    start = time.perf_counter()
    with pytest.raises(RobotDescriptionError, match="over the 52428800 limit"):
        read_urdf_text(file)
    assert time.perf_counter() - start < 0.5


def test_read_special_files_are_refused(tmp_path: pathlib.Path) -> None:
    fifo = tmp_path / "pipe.urdf"
    os.mkfifo(fifo)
    for special in (fifo, pathlib.Path("/dev/zero")):
        start = time.perf_counter()
        with pytest.raises(RobotDescriptionError, match="not a regular file"):
            read_urdf_text(special)
        assert time.perf_counter() - start < 0.5


# ------------------------------------------------------------------------------------------
# Entities and DTDs

BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE robot [
  <!ENTITY lol "lol">
  <!ENTITY lol1 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
  <!ENTITY lol2 "&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;&lol1;">
  <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
  <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
  <!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
  <!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
  <!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
  <!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
  <!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">
]>
<robot name="&lol9;"><link name="&lol9;"/></robot>
"""


def _external_entity(target: str) -> str:
    return (
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY xxe SYSTEM "{target}">]>\n'
        '<robot name="r"><link name="&xxe;"/></robot>\n'
    )


HOSTILE_DOCUMENTS = {
    "billion-laughs": (BILLION_LAUGHS, "entit"),
    "external-passwd": (_external_entity("file:///etc/passwd"), "entit"),
    "external-dev-zero": (_external_entity("/dev/zero"), "entit"),
    "external-http": (_external_entity("http://127.0.0.1:9/x"), "entit"),
    "parameter-entity": (
        '<!DOCTYPE robot [<!ENTITY % p SYSTEM "/dev/zero"> %p;]><robot name="r"/>',
        "entit",
    ),
    "external-dtd": ('<!DOCTYPE robot SYSTEM "/dev/zero">\n<robot name="r"/>', "DOCTYPE"),
    "public-dtd": (
        '<!DOCTYPE robot PUBLIC "-//x//y" "http://127.0.0.1:9/d.dtd"><robot name="r"/>',
        "DOCTYPE",
    ),
    "undeclared-reference": (_edit('name="mini_mm"', 'name="&secret;"'), "entity reference"),
}


@pytest.mark.parametrize(
    ("text", "expected"), list(HOSTILE_DOCUMENTS.values()), ids=list(HOSTILE_DOCUMENTS)
)
@pytest.mark.parametrize("from_file", [False, True], ids=["text", "file"])
def test_hostile_documents_are_refused_fast(
    tmp_path: pathlib.Path, text: str, expected: str, from_file: bool
) -> None:
    file = tmp_path / "hostile.urdf"
    file.write_text(text, encoding="utf-8")
    start = time.perf_counter()
    with pytest.raises(RobotDescriptionError, match=expected) as info:
        check_urdf(file) if from_file else check_urdf(file, text)
    assert time.perf_counter() - start < 0.5  # a bound on a hang, not a benchmark
    message = str(info.value)
    assert "\n" not in message and "root:" not in message and "lollol" not in message


def test_parser_never_expands_entities_even_without_the_text_screen() -> None:
    """The second line of defence: the parsed tree's DTD is checked too."""
    data = b'<!DOCTYPE robot [<!ENTITY a "aaaa">]><robot name="&a;"><link name="l"/></robot>'
    with pytest.raises(urdf_check._CheckError, match="entit"):
        urdf_check._parse_xml(data)


# ------------------------------------------------------------------------------------------
# Bad documents: one case per check

CYCLE_ROBOT = """<robot name="loop">
  <link name="a"/><link name="b"/>
  <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
  <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
</robot>"""

DETACHED_CYCLE = """<link name="c1"/><link name="c2"/>
  <joint name="c12" type="fixed"><parent link="c1"/><child link="c2"/></joint>
  <joint name="c21" type="fixed"><parent link="c2"/><child link="c1"/></joint>"""

ARM_LIMIT = '<limit lower="-2.5" upper="2.5" effort="20" velocity="2"/>'
BASE_INERTIA = '<inertia ixx="0.4" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.6"/>'
ARM_MASS = '<mass value="2"/>'
ARM_AXIS = '<origin xyz="0.1 0 0.2"/>\n    <axis xyz="0 0 1"/>'
WHEEL_CYLINDER = '<visual><geometry><cylinder radius="0.1" length="0.05"/></geometry></visual>'
SPHERE = '<sphere radius="0.05"/>'
MESH = '<mesh filename="package://mini/arm.stl" scale="1 1 1"/>'
TOOL_PARENT = '<parent link="arm_link"/>\n    <child link="tool_frame"/>'


def _inertia(**values: float | str) -> str:
    numbers: dict[str, float | str] = dict(ixx=0.4, ixy=0, ixz=0, iyy=0.5, iyz=0, izz=0.6)
    numbers.update(values)
    return _edit(
        BASE_INERTIA, "<inertia {}/>".format(" ".join(f'{k}="{v}"' for k, v in numbers.items()))
    )


BAD_CASES: dict[str, tuple[str, str]] = {
    # XML and document level
    "malformed-xml": (
        _edit("</robot>", "</robt>"),
        r"not well-formed XML \(line \d+: Opening and ending tag mismatch: .*, column \d+\)$",
    ),
    "unclosed-tag": (_edit('<link name="tool_frame"/>', '<link name="tool_frame">'), "well-formed"),
    "truncated": (VALID_URDF[: len(VALID_URDF) // 2], "not well-formed XML"),
    "root-not-robot": (
        _edit("<robot name", "<robots name").replace("</robot>", "</robots>"),
        "root element is <robots>, expected <robot>",
    ),
    "robot-without-name": (_edit('<robot name="mini_mm">', "<robot>"), "<robot> has no name"),
    "no-link": ('<robot name="empty"><material name="m"/></robot>', "has no <link>"),
    "xacro-left-in": (
        _edit("<robot name=", '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name=').replace(
            "</robot>", '<xacro:property name="w" value="1"/></robot>'
        ),
        "xacro",
    ),
    # names and tree structure
    "link-without-name": (_add("<link/>"), "link number 6 .* has no name"),
    "duplicate-link": (_add('<link name="arm_link"/>'), "duplicate link name 'arm_link'"),
    "duplicate-joint": (
        _add(
            '<link name="x"/><joint name="tool_joint" type="fixed"><parent link="arm_link"/>'
            '<child link="x"/></joint>'
        ),
        "duplicate joint name 'tool_joint'",
    ),
    "joint-without-parent": (
        _edit(TOOL_PARENT, '<child link="tool_frame"/>'),
        "joint 'tool_joint' has no <parent> link",
    ),
    "joint-without-child": (
        _edit(TOOL_PARENT, '<parent link="arm_link"/>'),
        "joint 'tool_joint' has no <child> link",
    ),
    "parent-without-link-attribute": (
        _edit(TOOL_PARENT, '<parent/><child link="tool_frame"/>'),
        "joint 'tool_joint' <parent> has no 'link' attribute",
    ),
    "missing-child-link": (
        _edit('<child link="wheel_left_link"/>', '<child link="foo"/>'),
        "joint 'wheel_left_joint' names child link 'foo', which does not exist",
    ),
    "missing-parent-link": (
        _edit('<parent link="arm_link"/>', '<parent link="arm"/>'),
        "joint 'tool_joint' names parent link 'arm', which does not exist",
    ),
    "two-parents": (
        _add(
            '<joint name="extra" type="fixed"><parent link="base_link"/>'
            '<child link="tool_frame"/></joint>'
        ),
        "link 'tool_frame' has two parent joints: 'tool_joint' and 'extra'",
    ),
    "two-roots": (_add('<link name="orphan"/>'), "more than one root link: 'base_link', 'orphan'"),
    "cycle-without-root": (CYCLE_ROBOT, "no root link: the joints form a cycle"),
    "cycle-beside-the-tree": (_add(DETACHED_CYCLE), "cycle .*'c1', 'c2'"),
    "self-loop": (
        _edit('<child link="tool_frame"/>', '<child link="arm_link"/>'),
        "connects link 'arm_link' to itself",
    ),
    "two-parent-elements": (
        _edit(TOOL_PARENT, '<parent link="arm_link"/>' + TOOL_PARENT),
        "has 2 <parent> elements",
    ),
    # joint types, limits, axes
    "unknown-joint-type": (
        _edit('type="fixed"', 'type="hinge"'),
        "joint 'tool_joint' has unknown type 'hinge' "
        r"\(allowed: revolute, continuous, prismatic, fixed, floating, planar\)",
    ),
    "joint-without-type": (_edit(' type="fixed"', ""), "joint 'tool_joint' has no 'type'"),
    "revolute-without-limit": (
        _edit(ARM_LIMIT, ""),
        "joint 'arm_joint' is revolute and has no <limit>; URDF requires",
    ),
    "prismatic-without-limit": (
        _edit(ARM_LIMIT, "").replace('"revolute"', '"prismatic"'),
        "is prismatic and has no <limit>",
    ),
    "limit-without-lower": (_edit('lower="-2.5" ', ""), "needs 'lower' and 'upper'"),
    "limit-without-upper": (_edit(' upper="2.5"', ""), "needs 'lower' and 'upper'"),
    "limit-lower-above-upper": (
        _edit('lower="-2.5" upper="2.5"', 'lower="2.5" upper="-2.5"'),
        "lower 2.5 is above upper -2.5",
    ),
    "limit-without-effort": (_edit(' effort="20"', ""), "joint 'arm_joint' limit has no 'effort'"),
    "limit-negative-velocity": (
        _edit('velocity="2"', 'velocity="-2"'),
        "joint 'arm_joint' limit velocity is -2, must be >= 0",
    ),
    "limit-nan": (
        _edit('upper="2.5"', 'upper="nan"'),
        "joint 'arm_joint' limit upper 'nan' is not a finite number",
    ),
    "axis-zero": (
        _edit(ARM_AXIS, '<axis xyz="0 0 0"/>'),
        "joint 'arm_joint' axis xyz '0 0 0' is zero",
    ),
    "axis-two-numbers": (
        _edit(ARM_AXIS, '<axis xyz="0 1"/>'),
        "joint 'arm_joint' axis xyz '0 1' must have 3 numbers, has 2",
    ),
    "axis-nan": (_edit(ARM_AXIS, '<axis xyz="0 nan 1"/>'), "axis xyz 'nan' is not a finite"),
    "axis-text": (_edit(ARM_AXIS, '<axis xyz="0 0 z"/>'), "axis xyz 'z' is not a number"),
    "axis-without-xyz": (_edit(ARM_AXIS, "<axis/>"), "joint 'arm_joint' <axis> has no 'xyz'"),
    "two-axes": (_edit(ARM_AXIS, ARM_AXIS + '<axis xyz="1 0 0"/>'), "has 2 <axis> elements"),
    "joint-origin-abc": (
        _edit('xyz="0.4 0 0"', 'xyz="0.4 abc 0"'),
        "joint 'tool_joint' origin xyz 'abc' is not a number",
    ),
    "joint-origin-inf": (
        _edit(
            'rpy="-1.5707963 0 0"/>\n    <axis xyz="0 0 1"/>\n  </joint>\n'
            '  <joint name="wheel_right_joint"',
            'rpy="inf 0 0"/>\n    <axis xyz="0 0 1"/>\n  </joint>\n'
            '  <joint name="wheel_right_joint"',
        ),
        "joint 'wheel_left_joint' origin rpy 'inf' is not a finite number",
    ),
    "dynamics-negative-friction": (
        _edit('friction="0"', 'friction="-1"'),
        "joint 'arm_joint' dynamics friction is -1, must be >= 0",
    ),
    "dynamics-empty": (
        _edit('<dynamics damping="0.1" friction="0"/>', "<dynamics/>"),
        "joint 'arm_joint' <dynamics> needs 'damping' or 'friction'",
    ),
    "safety-without-k-velocity": (
        _edit(ARM_LIMIT, ARM_LIMIT + '<safety_controller k_position="1"/>'),
        "<safety_controller> needs 'k_velocity'",
    ),
    "dynamics-nan": (_edit('damping="0.1"', 'damping="nan"'), "dynamics damping 'nan'"),
    "mimic-unknown-joint": (
        _edit(TOOL_PARENT, TOOL_PARENT + '<mimic joint="ghost" multiplier="1"/>'),
        "joint 'tool_joint' mimics joint 'ghost', which does not exist",
    ),
    # masses and inertias
    "mass-nan": (
        _edit(ARM_MASS, '<mass value="nan"/>'),
        "link 'arm_link' mass value 'nan' is not a finite number",
    ),
    "mass-inf": (_edit(ARM_MASS, '<mass value="1e400"/>'), "'1e400' is not a finite number"),
    "mass-abc": (
        _edit(ARM_MASS, '<mass value="abc"/>'),
        "link 'arm_link' mass value 'abc' is not a number",
    ),
    "mass-negative": (
        _edit(ARM_MASS, '<mass value="-1"/>'),
        "link 'arm_link' mass value is -1, must be >= 0",
    ),
    "mass-zero": (
        _edit(ARM_MASS, '<mass value="0"/>'),
        "link 'arm_link' mass value is 0 but its inertia is not zero",
    ),
    "mass-trailing-space": (
        _edit(ARM_MASS, '<mass value="2 "/>'),
        "link 'arm_link' mass value '2 ' has whitespace around the number",
    ),
    "mass-python-only-syntax": (
        _edit(ARM_MASS, '<mass value="1_0"/>'),
        "link 'arm_link' mass value '1_0' is not a number",
    ),
    "line-break-in-number": (
        _edit('ixx="0.4"', 'ixx="0.4\n"'),
        r"line \d+: the 'ixx' value holds a tab or line break",
    ),
    "tab-in-vector": (
        _edit('xyz="0.4 0 0"', 'xyz="0.4\t0 0"'),
        "the 'xyz' value holds a tab or line break",
    ),
    "mass-without-value": (_edit(ARM_MASS, "<mass/>"), "link 'arm_link' mass has no 'value'"),
    "inertial-without-mass": (_edit(ARM_MASS, ""), "link 'arm_link' <inertial> has no <mass>"),
    "inertial-without-inertia": (
        _edit(BASE_INERTIA, ""),
        "'base_link' <inertial> has no <inertia>",
    ),
    "inertia-missing-izz": (_edit(' izz="0.6"', ""), "link 'base_link' inertia has no 'izz'"),
    "inertia-nan": (_inertia(ixy="nan"), "link 'base_link' inertia ixy 'nan' is not a finite"),
    "inertia-negative": (_inertia(ixx=-0.4), "'base_link' inertia is not positive definite"),
    "inertia-indefinite": (_inertia(ixy=0.6), "not positive definite"),
    "inertia-triangle": (
        _inertia(ixx=0.1, iyy=0.1, izz=1.0),
        "'base_link' inertia breaks the triangle inequality",
    ),
    "two-inertials": (
        _edit('<link name="tool_frame"/>', '<link name="tool_frame"><inertial/><inertial/></link>'),
        "link 'tool_frame' has 2 <inertial> elements",
    ),
    "inertial-origin-bad": (
        _edit('rpy="0 0.1 0"', 'rpy="0 0.1"'),
        "link 'arm_link' inertial origin rpy '0 0.1' must have 3 numbers",
    ),
    # geometry
    "cylinder-radius-zero": (
        _edit(WHEEL_CYLINDER, WHEEL_CYLINDER.replace('"0.1"', '"0"')),
        "link 'wheel_left_link' visual 1 cylinder radius is 0, must be > 0",
    ),
    "cylinder-length-negative": (
        _edit(WHEEL_CYLINDER, WHEEL_CYLINDER.replace('"0.05"', '"-1"')),
        "cylinder length is -1, must be > 0",
    ),
    "cylinder-without-length": (
        _edit(WHEEL_CYLINDER, WHEEL_CYLINDER.replace(' length="0.05"', "")),
        "cylinder has no 'length'",
    ),
    "sphere-radius-zero": (
        _edit(SPHERE, '<sphere radius="0"/>'),
        "link 'arm_link' visual 1 sphere radius is 0",
    ),
    "sphere-radius-abc": (_edit(SPHERE, '<sphere radius="abc"/>'), "sphere radius 'abc'"),
    "box-size-zero": (
        _edit(
            '<visual>\n      <origin xyz="0 0 0.1"/>\n      <geometry><box size="0.6 0.4 0.2"/>',
            '<visual>\n      <origin xyz="0 0 0.1"/>\n      <geometry><box size="0.6 0 0.2"/>',
        ),
        "link 'base_link' visual 1 box size is 0, must be > 0",
    ),
    "box-size-count": (
        _edit(
            '<collision><geometry><box size="0.6 0.4 0.2"/>',
            '<collision><geometry><box size="0.6 0.4"/>',
        ),
        "link 'base_link' collision 1 box size '0.6 0.4' must have 3 numbers",
    ),
    "mesh-scale-nan": (
        _edit(MESH, MESH.replace('scale="1 1 1"', 'scale="1 nan 1"')),
        "link 'arm_link' collision 1 mesh scale 'nan' is not a finite number",
    ),
    "mesh-scale-count": (
        _edit(MESH, MESH.replace('scale="1 1 1"', 'scale="2"')),
        "mesh scale '2' must have 3 numbers",
    ),
    "mesh-without-filename": (_edit(MESH, '<mesh scale="1 1 1"/>'), "mesh has no 'filename'"),
    "unknown-geometry": (
        _edit(SPHERE, '<capsule radius="1" length="1"/>'),
        r"unknown geometry <capsule> \(allowed: box, cylinder, sphere, mesh\)",
    ),
    "visual-without-geometry": (
        _edit(WHEEL_CYLINDER, "<visual/>"),
        "link 'wheel_left_link' visual 1 has no <geometry>",
    ),
    "geometry-with-two-shapes": (
        _edit(SPHERE, SPHERE + SPHERE),
        "<geometry> must hold exactly one shape, has 2",
    ),
    "visual-origin-nan": (
        _edit(
            '<origin xyz="0 0 0.1"/>\n      <geometry>', '<origin xyz="0 0 nan"/>\n      <geometry>'
        ),
        "link 'base_link' visual 1 origin xyz 'nan'",
    ),
    "color-rgba-bad": (
        _edit('rgba="0.5 0.5 0.5 1"', 'rgba="0.5 0.5 x 1"'),
        "material 'grey' color rgba 'x' is not a number",
    ),
}


@pytest.mark.parametrize(("text", "expected"), list(BAD_CASES.values()), ids=list(BAD_CASES))
def test_bad_documents_are_refused(text: str, expected: str) -> None:
    message = _refusal(text)
    assert re.search(expected, message), message


def test_names_in_messages_stay_on_one_line() -> None:
    text = _edit('<child link="tool_frame"/>', '<child link="tool&#10;frame&#9;x"/>')
    message = _refusal(text)
    assert "'tool\\x0aframe\\x09x'" in message
    long_name = "n" * 10_000
    message = _refusal(_edit('<child link="tool_frame"/>', f'<child link="{long_name}"/>'))
    assert len(message) < 300


def test_too_many_links_are_refused_quickly() -> None:
    count = urdf_check.MAX_ELEMENTS + 1
    text = '<robot name="big">' + "".join(f'<link name="l{i}"/>' for i in range(count)) + "</robot>"
    start = time.perf_counter()
    message = _refusal(text)
    assert time.perf_counter() - start < 2.0
    assert f"has {count} links, over the limit of {urdf_check.MAX_ELEMENTS}" in message


def test_long_chain_passes() -> None:
    """A chain as deep as the hard depth limit passes (no recursion limit, linear time);
    a 10,000-link chain is refused by the default joint limit (mmctrl.limits), fast."""

    def chain(count: int) -> str:
        parts = ['<robot name="chain"><link name="l0"/>']
        for i in range(1, count):
            parts.append(
                f'<link name="l{i}"/><joint name="j{i}" type="continuous">'
                f'<parent link="l{i - 1}"/><child link="l{i}"/><axis xyz="0 0 1"/></joint>'
            )
        parts.append("</robot>")
        return "".join(parts)

    start = time.perf_counter()
    with pytest.raises(RobotDescriptionError, match="9999 joints, over the limit of 200"):
        check_urdf(FAKE_PATH, chain(10_000))
    count = 1001  # 1000 joints deep: the hard limit
    summary = check_urdf(FAKE_PATH, chain(count), max_joints=count, max_depth=count - 1)
    assert time.perf_counter() - start < 5.0
    assert summary.root_link == "l0" and len(summary.joints) == count - 1
    assert summary.children_of(f"l{count - 2}") == (f"l{count - 1}",)


# ------------------------------------------------------------------------------------------
# Property test: the inertia check against its definition


def _rotation(w: float, x: float, y: float, z: float) -> list[list[float]]:
    """The rotation matrix of the unit quaternion (w, x, y, z)."""
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


@settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much],
)
@given(
    # three uniform positive moments break the triangle inequality half of the time;
    # flipping the sign of the smallest makes the matrix indefinite
    moments=st.tuples(*[st.floats(1e-3, 2.0)] * 3),
    flip_smallest=st.booleans(),
    quaternion=st.tuples(*[st.floats(-1.0, 1.0)] * 4),
)
def test_inertia_accepted_iff_positive_definite_and_triangle(
    moments: tuple[float, float, float],
    flip_smallest: bool,
    quaternion: tuple[float, float, float, float],
) -> None:
    norm = math.sqrt(sum(c * c for c in quaternion))
    assume(norm > 0.1)
    rot = _rotation(*(c / norm for c in quaternion))
    lo, mid, hi = sorted(moments)
    if flip_smallest:
        lo = -lo
    principal = (lo, mid, hi)
    # stay clear of the triangle boundary, where the answer depends on the tolerance
    assume(abs(hi - lo - mid) > 1e-6 * hi)
    inertia = [
        [sum(rot[i][k] * principal[k] * rot[j][k] for k in range(3)) for j in range(3)]
        for i in range(3)
    ]
    body = INERTIAL_TEMPLATE.format(
        mass=1.5,
        ixx=repr(inertia[0][0]),
        ixy=repr(inertia[0][1]),
        ixz=repr(inertia[0][2]),
        iyy=repr(inertia[1][1]),
        iyz=repr(inertia[1][2]),
        izz=repr(inertia[2][2]),
    )
    text = _one_link_robot(body)
    physical = lo > 0 and hi <= lo + mid
    if physical:
        assert check_urdf(FAKE_PATH, text).total_mass == 1.5
    else:
        message = _refusal(text)
        assert ("positive definite" in message) == (lo <= 0), message
        assert ("triangle" in message) == (lo > 0), message


@settings(max_examples=100, deadline=None, derandomize=True)
@given(xyz=st.tuples(*[st.floats(allow_nan=False, allow_infinity=False)] * 3))
def test_finite_origins_round_trip(xyz: tuple[float, float, float]) -> None:
    text = _edit('xyz="0.4 0 0"', 'xyz="{} {} {}"'.format(*map(repr, xyz)))
    assert check_urdf(FAKE_PATH, text).joint("tool_joint").origin_xyz == xyz


# ------------------------------------------------------------------------------------------
# Fuzz: random corruptions of a valid file, checked (and loaded by Pinocchio) in one child

NUMBER_TOKEN = re.compile(r"-?[0-9]+(?:\.[0-9]+)?(?:e-?[0-9]+)?")
TAG_NAME = re.compile(r"</?([A-Za-z_]+)")


def _corrupt(text: str, rng: random.Random) -> str:
    kind = rng.choice(["delete", "duplicate", "number", "swap-tags", "truncate"])
    n = len(text)
    if n < 2:
        return text + "<"
    if kind == "delete":
        start = rng.randrange(n)
        return text[:start] + text[start + rng.randint(1, 80) :]
    if kind == "duplicate":
        start = rng.randrange(n)
        piece = text[start : start + rng.randint(1, 200)]
        at = rng.randrange(n)
        return text[:at] + piece + text[at:]
    if kind == "number":
        tokens = list(NUMBER_TOKEN.finditer(text))
        if not tokens:
            return text[: rng.randrange(n)]
        token = rng.choice(tokens)
        new = rng.choice(["nan", "-1", "1e400", "abc", "0", "-0.5", "inf"])
        return text[: token.start()] + new + text[token.end() :]
    if kind == "swap-tags":
        names = list(TAG_NAME.finditer(text))
        if len(names) < 2:
            return text[: rng.randrange(n)]
        a, b = rng.sample(names, 2)
        if a.start() > b.start():
            a, b = b, a
        return (
            text[: a.start(1)]
            + b.group(1)
            + text[a.end(1) : b.start(1)]
            + a.group(1)
            + text[b.end(1) :]
        )
    return text[: rng.randrange(n)]


CHILD_SCRIPT = textwrap.dedent(
    """
    import json, sys, time
    import pinocchio as pin
    from mmctrl.errors import RobotDescriptionError
    from mmctrl.model.urdf_check import check_urdf

    paths = json.loads(open(sys.argv[1]).read())
    stats = {"accepted": 0, "refused": 0, "pin_refused": 0, "slowest": 0.0}
    failed = False
    for path in paths:
        start = time.perf_counter()
        try:
            summary = check_urdf(path)
        except RobotDescriptionError:
            stats["refused"] += 1
        except Exception as exc:
            print(f"FAIL {path}: {type(exc).__name__}: {exc}", flush=True)
            failed = True
            continue
        else:
            stats["accepted"] += 1
            try:
                model = pin.buildModelFromUrdf(path)
            except (ValueError, RuntimeError):
                stats["pin_refused"] += 1
                print(f"PIN-REFUSED {path}", flush=True)
            else:
                # Pinocchio must see what we validated (it silently drops what it misreads)
                pin_mass = sum(inertia.mass for inertia in model.inertias)
                moving = sum(joint.type != "fixed" for joint in summary.joints)
                if abs(pin_mass - summary.total_mass) > 1e-9 * max(1.0, summary.total_mass):
                    print(f"FAIL {path}: Pinocchio mass {pin_mass}, checked {summary.total_mass}")
                    failed = True
                if model.njoints - 1 != moving:
                    print(f"FAIL {path}: Pinocchio joints {model.njoints - 1}, checked {moving}")
                    failed = True
        elapsed = time.perf_counter() - start
        stats["slowest"] = max(stats["slowest"], elapsed)
        if elapsed > 2.0:
            print(f"FAIL {path}: took {elapsed:.2f} s", flush=True)
            failed = True
    print("STATS " + json.dumps(stats), flush=True)
    sys.exit(1 if failed else 0)
    """
)


def test_fuzzed_documents_never_crash(tmp_path: pathlib.Path) -> None:
    pytest.importorskip("pinocchio")
    rng = random.Random(0)
    paths = []
    for i in range(400):
        text = VALID_URDF
        for _ in range(rng.randint(1, 3)):
            text = _corrupt(text, rng)
        path = tmp_path / f"fuzz_{i:03d}.urdf"
        path.write_text(text, encoding="utf-8")
        paths.append(str(path))
    list_file = tmp_path / "paths.json"
    list_file.write_text(json.dumps(paths), encoding="utf-8")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get("PYTHONPATH")]))
    result = subprocess.run(
        [sys.executable, "-c", CHILD_SCRIPT, str(list_file)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
    )
    failures = [line for line in result.stdout.splitlines() if line.startswith("FAIL")]
    assert not failures, "\n".join(failures)
    assert result.returncode == 0, (result.returncode, result.stdout[-2000:], result.stderr[-2000:])
    stats_lines = [line for line in result.stdout.splitlines() if line.startswith("STATS ")]
    assert stats_lines, result.stdout[-2000:]
    stats = json.loads(stats_lines[-1][len("STATS ") :])
    assert stats["accepted"] + stats["refused"] == len(paths)
    assert stats["accepted"] > 0 and stats["refused"] > 0  # the corruptions are not all fatal
