"""Where the files a robot pulls in may come from: mesh and texture paths, resolved and confined.

The rule (``docs/trust.md``): a URDF's meshes, and a COLLADA mesh's textures, are read only
from inside the URDF's own folder tree and the package folders the user names
(``--package-dir DIR``, ``[robot] package_dirs``, the ``ROS_PACKAGE_PATH`` environment
variable; an example-robot-data robot's own package folders), all taken as real paths: every
candidate is resolved (symlinks followed, ``..`` removed) before it is compared with the
roots, so a symlink inside a package folder that points outside it is refused.

Mesh names:

* ``package://NAME/rest``: ``PKG/rest`` when the URDF lies in the package ``NAME`` (a
  ``package.xml`` naming ``NAME`` in its folder ``PKG``, the URDF's folder or up to two above:
  ``NAME/robots/x.urdf``), else ``DIR/NAME/rest`` for the first package folder ``DIR`` that
  holds it (or ``DIR/rest`` when ``DIR`` is itself the package ``NAME``);
* ``file:///abs/path`` and ``/abs/path``: that file;
* anything else (``mesh.obj``, ``meshes/base.stl``): relative to the URDF's folder.

A mesh outside the roots, missing, or not a regular file raises :class:`UntrustedFileError`
(one line naming the mesh and the flag). Textures are cosmetic: one outside the roots, missing
or not an image is dropped (the mesh keeps its colour) with an :class:`AssetWarning`.

Mesh formats (:data:`MESH_FORMATS`, by extension, as the loaders choose theirs): Pinocchio
hands a mesh to assimp, which follows the file's own references (a glTF buffer, an OBJ
``mtllib``), and trimesh also reads textures; so a mesh is accepted only in a format whose
references mmctrl reads and confines before any loader opens the file:

* STL: no references;
* OBJ: every ``mtllib``/``maplib`` name, and every texture name of those material files
  (``map_Kd``, ``bump``, ...), must resolve inside the roots (``call``/``csh`` refused);
* PLY: every header ``comment TextureFile`` name inside the roots;
* glTF (``.gltf``) and GLB (``.glb``): every ``uri`` of the JSON (buffers, images, any
  extension) a ``data:`` URI or a file name (no other scheme) inside the roots; a GLB's
  own binary chunk is fine;
* COLLADA (``.dae``): assimp reads no external file; the viewer's textures are confined by
  :func:`dae_with_textures`.

Any other extension is refused in one line naming the mesh and these formats.
"""

from __future__ import annotations

import base64
import dataclasses
import os
import re
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ..errors import RobotDescriptionError

__all__ = [
    "MESH_FORMATS",
    "MESH_LIMIT_HINT",
    "PACKAGE_HINT",
    "AssetRoots",
    "AssetWarning",
    "UntrustedFileError",
    "asset_roots",
    "check_mesh_file",
    "confined_geometry",
    "confined_geometry_xml",
    "confined_resolver",
    "dae_with_textures",
    "inside",
    "loader_reason",
    "own_package",
    "real_folders",
    "resolve_mesh",
    "ros_package_path",
]

#: How a user names a trusted folder (quoted in every error).
PACKAGE_HINT = "--package-dir DIR, [robot] package_dirs or ROS_PACKAGE_PATH"

#: Image types a texture may be (magic bytes -> MIME type); anything else is dropped.
_IMAGE_MAGIC: tuple[tuple[bytes, str], ...] = (
    (b"\x89PNG\r\n\x1a\n", "image/png"),
    (b"\xff\xd8\xff", "image/jpeg"),
    (b"GIF87a", "image/gif"),
    (b"GIF89a", "image/gif"),
    (b"BM", "image/bmp"),
)
_MAX_TEXTURE_BYTES = 64 * 2**20  # [B] a larger texture is dropped

#: The mesh formats accepted (lower-case extension -> name); see the module docstring.
MESH_FORMATS: dict[str, str] = {
    ".stl": "STL",
    ".obj": "OBJ",
    ".ply": "PLY",
    ".dae": "COLLADA",
    ".gltf": "glTF",
    ".glb": "GLB",
}
#: How a user raises the mesh size limit (quoted in its error).
MESH_LIMIT_HINT = "[robot] max_mesh_bytes in the scenario or load_robot(max_mesh_bytes=...)"

_LINE = 1 << 16  # [B] OBJ, MTL and PLY header lines are read in pieces of at most this
_MAX_HEADER = 1 << 20  # [B] a PLY header longer than this is refused
_OBJ_REFERENCES = frozenset({b"mtllib", b"maplib"})
_OBJ_REFUSED = frozenset({b"call", b"csh"})  # include another file, run a command
_MTL_TEXTURES = frozenset({b"bump", b"disp", b"decal", b"refl", b"norm"})


class UntrustedFileError(RobotDescriptionError):
    """A file a robot names lies outside the trusted folders, or cannot be used."""


class AssetWarning(UserWarning):
    """A cosmetic file (a texture) was dropped; the scene is drawn without it."""


def ros_package_path() -> tuple[str, ...]:
    """The folders of ``ROS_PACKAGE_PATH`` (empty entries ignored)."""
    return tuple(p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p)


def real_folders(folders: Iterable[str | os.PathLike[str]], *, strict: bool = True) -> list[Path]:
    """Real paths of ``folders``, in order, without repeats.

    ``strict``: a folder that does not exist raises (a user's ``--package-dir``); otherwise it
    is skipped (``ROS_PACKAGE_PATH`` entries).
    """
    out: list[Path] = []
    for folder in folders:
        real = Path(os.path.realpath(os.fspath(folder)))
        if not real.is_dir():
            if strict:
                raise UntrustedFileError(f"package folder {os.fspath(folder)!r} is not a folder")
            continue
        if real not in out:
            out.append(real)
    return out


def inside(real: Path, roots: Iterable[Path]) -> bool:
    """True if the real path ``real`` lies in (or is) one of the real folders ``roots``."""
    return any(real == root or root in real.parents for root in roots)


@dataclasses.dataclass(frozen=True)
class AssetRoots:
    """The folders a robot's files may come from (all real paths).

    ``urdf`` is the URDF file; ``packages`` the package folders in search order (those given
    to :func:`asset_roots`, then ``ROS_PACKAGE_PATH``).
    """

    urdf: Path
    packages: tuple[Path, ...] = ()
    max_mesh_bytes: int | None = None  # a larger mesh file is refused (None: no limit)
    #: the package the URDF lies in (:func:`own_package`): ``(NAME, its real folder)``
    own: tuple[str, Path] | None = None

    @property
    def folders(self) -> tuple[Path, ...]:
        own = (self.own[1],) if self.own is not None else ()
        return (self.urdf.parent, *own, *self.packages)

    def confine(self, path: str | os.PathLike[str], what: str) -> Path:
        """The real path of ``path`` if it is a regular file inside the roots; else raise."""
        real = Path(os.path.realpath(os.fspath(path)))
        if not inside(real, self.folders):
            raise UntrustedFileError(
                f"{self.urdf}: {what} resolves to {real}, outside the URDF's folder "
                f"{self.urdf.parent} and the package folders; files are read only from "
                f"folders you trust: name one that holds it ({PACKAGE_HINT})"
            )
        if not real.is_file():
            raise UntrustedFileError(f"{self.urdf}: {what}: {real} is not a regular file")
        return real


#: how many folders above a URDF's own folder :func:`own_package` looks for a package.xml
_PACKAGE_LEVELS = 2
_PACKAGE_XML_BYTES = 1 << 20  # [B] a larger package.xml is not read


def own_package(urdf: str | os.PathLike[str]) -> tuple[str, Path] | None:
    """The ROS package a URDF lies in: ``(NAME, folder)`` of the nearest ``package.xml`` in
    the URDF's folder or the :data:`_PACKAGE_LEVELS` folders above it (``NAME/robots/x.urdf``
    beside ``NAME/package.xml``), ``NAME`` its ``<name>``; ``None`` without one.

    That folder is trusted like the URDF's own (``package://NAME/...`` resolves there): a
    package's description names its own files. ``urdf``: the URDF file (real path taken).
    """
    from lxml import etree

    folder = Path(os.path.realpath(os.fspath(urdf))).parent
    for candidate in [folder, *folder.parents][: _PACKAGE_LEVELS + 1]:
        manifest = candidate / "package.xml"
        if not manifest.is_file():
            continue
        if manifest.stat().st_size > _PACKAGE_XML_BYTES:
            return None
        try:
            root = etree.fromstring(manifest.read_bytes(), _xml_parser())
        except etree.XMLSyntaxError:
            return None
        name = (root.findtext("name") or "").strip()
        return (name, candidate) if re.fullmatch(r"[A-Za-z0-9_.-]+", name) else None
    return None


def asset_roots(
    urdf: str | os.PathLike[str],
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    max_mesh_bytes: int | None = None,
) -> AssetRoots:
    """The roots of a URDF: its real folder, the package it lies in (:func:`own_package`),
    ``package_dirs`` (must exist), ``ROS_PACKAGE_PATH``.

    ``urdf``: the URDF file; ``max_mesh_bytes``: the largest mesh file accepted (None: any).
    """
    packages = real_folders(package_dirs)
    for extra in real_folders(ros_package_path(), strict=False):
        if extra not in packages:
            packages.append(extra)
    real = Path(os.path.realpath(os.fspath(urdf)))
    return AssetRoots(real, tuple(packages), max_mesh_bytes, own_package(urdf))


def resolve_mesh(filename: str, roots: AssetRoots) -> Path:
    """The real, confined path of a URDF ``<mesh filename>`` (see the module docstring):
    inside the roots, in one of :data:`MESH_FORMATS`, every file it refers to inside the
    roots, and no larger than ``roots.max_mesh_bytes``.

    ``filename`` as written in the URDF; ``roots``: the URDF's :class:`AssetRoots`.
    """
    what = f"mesh {filename!r}"
    real = _mesh_path(filename, roots, what)
    check_mesh_file(real, roots, what)
    return real


def _mesh_path(filename: str, roots: AssetRoots, what: str) -> Path:
    name = filename.strip()
    if name.startswith("package://"):
        rest = name[len("package://") :]
        package, _, inner = rest.partition("/")
        if not package or not inner:
            raise UntrustedFileError(f"{roots.urdf}: {what}: expected package://NAME/PATH")
        candidates = [roots.own[1] / inner] if roots.own and roots.own[0] == package else []
        candidates += [root / package / inner for root in roots.packages]
        candidates += [root / inner for root in roots.packages if root.name == package]
        for candidate in candidates:
            if os.path.lexists(candidate):
                return roots.confine(candidate, what)
        searched = ", ".join(map(str, roots.packages)) or "none"
        if roots.own is not None:
            searched += f"; the URDF's own package is {roots.own[0]!r} at {roots.own[1]}"
        raise UntrustedFileError(
            f"{roots.urdf}: {what}: package {package!r} not found in the package folders "
            f"({searched}); name the folder that holds {package}/ ({PACKAGE_HINT})"
        )
    if "://" in name and not name.startswith("file://"):
        scheme = name.split("://", 1)[0]
        raise UntrustedFileError(f"{roots.urdf}: {what}: unsupported URI scheme {scheme!r}://")
    path = Path(name.removeprefix("file://"))
    if not path.is_absolute():
        path = roots.urdf.parent / path
    if not os.path.lexists(path):
        raise UntrustedFileError(
            f"{roots.urdf}: {what}: {path} does not exist (a relative name is read beside the "
            f"URDF; for package://NAME/... name the package's folder: {PACKAGE_HINT})"
        )
    return roots.confine(path, what)


def check_mesh_file(real: Path, roots: AssetRoots, what: str) -> None:
    """Refuse the confined mesh file ``real`` unless its format is accepted, its size within
    ``roots.max_mesh_bytes`` and every file it names inside the roots (module docstring).

    ``what`` names the mesh in the error.
    """
    where = f"{roots.urdf}: {what}"
    suffix = real.suffix.lower()
    if suffix not in MESH_FORMATS:
        accepted = ", ".join(f"{kind} ({ext})" for ext, kind in MESH_FORMATS.items())
        raise UntrustedFileError(
            f"{where}: the mesh format {suffix or '(no extension)'!r} is not accepted "
            f"(accepted: {accepted}); convert the mesh to one of them"
        )
    size = real.stat().st_size
    if roots.max_mesh_bytes is not None and size > roots.max_mesh_bytes:
        raise UntrustedFileError(
            f"{where}: {real} is {size} bytes, over the limit of {roots.max_mesh_bytes} bytes "
            f"for a robot's mesh files; raise it with {MESH_LIMIT_HINT}"
        )
    folders = roots.folders
    if suffix == ".obj":
        _check_obj(real, folders, where)
    elif suffix == ".ply":
        _check_ply(real, folders, where)
    elif suffix in (".gltf", ".glb"):
        _check_gltf(real, folders, where)


def _refuse_outside(base: Path, name: str, folders: Sequence[Path], where: str, kind: str) -> None:
    """Refuse ``name`` (a reference read in a mesh file of folder ``base``) unless every way a
    loader may read it (as written, ``\\`` as ``/``, percent-decoded) lies inside ``folders``."""
    from urllib.parse import unquote

    text = name.strip()
    forms = {text, text.replace("\\", "/"), unquote(text), unquote(text).replace("\\", "/")}
    for form in forms:
        path = form.removeprefix("file://")
        real = Path(os.path.realpath(base / path)) if path else base
        if not inside(real, folders):
            raise UntrustedFileError(
                f"{where}: its {kind} {_short(text)!r} resolves to {real}, outside the trusted "
                f"folders; a mesh may name only files inside them ({PACKAGE_HINT})"
            )


def _short(text: str, limit: int = 200) -> str:
    return text if len(text) <= limit else text[:limit] + "..."


def _line_starts(path: Path) -> Iterable[bytes]:
    """The first piece (at most ``_LINE`` bytes) of every line of ``path``, streamed."""
    with path.open("rb") as fh:
        start = True
        while piece := fh.readline(_LINE):
            if start:
                yield piece
            start = piece.endswith(b"\n")


def _names(rest: bytes) -> list[str]:
    """The names a reference statement may mean: the whole rest of the line and each word."""
    text = os.fsdecode(rest.strip())
    return [text, *text.split()] if text else []


def _check_obj(real: Path, folders: Sequence[Path], where: str) -> None:
    for line in _line_starts(real):
        words = line.split(None, 1)
        if not words:
            continue
        keyword = words[0].lower()
        if keyword in _OBJ_REFUSED:
            raise UntrustedFileError(
                f"{where}: the OBJ statement {os.fsdecode(words[0])!r} (another file or a "
                "command) is not accepted"
            )
        if keyword not in _OBJ_REFERENCES:
            continue
        rest = words[1] if len(words) > 1 else b""
        for name in _names(rest):
            _refuse_outside(real.parent, name, folders, where, "material library")
        if keyword == b"mtllib":
            for name in _names(rest):
                mtl = Path(os.path.realpath(real.parent / name))
                if mtl.is_file():
                    _check_mtl(mtl, folders, where)


def _check_mtl(mtl: Path, folders: Sequence[Path], where: str) -> None:
    for line in _line_starts(mtl):
        words = line.split(None, 1)
        if not words:
            continue
        keyword = words[0].lower()
        if keyword.startswith(b"map_") or keyword in _MTL_TEXTURES:
            for name in _names(words[1] if len(words) > 1 else b""):
                _refuse_outside(mtl.parent, name, folders, f"{where} ({mtl.name})", "texture")


def _check_ply(real: Path, folders: Sequence[Path], where: str) -> None:
    with real.open("rb") as fh:
        head = fh.read(_MAX_HEADER)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise UntrustedFileError(f"{where}: {real} is not a PLY file (no ply ... end_header)")
    for line in head[:end].splitlines():
        words = line.split()
        if len(words) >= 2 and words[0] == b"comment" and words[1].lower() == b"texturefile":
            rest = line.split(None, 2)[2] if len(words) > 2 else b""
            for name in _names(rest):
                _refuse_outside(real.parent, name, folders, where, "texture")


def _gltf_json(real: Path, where: str) -> Any:
    import json
    import struct

    data = real.read_bytes()
    if real.suffix.lower() == ".glb":
        if len(data) < 20 or data[:4] != b"glTF":
            raise UntrustedFileError(f"{where}: {real} is not a GLB file (no glTF header)")
        version, _total, length, kind = struct.unpack_from("<IIII", data, 4)
        # version 2: the first chunk is JSON; version 1: the content follows, format 0 = JSON
        if (version, kind) not in ((2, 0x4E4F534A), (1, 0)):
            raise UntrustedFileError(f"{where}: {real}: GLB version {version} is not read")
        data = data[20 : 20 + length]
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise UntrustedFileError(f"{where}: {real} is not glTF (its JSON does not parse)") from None


def _check_gltf(real: Path, folders: Sequence[Path], where: str) -> None:
    stack = [_gltf_json(real, where)]
    while stack:  # every "uri" at any depth: buffers, images, shaders, extensions
        item = stack.pop()
        if isinstance(item, dict):
            for key, value in item.items():
                if key == "uri":
                    if not isinstance(value, str):
                        raise UntrustedFileError(f"{where}: a glTF uri that is not text")
                    if value.startswith("data:"):
                        continue
                    if re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", value):
                        raise UntrustedFileError(
                            f"{where}: the glTF uri {_short(value)!r} is neither data: nor a "
                            "relative file name"
                        )
                    _refuse_outside(real.parent, value, folders, where, "glTF uri")
                else:
                    stack.append(value)
        elif isinstance(item, list):
            stack.extend(item)


def confined_resolver(mesh: Path, roots: AssetRoots) -> Any:
    """A trimesh resolver for ``mesh`` (already confined) that reads only files inside the
    roots: trimesh follows a mesh's material libraries, textures and buffers itself."""
    from trimesh.resolvers import FilePathResolver

    folders = roots.folders

    class _Confined(FilePathResolver):  # type: ignore[misc]
        def get(self, name: str) -> bytes:
            _refuse_outside(Path(self.parent), name, folders, str(mesh), "reference")
            return bytes(super().get(name))

    return _Confined(str(mesh))


_CPP_WHERE = re.compile(r"From file: .*? at line: \d+ message: ")


def loader_reason(exc: BaseException) -> str:
    """A mesh loader's error as one short line (no C++ file and line, no stale hint).

    ``exc``: the loader's exception.
    """
    text = " ".join(str(exc).split())
    text = _CPP_WHERE.sub("", text).replace(" Hint: the mesh directory may be wrong.", "")
    return re.sub(r"Could not load resource (\S+) ", r"\1: ", text)


def _xml_parser() -> Any:
    from lxml import etree

    return etree.XMLParser(
        resolve_entities=False, no_network=True, recover=False, load_dtd=False, huge_tree=False
    )


def confined_geometry(
    roots: AssetRoots, kind: str, *, meshes: bool = True
) -> tuple[str, tuple[Path, ...]]:
    """The URDF text with every ``<mesh>`` of ``kind`` (``visual`` or ``collision``) replaced
    by its real, confined path (:func:`resolve_mesh`), for Pinocchio to load exactly those
    files, and those files (each once).

    ``meshes=False``: the ``kind`` elements holding meshes are removed instead (nothing is
    opened; primitives such as wheel cylinders stay). URDF ``<texture>`` elements are removed
    (nothing draws them).

    ``roots``: the URDF's :class:`AssetRoots` (:func:`asset_roots`).
    """
    from lxml import etree

    root = etree.parse(str(roots.urdf), _xml_parser()).getroot()
    for texture in list(root.iter("texture")):
        texture.getparent().remove(texture)
    files: dict[Path, None] = {}
    for link in root.iter("link"):
        for element in list(link.findall(kind)):
            for mesh in element.iter("mesh"):
                if not meshes:
                    link.remove(element)
                    break
                real = resolve_mesh(mesh.get("filename", ""), roots)
                files[real] = None
                mesh.set("filename", str(real))
    return str(etree.tostring(root, encoding="unicode")), tuple(files)


def confined_geometry_xml(roots: AssetRoots, kind: str, *, meshes: bool = True) -> str:
    """The text of :func:`confined_geometry`.

    ``roots``, ``kind``, ``meshes``: as :func:`confined_geometry`."""
    return confined_geometry(roots, kind, meshes=meshes)[0]


# ---------------------------------------------------------------------------- textures


def _image_type(path: Path) -> str | None:
    with path.open("rb") as fh:
        head = fh.read(16)
    for magic, mime in _IMAGE_MAGIC:
        if head.startswith(magic):
            return mime
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "image/webp"
    return None


def _texture(dae: Path, text: str, roots: Sequence[Path]) -> tuple[str | None, str]:
    """(data URI or None, why it was dropped) of one ``<image><init_from>``."""
    if text.startswith("data:"):
        return None, "inline data is not loaded"
    if "://" in text and not text.startswith("file://"):
        return None, "not a local file"
    from urllib.parse import unquote

    path = Path(unquote(text.removeprefix("file://")))
    if not path.is_absolute():
        path = dae.parent / path
    real = Path(os.path.realpath(path))
    if not inside(real, roots):
        return None, f"{real} lies outside the trusted folders ({PACKAGE_HINT})"
    if not real.is_file():
        return None, f"{real} is not a file"
    if real.stat().st_size > _MAX_TEXTURE_BYTES:
        return None, f"{real} is larger than {_MAX_TEXTURE_BYTES >> 20} MB"
    mime = _image_type(real)
    if mime is None:
        return None, f"{real} is not a PNG, JPEG, GIF, BMP or WebP image"
    data = base64.b64encode(real.read_bytes()).decode("ascii")
    return f"data:{mime};base64,{data}", ""


def dae_with_textures(
    dae: str | os.PathLike[str], roots: Sequence[Path] | None = None
) -> tuple[str, dict[str, str]]:
    """A COLLADA file's text and its textures as data URIs, keyed by ``init_from``.

    Textures are read only from inside ``roots`` (real folders; default: the DAE's own folder
    tree), after resolving symlinks; any other ``<library_images>`` entry is removed from the
    text and dropped with one :class:`AssetWarning` (the mesh keeps its colour).

    ``dae``: the COLLADA file.
    """
    from lxml import etree

    path = Path(dae)
    allowed = list(roots) if roots is not None else [Path(os.path.realpath(path)).parent]
    raw = path.read_bytes()
    try:
        tree = etree.fromstring(raw, _xml_parser())
    except etree.XMLSyntaxError:
        return raw.decode("utf-8", "replace"), {}  # not XML: the viewer shows nothing anyway
    resources: dict[str, str] = {}
    dropped: list[str] = []
    for library in [e for e in tree.iter() if etree.QName(e).localname == "library_images"]:
        for image in list(library):
            refs = [e for e in image.iter() if etree.QName(e).localname in ("init_from", "ref")]
            texts = [(e.text or "").strip() for e in refs if (e.text or "").strip()]
            if not texts:
                continue
            uri, why = _texture(path, texts[-1], allowed)
            if uri is None:
                dropped.append(f"{texts[-1]!r} ({why})")
                library.remove(image)
                continue
            resources[texts[-1]] = uri
            resources.setdefault(str(Path(texts[-1])), uri)
    if not dropped:
        return raw.decode("utf-8", "replace"), resources
    warnings.warn(
        f"{path}: texture {'; '.join(dropped)} dropped; drawn in colour only",
        AssetWarning,
        stacklevel=2,
    )
    return str(etree.tostring(tree, encoding="unicode")), resources
