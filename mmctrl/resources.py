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

from .errors import RobotDescriptionError

__all__ = [
    "PACKAGE_HINT",
    "AssetRoots",
    "AssetWarning",
    "UntrustedFileError",
    "asset_roots",
    "confined_geometry_xml",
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
    urdf: str | os.PathLike[str], package_dirs: Sequence[str | os.PathLike[str]] = ()
) -> AssetRoots:
    """The roots of a URDF: its real folder, the package it lies in (:func:`own_package`),
    ``package_dirs`` (must exist), ``ROS_PACKAGE_PATH``.

    ``urdf``: the URDF file.
    """
    packages = real_folders(package_dirs)
    for extra in real_folders(ros_package_path(), strict=False):
        if extra not in packages:
            packages.append(extra)
    return AssetRoots(Path(os.path.realpath(os.fspath(urdf))), tuple(packages), own_package(urdf))


def resolve_mesh(filename: str, roots: AssetRoots) -> Path:
    """The real, confined path of a URDF ``<mesh filename>`` (see the module docstring).

    ``filename`` as written in the URDF; ``roots``: the URDF's :class:`AssetRoots`.
    """
    name = filename.strip()
    what = f"mesh {filename!r}"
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


def confined_geometry_xml(roots: AssetRoots, kind: str, *, meshes: bool = True) -> str:
    """The URDF text with every ``<mesh>`` of ``kind`` (``visual`` or ``collision``) replaced
    by its real, confined path, for Pinocchio to load exactly those files.

    ``meshes=False``: the ``kind`` elements holding meshes are removed instead (nothing is
    opened; primitives such as wheel cylinders stay). URDF ``<texture>`` elements are removed
    (nothing draws them).

    ``roots``: the URDF's :class:`AssetRoots` (:func:`asset_roots`).
    """
    from lxml import etree

    root = etree.parse(str(roots.urdf), _xml_parser()).getroot()
    for texture in list(root.iter("texture")):
        texture.getparent().remove(texture)
    for link in root.iter("link"):
        for element in list(link.findall(kind)):
            for mesh in element.iter("mesh"):
                if not meshes:
                    link.remove(element)
                    break
                mesh.set("filename", str(resolve_mesh(mesh.get("filename", ""), roots)))
    return str(etree.tostring(root, encoding="unicode"))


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
