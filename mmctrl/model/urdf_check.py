"""Strict reading and validation of URDF files, before Pinocchio or yourdfpy see them.

Why we validate ourselves:

* Pinocchio's ``buildModelFromUrdf`` does not validate physics. A negative or zero mass, a
  non-positive-definite inertia, an inertia that breaks the triangle inequality and a ``0 0 0``
  joint axis all load as given and give NaN accelerations later; a mass written ``nan`` or ``abc``
  silently becomes zero inertia; ``model.check(data)`` still returns True. Structural problems (a
  missing link, a cycle, duplicate links, an unknown joint type, a revolute joint without limits)
  raise one generic ``ValueError`` while the real reason goes to the C++ stderr. An ``<axis/>``
  without ``xyz`` gives a zero axis.
* yourdfpy silently retries a malformed file with a *recovering* parser, loads missing parents,
  cycles, duplicate links and two roots, lets negative and NaN masses through ``validate()`` and
  expands internal XML entities (a "billion laughs" file blows up; with old lxml even external
  entities such as ``file:///etc/passwd`` or ``/dev/zero`` are read).

* Pinocchio's URDF parser (urdfdom) reads numbers its own way and, where it cannot, drops the
  element and only prints to stderr: an ``<inertial>`` whose mass is written ``"1 "`` (or holds
  a tab or line break) is dropped, leaving a massless link and a singular mass matrix.

So every URDF goes through :func:`check_urdf` first: the text is screened for DTDs, entity
declarations and entity references with plain string searches (fast, nothing is ever expanded),
then parsed by lxml with no recovery, no entity resolution, no DTD loading and no network, and
the resulting tree is checked for structure (one tree of links, well-formed joints) and for
physics (finite numbers, positive masses, physically valid inertias, positive geometry sizes).
Numbers must be written as urdfdom reads them: bare decimals, vectors separated by spaces.
Every problem raises :class:`~mmctrl.errors.RobotDescriptionError` with a one-line message that
starts with the file path and names the link, joint and attribute.

A few rules are stricter than the URDF text requires, because the lenient reading is a silent
bug: any ``<!DOCTYPE>`` beyond a bare ``<!DOCTYPE robot>`` is refused; revolute and prismatic
limits need ``lower`` and ``upper`` (the default 0 locks the joint); ``lower <= upper``; effort,
velocity, damping and friction are ``>= 0``; one ``<origin>``, ``<axis>``, ``<limit>``,
``<inertial>`` per element. ``0 0 0`` axes are allowed on fixed and floating joints, where the
axis is unused (CAD exporters write them).
"""

from __future__ import annotations

import functools
import math
import os
import pathlib
import re
import stat
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from lxml import etree

from mmctrl import limits
from mmctrl._ranges import MAX_MAGNITUDE, Range
from mmctrl.errors import RobotDescriptionError

__all__ = [
    "ALLOWED_JOINT_TYPES",
    "MAX_ELEMENTS",
    "MAX_URDF_BYTES",
    "JointInfo",
    "UrdfSummary",
    "Vec3",
    "check_urdf",
    "read_urdf_text",
]

MAX_URDF_BYTES = 50 * 1024 * 1024
"""Largest URDF file accepted, in bytes (50 MiB)."""

MAX_ELEMENTS = 100_000
"""Largest number of links, and of joints, accepted in one URDF."""

ALLOWED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
"""The joint types of the URDF specification."""

_AXIS_JOINT_TYPES = frozenset({"revolute", "continuous", "prismatic", "planar"})
_LIMITED_JOINT_TYPES = frozenset({"revolute", "prismatic"})
_INERTIA_NAMES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_PD_RELATIVE_TOL = 1e-12
_PHYSICAL = Range(0.0, MAX_MAGNITUDE)  # a link's mass [kg]
_MOMENT = Range(-MAX_MAGNITUDE, MAX_MAGNITUDE)  # an inertia entry [kg m^2]
_TRIANGLE_RELATIVE_TOL = 1e-9
_MIN_AXIS_NORM = 1e-12
_XACRO_NAMESPACES = ("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro")

# A decimal number as C's strtod / C++ streams read it, ASCII digits only (Python's float()
# would also take "nan", "inf", "1_000" and non-ASCII digits).
_NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_ENTITY_DECL_RE = re.compile(r"<!ENTITY", re.IGNORECASE)
_DOCTYPE_RE = re.compile(r"<!DOCTYPE", re.IGNORECASE)
_BARE_DOCTYPE_RE = re.compile(r"<!DOCTYPE[ \t\r\n]+[^ \t\r\n\[>]+[ \t\r\n]*>", re.IGNORECASE)
# Any reference to a named entity other than the five predefined ones.
_ENTITY_REF_RE = re.compile(r"&(?!(?:lt|gt|amp|quot|apos);)([A-Za-z_:][-\w.:]*);")
_NUMERIC_ATTRIBUTES = (
    *("xyz", "rpy", "value", "ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    *("size", "radius", "length", "scale", "rgba"),
    *("lower", "upper", "effort", "velocity", "damping", "friction"),
    *("rising", "falling", "reference_position", "multiplier", "offset"),
    *("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"),
)
# A quoted attribute value that holds a literal tab or line break. The XML parser turns those
# into spaces, so only the raw text shows them; urdfdom keeps them and misreads numbers.
_RAW_BREAK_RE = re.compile(r"""=[ \t\r\n]*("[^"<]*[\t\r\n][^"<]*"|'[^'<]*[\t\r\n][^'<]*')""")
_ATTRIBUTE_NAME_RE = re.compile(r"([\w.:-]+)[ \t\r\n]*\Z")
_LXML_POSITION_RE = re.compile(r",? line \d+, column \d+\s*$")
_CONTROL_RE = re.compile(r"[\x00-\x1f\x7f]")
_MAX_QUOTED = 80


Vec3 = tuple[float, float, float]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)


class _CheckError(Exception):
    """A validation failure; the message has no path yet (check_urdf prefixes it)."""


# --------------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class JointInfo:
    """One joint of a checked URDF (numbers as written, defaults as the URDF spec says)."""

    name: str
    type: str
    parent: str
    child: str
    axis: Vec3 = (1.0, 0.0, 0.0)
    origin_xyz: Vec3 = _ZERO3
    origin_rpy: Vec3 = _ZERO3
    limit_lower: float | None = None
    limit_upper: float | None = None
    limit_effort: float | None = None
    limit_velocity: float | None = None


@dataclass(frozen=True)
class InertiaRepair:
    """An invalid link inertia replaced by the nearest valid one (``repair_inertia=True``).

    ``original`` and ``repaired`` are ``(ixx, ixy, ixz, iyy, iyz, izz)`` in the link's
    inertial frame.
    """

    link: str
    reason: str
    original: tuple[float, ...]
    repaired: tuple[float, ...]


@dataclass(frozen=True)
class UrdfSummary:
    """What :func:`check_urdf` found in a valid URDF.

    ``links`` and ``joints`` are in document order; ``massless_links`` are the links without an
    ``<inertial>`` element (massless in URDF semantics); ``total_mass`` sums the others.
    """

    path: pathlib.Path
    name: str
    links: tuple[str, ...]
    joints: tuple[JointInfo, ...]
    root_link: str
    massless_links: tuple[str, ...] = ()
    total_mass: float = 0.0
    inertia_repairs: tuple[InertiaRepair, ...] = ()
    _joint_index: dict[str, JointInfo] = field(init=False, repr=False, compare=False)
    _children: dict[str, tuple[str, ...]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        children: dict[str, list[str]] = {link: [] for link in self.links}
        for joint in self.joints:
            children.setdefault(joint.parent, []).append(joint.child)
        object.__setattr__(self, "_joint_index", {j.name: j for j in self.joints})
        object.__setattr__(self, "_children", {k: tuple(v) for k, v in children.items()})

    def joint(self, name: str) -> JointInfo:
        """The joint called ``name``; RobotDescriptionError if there is none."""
        try:
            return self._joint_index[name]
        except KeyError:
            raise RobotDescriptionError(
                f"{_path_text(self.path)}: no joint named {_quote(name)} "
                f"(joints: {_quote_list(j.name for j in self.joints)})"
            ) from None

    def children_of(self, link: str) -> tuple[str, ...]:
        """The child links of ``link``, in document order; RobotDescriptionError if no such link."""
        try:
            return self._children[link]
        except KeyError:
            raise RobotDescriptionError(
                f"{_path_text(self.path)}: no link named {_quote(link)}"
            ) from None


# --------------------------------------------------------------------------------------------
# Message helpers


def _clean(text: str) -> str:
    """A name made safe for a one-line message: control characters escaped, long names cut."""
    text = _CONTROL_RE.sub(lambda m: f"\\x{ord(m.group()):02x}", text)
    if len(text) > _MAX_QUOTED:
        text = text[: _MAX_QUOTED - 3] + "..."
    return text


def _quote(text: str) -> str:
    return f"'{_clean(text)}'"


def _quote_list(names: Iterable[str], limit: int = 10) -> str:
    items = list(names)
    shown = ", ".join(_quote(n) for n in items[:limit])
    if len(items) > limit:
        shown += f", ... ({len(items)} in all)"
    return shown


def _path_text(path: pathlib.Path) -> str:
    return _CONTROL_RE.sub(lambda m: f"\\x{ord(m.group()):02x}", os.fspath(path))


def _error(path: pathlib.Path, detail: str) -> RobotDescriptionError:
    return RobotDescriptionError(f"{_path_text(path)}: {detail}")


# --------------------------------------------------------------------------------------------
# Reading


def read_urdf_text(source: str | os.PathLike[str]) -> tuple[pathlib.Path, str]:
    """Read a URDF file as text and return ``(path, text)``.

    ``path`` is ``source`` as a Path, as given (not resolved). Raises RobotDescriptionError for
    a missing file, a directory or other non-regular file (a FIFO or ``/dev/zero`` is refused
    without reading), an unreadable file, an empty (or blank) file, a file that is not UTF-8
    and a file larger than :data:`MAX_URDF_BYTES`.
    """
    path = pathlib.Path(os.fspath(source))
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise _error(path, "URDF file does not exist") from None
    except IsADirectoryError:
        raise _error(path, "is a directory, not a URDF file") from None
    except PermissionError as exc:
        raise _error(path, f"URDF file cannot be read ({exc.strerror})") from None
    except (OSError, ValueError) as exc:
        raise _error(path, f"URDF file cannot be opened ({_os_reason(exc)})") from None
    try:
        data = _read_regular_file(path, fd)
    finally:
        os.close(fd)
    return path, _decode(path, data)


def _os_reason(exc: Exception) -> str:
    return exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)


def _read_regular_file(path: pathlib.Path, fd: int) -> bytes:
    info = os.fstat(fd)
    if stat.S_ISDIR(info.st_mode):
        raise _error(path, "is a directory, not a URDF file")
    if not stat.S_ISREG(info.st_mode):
        raise _error(path, "is not a regular file (device, FIFO or socket); refusing to read it")
    if info.st_size > MAX_URDF_BYTES:
        raise _error(path, f"URDF file is {info.st_size} bytes, over the {MAX_URDF_BYTES} limit")
    chunks: list[bytes] = []
    size = 0
    try:
        while size <= MAX_URDF_BYTES:
            chunk = os.read(fd, min(1 << 20, MAX_URDF_BYTES + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise _error(path, f"URDF file cannot be read ({_os_reason(exc)})") from None
    if size > MAX_URDF_BYTES:
        raise _error(path, f"URDF file is over the {MAX_URDF_BYTES} bytes limit")
    return b"".join(chunks)


def _decode(path: pathlib.Path, data: bytes) -> str:
    if not data.strip():
        raise _error(path, "URDF file is empty")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _error(path, f"URDF file is not UTF-8 (invalid byte at offset {exc.start})") from None


# --------------------------------------------------------------------------------------------
# Entry point


def check_urdf(
    path: str | os.PathLike[str],
    text: str | None = None,
    *,
    repair_inertia: bool = False,
    max_joints: int | None = None,
    max_depth: int | None = None,
    max_geometries: int | None = None,
) -> UrdfSummary:
    """Strictly parse and validate a URDF and return its :class:`UrdfSummary`.

    ``text`` is the document; when None it is read from ``path`` with :func:`read_urdf_text`.
    ``path`` is otherwise only used in messages and in the summary. Entities are never expanded,
    the network is never used, XML errors are never recovered from. Every problem raises
    RobotDescriptionError with a one-line message that starts with the path.

    ``max_joints`` (default :data:`mmctrl.limits.MAX_JOINTS`, 200) bounds the number of
    ``<joint>`` elements that move (every type but ``fixed``), ``max_depth`` (default
    :data:`mmctrl.limits.MAX_DEPTH`, 256, at most :data:`mmctrl.limits.HARD_MAX_DEPTH`) the
    depth of the kinematic tree and ``max_geometries`` (default
    :data:`mmctrl.limits.MAX_GEOMETRIES`, 1,000) the ``<visual>`` and ``<collision>``
    elements; all are checked right after parsing, before any per-link work, so an
    oversized file never reaches Pinocchio (whose memory grows with the cube of the moving
    joints, whose geometry build with a power of the shapes, and whose parser recurses once
    per level).

    ``repair_inertia``: replace invalid inertias by the nearest valid ones (recorded in
    ``inertia_repairs``) instead of refusing them.
    """
    joint_cap = _limit_argument("max_joints", max_joints, limits.MAX_JOINTS, None)
    depth_cap = _limit_argument("max_depth", max_depth, limits.MAX_DEPTH, limits.HARD_MAX_DEPTH)
    geometry_cap = _limit_argument("max_geometries", max_geometries, limits.MAX_GEOMETRIES, None)
    if text is None:
        file_path, text = read_urdf_text(path)
    else:
        file_path = pathlib.Path(os.fspath(path))
    try:
        data = _screen_text(text)
        root = _parse_xml(data)
        return _check_tree(file_path, root, repair_inertia, joint_cap, depth_cap, geometry_cap)
    except _CheckError as exc:
        raise _error(file_path, str(exc)) from None


def _limit_argument(name: str, value: int | None, default: int, hard: int | None) -> int:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise RobotDescriptionError(f"{name} must be an integer >= 1, got {value!r}")
    if hard is not None and value > hard:
        raise RobotDescriptionError(
            f"{name} {value} is over the hard limit of {hard} (Pinocchio's URDF parser "
            "recurses once per tree level and would crash)"
        )
    return value


# --------------------------------------------------------------------------------------------
# Text screening and parsing


def _screen_text(text: str) -> bytes:
    """Refuse DTDs, entity declarations and entity references; return the UTF-8 bytes."""
    if len(text) > MAX_URDF_BYTES:
        raise _CheckError(f"URDF text is over the {MAX_URDF_BYTES} bytes limit")
    if not text.strip():
        raise _CheckError("URDF file is empty")
    if _ENTITY_DECL_RE.search(text):
        raise _CheckError("declares XML entities (<!ENTITY>); entities are refused, never expanded")
    for match in _DOCTYPE_RE.finditer(text):
        if not _BARE_DOCTYPE_RE.match(text, match.start()):
            raise _CheckError(
                "has a <!DOCTYPE> with an external DTD or an internal subset; "
                "refused (a URDF needs no DTD and entities are never expanded)"
            )
    ref = _ENTITY_REF_RE.search(text)
    if ref:
        raise _CheckError(
            f"uses the XML entity reference {_quote(ref.group())}; entities are refused"
        )
    _screen_raw_numbers(text)
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise _CheckError(f"text is not encodable as UTF-8 ({exc.reason})") from None
    if len(data) > MAX_URDF_BYTES:
        raise _CheckError(f"URDF text is over the {MAX_URDF_BYTES} bytes limit")
    return data


def _screen_raw_numbers(text: str) -> None:
    """Refuse numeric attributes whose raw value holds a tab or line break."""
    for match in _RAW_BREAK_RE.finditer(text):
        name = _ATTRIBUTE_NAME_RE.search(text, max(0, match.start() - 64), match.start())
        if name and name.group(1) in _NUMERIC_ATTRIBUTES:
            line = text.count("\n", 0, match.start()) + 1
            raise _CheckError(
                f"line {line}: the {name.group(1)!r} value holds a tab or line break; "
                "separate numbers by spaces (Pinocchio's URDF parser misreads it)"
            )


def _parse_xml(data: bytes) -> etree._Element:
    """Parse with lxml: no recovery, no entities, no DTD, no network."""
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        recover=False,
        huge_tree=False,
        load_dtd=False,
        encoding="utf-8",
    )
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise _CheckError(_syntax_message(exc)) from None
    if root is None:
        raise _CheckError("not well-formed XML (no root element)")
    docinfo = root.getroottree().docinfo
    dtd = docinfo.internalDTD
    if dtd is not None and any(True for _ in dtd.iterentities()):
        raise _CheckError("declares XML entities (<!ENTITY>); entities are refused, never expanded")
    if docinfo.system_url or docinfo.public_id:
        raise _CheckError("has a <!DOCTYPE> with an external DTD; refused")
    for entity in root.iter(etree.Entity):
        raise _CheckError(f"uses the XML entity reference {_quote(str(entity.text))}; refused")
    return root


def _syntax_message(exc: etree.XMLSyntaxError) -> str:
    message = " ".join(str(exc.msg or exc).split())
    message = _LXML_POSITION_RE.sub("", message)
    line, column = exc.position if exc.position else (exc.lineno, 0)
    at_column = f", column {column}" if column else ""
    return f"not well-formed XML (line {line}: {message}{at_column})"


# --------------------------------------------------------------------------------------------
# Numbers


# The number syntax is urdfdom's (the parser inside Pinocchio), not Python's: a scalar is one
# bare decimal number (urdfdom silently drops an <inertial> whose mass is "1 ", leaving a
# massless link); a vector is numbers separated by spaces only (urdfdom splits on " ", so a
# tab or line break between numbers makes it drop the element as well).


def _parse_number(text: str, what: str) -> float:
    if _NUMBER_RE.fullmatch(text):
        number = float(text)  # may overflow to inf: "1e400"
        if math.isfinite(number):
            return number
        raise _CheckError(f"{what} {_quote(text)} is not a finite number")
    stripped = text.strip(" \t\r\n")
    if not math.isfinite(_loose_float(stripped)):
        raise _CheckError(f"{what} {_quote(text)} is not a finite number")
    if stripped != text and _NUMBER_RE.fullmatch(stripped):
        raise _CheckError(
            f"{what} {_quote(text)} has whitespace around the number "
            "(Pinocchio's URDF parser would silently ignore the element)"
        )
    raise _CheckError(f"{what} {_quote(text)} is not a number")


def _loose_float(value: str) -> float:
    """What Python's float() makes of a non-decimal token, to word the error ("nan", "inf")."""
    try:
        return float(value)
    except ValueError:
        return 0.0


@functools.cache
def _vector_re(count: int) -> re.Pattern[str]:
    """``count`` numbers separated by spaces, each one a group."""
    numbers = " +".join(f"({_NUMBER_RE.pattern})" for _ in range(count))
    return re.compile(f" *{numbers} *")


def _parse_vector(text: str, count: int, what: str) -> tuple[float, ...]:
    match = _vector_re(count).fullmatch(text)
    if match:  # the common case, in one regex call
        numbers = tuple(float(group) for group in match.groups())
        if all(math.isfinite(x) for x in numbers):
            return numbers
    parts = [p for p in text.split(" ") if p]
    if len(parts) != count:
        raise _CheckError(f"{what} {_quote(text)} must have {count} numbers, has {len(parts)}")
    return tuple(_parse_number(p, what) for p in parts)


def _vec3(text: str, what: str) -> Vec3:
    x, y, z = _parse_vector(text, 3, what)
    return (x, y, z)


def _optional_number(el: etree._Element, attr: str, where: str) -> float | None:
    value = el.get(attr)
    return None if value is None else _parse_number(value, f"{where} {attr}")


def _required_number(el: etree._Element, attr: str, where: str) -> float:
    value = el.get(attr)
    if value is None:
        raise _CheckError(f"{where} has no {attr!r} attribute")
    return _parse_number(value, f"{where} {attr}")


def _positive(value: float, what: str) -> float:
    if not value > 0.0:
        raise _CheckError(f"{what} is {value:g}, must be > 0")
    return value


# --------------------------------------------------------------------------------------------
# Element helpers


def _single(el: etree._Element, tag: str, where: str) -> etree._Element | None:
    found = list(el.iterchildren(tag))
    if len(found) > 1:
        raise _CheckError(f"{where} has {len(found)} <{tag}> elements, expected at most one")
    return found[0] if found else None


def _name_of(el: etree._Element, kind: str, index: int) -> str:
    name = el.get("name")
    if name is None or not name.strip():
        raise _CheckError(f"{kind} number {index + 1} (line {el.sourceline}) has no name")
    return name


def _origin(el: etree._Element, where: str) -> tuple[Vec3, Vec3]:
    """The (xyz, rpy) of the element's <origin>; zeros when absent, as URDF says."""
    origin = _single(el, "origin", where)
    if origin is None:
        return _ZERO3, _ZERO3
    xyz, rpy = origin.get("xyz"), origin.get("rpy")
    return (
        _ZERO3 if xyz is None else _vec3(xyz, f"{where} origin xyz"),
        _ZERO3 if rpy is None else _vec3(rpy, f"{where} origin rpy"),
    )


def _check_color(el: etree._Element, where: str) -> None:
    for material in el.findall("material"):
        label = f"{where} material {_quote(material.get('name', ''))}"
        color = _single(material, "color", label)
        if color is not None:
            rgba = color.get("rgba")
            if rgba is None:
                raise _CheckError(f"{label} <color> has no 'rgba' attribute")
            _parse_vector(rgba, 4, f"{label} color rgba")


# --------------------------------------------------------------------------------------------
# Links


def _check_geometry(geometry: etree._Element, where: str) -> None:
    shapes = [child for child in geometry if isinstance(child.tag, str)]
    if len(shapes) != 1:
        raise _CheckError(f"{where} <geometry> must hold exactly one shape, has {len(shapes)}")
    shape = shapes[0]
    kind = shape.tag
    if kind == "box":
        size = shape.get("size")
        if size is None:
            raise _CheckError(f"{where} box has no 'size' attribute")
        for value in _parse_vector(size, 3, f"{where} box size"):
            _positive(value, f"{where} box size")
    elif kind == "cylinder":
        _positive(
            _required_number(shape, "radius", f"{where} cylinder"), f"{where} cylinder radius"
        )
        _positive(
            _required_number(shape, "length", f"{where} cylinder"), f"{where} cylinder length"
        )
    elif kind == "sphere":
        _positive(_required_number(shape, "radius", f"{where} sphere"), f"{where} sphere radius")
    elif kind == "mesh":
        filename = shape.get("filename")
        if filename is None or not filename.strip():
            raise _CheckError(f"{where} mesh has no 'filename' attribute")
        scale = shape.get("scale")
        if scale is not None:
            _parse_vector(scale, 3, f"{where} mesh scale")
    else:
        raise _CheckError(
            f"{where} has unknown geometry <{_clean(str(kind))}> "
            "(allowed: box, cylinder, sphere, mesh)"
        )


def _check_shapes(link: etree._Element, where: str) -> None:
    for kind in ("visual", "collision"):
        for index, item in enumerate(link.findall(kind)):
            label = f"{where} {kind} {index + 1}"
            _origin(item, label)
            geometry = _single(item, "geometry", label)
            if geometry is None:
                raise _CheckError(f"{label} has no <geometry>")
            _check_geometry(geometry, label)
            if kind == "visual":
                _check_color(item, label)


def _inertia_problem(values: tuple[float, ...]) -> tuple[str, np.ndarray, np.ndarray] | None:
    """Why an inertia is not physically valid (None if it is), its matrix and eigenvalues.

    Valid: symmetric positive semi-definite (a zero inertia is a point mass) and the
    principal moments satisfy the triangle inequality.
    """
    ixx, ixy, ixz, iyy, iyz, izz = values
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)
    if ixy == ixz == iyz == 0.0:  # the common diagonal case, exact and fast
        eig = np.sort(np.array([ixx, iyy, izz], dtype=float))
    else:
        eig = np.linalg.eigvalsh(matrix)  # ascending
    shown = ", ".join(f"{v:.6g}" for v in eig)
    scale = max(abs(eig[2]), abs(eig[0]))
    if eig[0] < -_PD_RELATIVE_TOL * scale or (eig[2] <= 0.0 and scale > 0):
        return f"inertia is not positive definite (eigenvalues {shown})", matrix, eig
    if eig[2] > eig[0] + eig[1] + _TRIANGLE_RELATIVE_TOL * eig[2]:
        return (
            "inertia breaks the triangle inequality: the largest principal moment "
            f"exceeds the sum of the other two (eigenvalues {shown})",
            matrix,
            eig,
        )
    return None


#: how to load a file with invalid inertias anyway (every inertia refusal ends with it)
_REPAIR_HINT = (
    "; to load it with the nearest valid inertia instead: --repair-inertia "
    "(mmctrl inspect), [robot] repair_inertia = true in a scenario (or --set "
    "robot.repair_inertia=true)"
)


def nearest_valid_inertia(matrix: np.ndarray) -> np.ndarray:
    """The closest physically valid inertia: eigenvalues clamped to >= 0, then the largest
    principal moment lowered to the sum of the other two, with the same principal axes."""
    eig, axes = np.linalg.eigh(0.5 * (matrix + matrix.T))
    eig = np.clip(eig, 0.0, None)
    eig[2] = min(eig[2], eig[0] + eig[1])
    return np.asarray(axes @ np.diag(eig) @ axes.T)


def _link_mass(
    link: etree._Element, where: str, name: str, repair: bool, repairs: list[InertiaRepair]
) -> float | None:
    """The link's mass after checking its inertial; None if it is massless.

    A link without ``<inertial>``, or with mass 0 and a zero inertia, is massless. With
    ``repair``, an invalid inertia of a link with positive mass is replaced by the nearest
    valid one and recorded in ``repairs`` instead of being an error.
    """
    inertial = _single(link, "inertial", where)
    if inertial is None:
        return None
    _origin(inertial, f"{where} inertial")
    mass_el = _single(inertial, "mass", f"{where} inertial")
    if mass_el is None:
        raise _CheckError(f"{where} <inertial> has no <mass>")
    mass = _required_number(mass_el, "value", f"{where} mass")
    inertia_el = _single(inertial, "inertia", f"{where} inertial")
    if inertia_el is None:
        raise _CheckError(f"{where} <inertial> has no <inertia>")
    values = tuple(_required_number(inertia_el, a, f"{where} inertia") for a in _INERTIA_NAMES)
    if mass < 0.0:
        raise _CheckError(f"{where} mass value is {mass:g}, must be >= 0")
    # an absurd mass or inertia (1e30 kg) makes MuJoCo's and Pinocchio's mass matrices
    # singular in double precision: refused, naming the allowed range
    for label, value in (("mass value [kg]", mass), *zip(_INERTIA_NAMES, values)):
        bad = (_PHYSICAL if label.startswith("mass") else _MOMENT).problem(value)
        if bad is not None:
            raise _CheckError(f"{where} {label} {bad}")
    if mass == 0.0:
        if any(v != 0.0 for v in values):
            if not repair:
                raise _CheckError(
                    f"{where} mass value is 0 but its inertia is not zero (a massless link has "
                    f"no inertia; omit <inertial>){_REPAIR_HINT}"
                )
            repairs.append(
                InertiaRepair(name, "mass 0 with a non-zero inertia", values, (0.0,) * 6)
            )
        return None
    problem = _inertia_problem(values)
    if problem is not None:
        why, matrix, _ = problem
        if not repair:
            raise _CheckError(f"{where} {why}{_REPAIR_HINT}")
        fixed = nearest_valid_inertia(matrix)
        repairs.append(
            InertiaRepair(
                name,
                why,
                values,
                (fixed[0, 0], fixed[0, 1], fixed[0, 2], fixed[1, 1], fixed[1, 2], fixed[2, 2]),
            )
        )
    return mass


# --------------------------------------------------------------------------------------------
# Joints


def _link_ref(joint: etree._Element, tag: str, where: str) -> str:
    el = _single(joint, tag, where)
    if el is None:
        raise _CheckError(f"{where} has no <{tag}> link")
    name = el.get("link")
    if name is None or not name.strip():
        raise _CheckError(f"{where} <{tag}> has no 'link' attribute")
    return name


def _joint_type(joint: etree._Element, where: str) -> str:
    kind = joint.get("type")
    if kind is None:
        raise _CheckError(f"{where} has no 'type' attribute")
    if kind not in ALLOWED_JOINT_TYPES:
        raise _CheckError(
            f"{where} has unknown type {_quote(kind)} (allowed: {', '.join(ALLOWED_JOINT_TYPES)})"
        )
    return kind


def _joint_axis(joint: etree._Element, kind: str, where: str) -> Vec3:
    axis_el = _single(joint, "axis", where)
    if axis_el is None:
        return (1.0, 0.0, 0.0)
    xyz = axis_el.get("xyz")
    if xyz is None:
        if kind in _AXIS_JOINT_TYPES:
            raise _CheckError(f"{where} <axis> has no 'xyz' attribute (Pinocchio would use 0 0 0)")
        return (1.0, 0.0, 0.0)
    axis = _vec3(xyz, f"{where} axis xyz")
    if kind in _AXIS_JOINT_TYPES and math.hypot(*axis) <= _MIN_AXIS_NORM:
        raise _CheckError(f"{where} axis xyz {_quote(xyz)} is zero; a {kind} joint needs an axis")
    return axis


def _joint_limits(
    joint: etree._Element, kind: str, where: str
) -> tuple[float | None, float | None, float | None, float | None]:
    limit = _single(joint, "limit", where)
    if limit is None:
        if kind in _LIMITED_JOINT_TYPES:
            raise _CheckError(f"{where} is {kind} and has no <limit>; URDF requires one for {kind}")
        return None, None, None, None
    label = f"{where} limit"
    lower = _optional_number(limit, "lower", label)
    upper = _optional_number(limit, "upper", label)
    if kind in _LIMITED_JOINT_TYPES and (lower is None or upper is None):
        raise _CheckError(
            f"{where} is {kind}: its <limit> needs 'lower' and 'upper' "
            "(URDF requires limits here; the default 0 would lock the joint)"
        )
    if lower is not None and upper is not None and lower > upper:
        raise _CheckError(f"{label} lower {lower:g} is above upper {upper:g}")
    effort, velocity = (_required_number(limit, a, label) for a in ("effort", "velocity"))
    for attr, value in (("effort", effort), ("velocity", velocity)):
        if value < 0.0:
            raise _CheckError(f"{label} {attr} is {value:g}, must be >= 0")
    return lower, upper, effort, velocity


_OPTIONAL_JOINT_NUMBERS = {
    "dynamics": ("damping", "friction"),
    "calibration": ("rising", "falling", "reference_position"),
    "safety_controller": ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"),
    "mimic": ("multiplier", "offset"),
}
# Attributes urdfdom (Pinocchio's parser) requires; one of each tuple must be present.
_REQUIRED_JOINT_ATTRIBUTES = {
    "dynamics": ("damping", "friction"),
    "safety_controller": ("k_velocity",),
}


def _check_joint_extras(joint: etree._Element, where: str) -> str | None:
    """Check the optional numeric elements; return the mimicked joint's name, if any."""
    for tag, attrs in _OPTIONAL_JOINT_NUMBERS.items():
        el = _single(joint, tag, where)
        if el is not None:
            _check_joint_extra(el, tag, attrs, where)
    mimic = _single(joint, "mimic", where)
    if mimic is None:
        return None
    target = mimic.get("joint")
    if target is None or not target.strip():
        raise _CheckError(f"{where} <mimic> has no 'joint' attribute")
    return target


def _check_joint_extra(el: etree._Element, tag: str, attrs: tuple[str, ...], where: str) -> None:
    required = _REQUIRED_JOINT_ATTRIBUTES.get(tag, ())
    if required and not any(el.get(attr) is not None for attr in required):
        raise _CheckError(f"{where} <{tag}> needs {' or '.join(map(repr, required))}")
    for attr in attrs:
        value = _optional_number(el, attr, f"{where} {tag}")
        if tag == "dynamics" and value is not None and value < 0.0:
            raise _CheckError(f"{where} dynamics {attr} is {value:g}, must be >= 0")


def _joint_info(joint: etree._Element, name: str) -> tuple[JointInfo, str | None]:
    where = f"joint {_quote(name)}"
    kind = _joint_type(joint, where)
    parent = _link_ref(joint, "parent", where)
    child = _link_ref(joint, "child", where)
    xyz, rpy = _origin(joint, where)
    axis = _joint_axis(joint, kind, where)
    lower, upper, effort, velocity = _joint_limits(joint, kind, where)
    mimic = _check_joint_extras(joint, where)
    info = JointInfo(
        name=name,
        type=kind,
        parent=parent,
        child=child,
        axis=axis,
        origin_xyz=xyz,
        origin_rpy=rpy,
        limit_lower=lower,
        limit_upper=upper,
        limit_effort=effort,
        limit_velocity=velocity,
    )
    return info, mimic


# --------------------------------------------------------------------------------------------
# Tree


def _check_root_element(root: etree._Element) -> str:
    if root.tag != "robot" and etree.QName(root).localname == "robot":
        _check_namespaces(root)  # a namespaced <robot>: say so
    if root.tag != "robot":
        raise _CheckError(f"root element is <{_clean(str(root.tag))}>, expected <robot>")
    name = root.get("name")
    if name is None or not name.strip():
        raise _CheckError("<robot> has no name")
    for el in root.iter(*(f"{{{ns}}}*" for ns in _XACRO_NAMESPACES)):
        raise _CheckError(
            f"contains the xacro element <{_clean(str(el.tag))}> (line {el.sourceline}); "
            "run xacro first"
        )
    _check_namespaces(root)
    return name


def _check_namespaces(root: etree._Element) -> None:
    """Refuse an element in an XML namespace outside ``<gazebo>`` extensions.

    The URDF parsers disagree on them: Pinocchio's and MuJoCo's (tinyxml) read
    ``<visual xmlns="urn:x">`` as ``<visual>`` and skip ``<x:visual>``, yourdfpy and lxml
    (these checks) skip both; a namespaced ``<visual>`` would load a mesh nothing checked.
    Gazebo blocks, which no parser here reads, may hold namespaced plugin elements.
    """
    for el in root.iter():
        if not isinstance(el.tag, str) or not el.tag.startswith("{"):
            continue  # comments, processing instructions, un-namespaced elements
        if any(a.tag == "gazebo" for a in el.iterancestors()):
            continue
        local = _clean(etree.QName(el).localname)
        raise _CheckError(
            f"element <{local}> (line {el.sourceline}) is in the XML namespace "
            f"{_quote(str(etree.QName(el).namespace))}; URDF elements take no namespace "
            f"(Pinocchio would read it as <{local}>, other parsers skip it): remove the "
            "xmlns declaration or the prefix"
        )


def _unique_names(elements: list[etree._Element], kind: str) -> list[str]:
    names = [_name_of(el, kind, i) for i, el in enumerate(elements)]
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise _CheckError(f"duplicate {kind} name {_quote(name)}")
        seen.add(name)
    return names


def _find_root_link(links: list[str], joints: list[JointInfo]) -> str:
    """Check that links and joints form one tree; return its root link."""
    known = set(links)
    parent_joint: dict[str, str] = {}
    for joint in joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in known:
                raise _CheckError(
                    f"joint {_quote(joint.name)} names {role} link {_quote(link)}, "
                    "which does not exist"
                )
        if joint.parent == joint.child:
            raise _CheckError(
                f"joint {_quote(joint.name)} connects link {_quote(joint.child)} to itself (cycle)"
            )
        if joint.child in parent_joint:
            raise _CheckError(
                f"link {_quote(joint.child)} has two parent joints: "
                f"{_quote(parent_joint[joint.child])} and {_quote(joint.name)}"
            )
        parent_joint[joint.child] = joint.name
    roots = [link for link in links if link not in parent_joint]
    if not roots:
        raise _CheckError("has no root link: the joints form a cycle through every link")
    if len(roots) > 1:
        raise _CheckError(f"has more than one root link: {_quote_list(roots)}")
    _check_reachable(roots[0], links, joints)
    return roots[0]


def _check_reachable(root: str, links: list[str], joints: list[JointInfo]) -> None:
    children: dict[str, list[str]] = {}
    for joint in joints:
        children.setdefault(joint.parent, []).append(joint.child)
    reached = {root}
    stack = [root]
    while stack:
        for child in children.get(stack.pop(), ()):
            if child not in reached:
                reached.add(child)
                stack.append(child)
    if len(reached) != len(links):
        lost = [link for link in links if link not in reached]
        raise _CheckError(
            f"has a cycle of joints not connected to root {_quote(root)}: {_quote_list(lost)}"
        )


def _check_depth(root: etree._Element, joint_els: list[etree._Element], max_depth: int) -> None:
    """Refuse a kinematic tree deeper than ``max_depth`` joints (cheap: names only).

    Runs before the full checks; a malformed tree (missing names, cycles) is left to them,
    and a cycle never loops here (each link is visited at most once)."""
    children: dict[str, list[str]] = {}
    has_parent: set[str] = set()
    for joint in joint_els:
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            continue
        p, c = parent.get("link"), child.get("link")
        if p is None or c is None:
            continue
        children.setdefault(p, []).append(c)
        has_parent.add(c)
    level = [str(el.get("name")) for el in root.findall("link") if el.get("name") not in has_parent]
    seen = set(level)
    depth = 0
    while level:
        nxt = [c for link in level for c in children.get(link, ()) if c not in seen]
        if not nxt:
            break
        seen.update(nxt)
        depth += 1
        if depth > max_depth:
            hard = limits.HARD_MAX_DEPTH
            how = (
                f"raise it (at most {hard}) with [robot] max_depth, --max-depth or "
                "load_robot(max_depth=...)"
                if max_depth < hard
                else "Pinocchio's URDF parser recurses once per level and would crash"
            )
            raise _CheckError(
                f"its kinematic tree is more than {max_depth} joints deep, over the limit of "
                f"{max_depth}; {how}"
            )
        level = nxt


def _check_mimics(mimics: dict[str, str], joint_names: set[str]) -> None:
    for joint, target in mimics.items():
        if target not in joint_names:
            raise _CheckError(
                f"joint {_quote(joint)} mimics joint {_quote(target)}, which does not exist"
            )
        if target == joint:
            raise _CheckError(f"joint {_quote(joint)} mimics itself")


def _check_tree(
    path: pathlib.Path,
    root: etree._Element,
    repair_inertia: bool = False,
    max_joints: int = limits.MAX_JOINTS,
    max_depth: int = limits.MAX_DEPTH,
    max_geometries: int = limits.MAX_GEOMETRIES,
) -> UrdfSummary:
    robot_name = _check_root_element(root)
    link_els = root.findall("link")
    joint_els = root.findall("joint")
    for kind, count in (("links", len(link_els)), ("joints", len(joint_els))):
        if count > MAX_ELEMENTS:
            raise _CheckError(f"has {count} {kind}, over the limit of {MAX_ELEMENTS}")
    moving = sum(1 for el in joint_els if el.get("type") != "fixed")
    if moving > max_joints:
        raise _CheckError(
            f"has {moving} joints, over the limit of {max_joints} joints that move (fixed "
            "ones not counted; Pinocchio's model data takes about 64 nv^3 bytes); raise it with "
            f"[robot] max_joints = {moving} in the scenario, --max-joints {moving} or "
            f"load_robot(max_joints={moving})"
        )
    shapes = sum(len(el.findall("visual")) + len(el.findall("collision")) for el in link_els)
    if shapes > max_geometries:
        raise _CheckError(
            f"has {shapes} <visual> and <collision> elements, over the limit of "
            f"{max_geometries} (Pinocchio's geometry build grows faster than their square); "
            f"raise it with [robot] max_geometries = {shapes} in the scenario, "
            f"--max-geometries {shapes} or load_robot(max_geometries={shapes})"
        )
    _check_depth(root, joint_els, max_depth)
    if not link_els:
        raise _CheckError("<robot> has no <link>")
    _check_color(root, "robot")
    links = _unique_names(link_els, "link")
    massless: list[str] = []
    total_mass = 0.0
    repairs: list[InertiaRepair] = []
    for name, el in zip(links, link_els, strict=True):
        where = f"link {_quote(name)}"
        mass = _link_mass(el, where, name, repair_inertia, repairs)
        if mass is None:
            massless.append(name)
        else:
            total_mass += mass
        _check_shapes(el, where)
    joint_names = _unique_names(joint_els, "joint")
    joints: list[JointInfo] = []
    mimics: dict[str, str] = {}
    for name, el in zip(joint_names, joint_els, strict=True):
        info, mimic = _joint_info(el, name)
        joints.append(info)
        if mimic is not None:
            mimics[name] = mimic
    root_link = _find_root_link(links, joints)
    _check_mimics(mimics, set(joint_names))
    return UrdfSummary(
        path=path,
        name=robot_name,
        links=tuple(links),
        joints=tuple(joints),
        root_link=root_link,
        massless_links=tuple(massless),
        total_mass=total_mass,
        inertia_repairs=tuple(repairs),
    )
