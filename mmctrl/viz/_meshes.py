"""A replay's meshes: each file read once, sent once, as compact binary the page instances.

A comparison replay shows one robot per run, and a robot shows one mesh file on many links
(ANYmal's drive on eight, TIAGo's finger on fifteen). :class:`MeshStore` reads each STL and
COLLADA file once per replay (trimesh; COLLADA through
:func:`mmctrl.model.resources.dae_with_textures`, so a texture outside the trusted folders is
dropped exactly as before) and packs its triangles into one binary buffer:

* positions as ``uint16`` on the part's bounding box (a step of 1/65535 of its size: 15 um
  on a 1 m part), normals as ``int8`` (unit vectors to 1/127), texture coordinates as
  ``uint16`` on their range, indices as ``uint16`` (``uint32`` past 65,535 vertices);
* each texture once, its image as read, or scaled down to :data:`TEXTURE_MAX_PX` pixels on
  its longer side (JPEG, or PNG when it has transparency) when larger;
* each file simplified (:func:`decimated`) to at most :data:`TRIANGLE_BUDGET` triangles, and
  all of them further, alike, until every link of every robot draws at most
  :data:`DRAWN_BUDGET` in all (the uses are counted as the robots are recorded; the files
  are simplified and packed when the page's payload is made).

The page (:mod:`mmctrl.viz.replay`) builds one three.js geometry per part and one texture per
image, and every robot's link that shows the mesh refers to those (a mesh is uploaded to the
GPU once, however many robots show it). Files of the other formats (OBJ, PLY, glTF, GLB), and
any mesh trimesh cannot read, keep the viewer's own loaders (meshcat commands).
"""

from __future__ import annotations

import base64
import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "DRAWN_BUDGET",
    "MESH_BLOB_FORMATS",
    "TEXTURE_MAX_PX",
    "TRIANGLE_BUDGET",
    "MeshStore",
    "decimated",
]

#: Mesh formats read once and sent as binary (the others keep meshcat's own loaders).
MESH_BLOB_FORMATS = (".stl", ".dae")
#: [px] a texture larger than this on its longer side is scaled down to it.
TEXTURE_MAX_PX = 512
#: the most triangles a mesh file (a link's mesh) keeps in a replay; a larger one is
#: simplified by quadric edge collapse (:func:`decimated`) to at most this many
TRIANGLE_BUDGET = 3000
#: the most triangles a replay draws per frame, every link of every robot counted (the
#: files are simplified further, all alike, to keep within it): a software renderer
#: (headless Chromium's SwiftShader) draws about 100,000 in one to two seconds per frame
DRAWN_BUDGET = 40_000
_DATA_URI = re.compile(r"data:(image/[a-z]+);base64,(.*)", re.S)


@dataclass
class _Blob:
    """The binary buffer: segments appended at 4-byte boundaries."""

    parts: list[bytes] = field(default_factory=list)
    size: int = 0

    def add(self, array: np.ndarray) -> dict[str, Any]:
        data = np.ascontiguousarray(array).tobytes()
        seg = {"offset": self.size, "count": int(array.size), "type": array.dtype.str[1:]}
        pad = -len(data) % 4
        self.parts.append(data + b"\0" * pad)
        self.size += len(data) + pad
        return seg

    def base64(self) -> str:
        return base64.b64encode(b"".join(self.parts)).decode("ascii")


def _quantised(values: np.ndarray, blob: _Blob) -> dict[str, Any]:
    """``values`` (n, k) as uint16 on their per-column range: ``lo + q * step``."""
    lo = values.min(axis=0)
    hi = values.max(axis=0)
    step = np.where(hi > lo, (hi - lo) / 65535.0, 1.0)
    q = np.rint((values - lo) / step).clip(0, 65535).astype("<u2")
    return {**blob.add(q), "lo": lo.tolist(), "step": step.tolist(), "size": values.shape[1]}


def _texture_uri(uri: str) -> str:
    """The texture's data URI, scaled down to :data:`TEXTURE_MAX_PX` when larger."""
    m = _DATA_URI.fullmatch(uri)
    if m is None:
        return uri
    from PIL import Image

    raw = base64.b64decode(m.group(2))
    try:
        with Image.open(io.BytesIO(raw)) as img:
            if max(img.size) <= TEXTURE_MAX_PX:
                return uri
            img.thumbnail((TEXTURE_MAX_PX, TEXTURE_MAX_PX))
            out = io.BytesIO()
            if img.mode in ("RGBA", "LA", "P") and "A" in img.convert("RGBA").getbands():
                img.convert("RGBA").save(out, "PNG", optimize=True)
                mime = "image/png"
            else:
                img.convert("RGB").save(out, "JPEG", quality=85)
                mime = "image/jpeg"
    except (OSError, ValueError):
        return uri  # the viewer decodes it, or shows the colour
    return f"data:{mime};base64,{base64.b64encode(out.getvalue()).decode('ascii')}"


class MeshStore:
    """The meshes of one replay, each file stored once (see the module docstring).

    ``mesh(path, roots)`` returns the id of the file's entry (its parts), or ``None`` when it
    is not one of :data:`MESH_BLOB_FORMATS` or trimesh cannot read it (the caller then uses
    meshcat's loaders). ``roots``: the real folders its textures may come from (``None``: the
    mesh's own folder tree).
    """

    def __init__(self) -> None:
        self._blob = _Blob()
        self._ids: dict[tuple[str, tuple[str, ...] | None], int | None] = {}
        # (file name, parts within the file's budget), simplified further when packed
        self._raw: list[tuple[str, list[tuple[Any, ...]]]] = []
        self._uses: list[int] = []
        self.meshes: list[dict[str, Any]] = []
        self.images: list[str] = []
        self._image_ids: dict[str, int] = {}
        self.triangles = 0

    def mesh(self, path: str | os.PathLike[str], roots: Any = None) -> int | None:
        """The id of ``path``'s entry (read now, on its first use), counted as one more use:
        one more link that shows it (the triangles drawn per frame, :data:`DRAWN_BUDGET`);
        ``None`` when meshcat's loaders are to show it."""
        real = os.path.realpath(os.fspath(path))
        key = (real, None if roots is None else tuple(str(r) for r in roots))
        if key not in self._ids:
            self._ids[key] = self._read(Path(real), roots)
        mesh_id = self._ids[key]
        if mesh_id is not None:
            self._uses[mesh_id] += 1
        return mesh_id

    def _read(self, path: Path, roots: Any) -> int | None:
        if path.suffix.lower() not in MESH_BLOB_FORMATS:
            return None
        try:  # within the file's budget at once: what is kept is at most that
            parts = _reduced(_read_raw(path, roots), TRIANGLE_BUDGET)
        except Exception:  # noqa: BLE001 (any reader failure: meshcat's loaders take over)
            return None
        if not parts:
            return None
        self._raw.append((path.name, parts))
        self._uses.append(0)
        return len(self._raw) - 1

    def budgets(self) -> list[int]:
        """Each entry's triangle budget: at most :data:`TRIANGLE_BUDGET` per file, and all
        of them scaled alike so that every use (each link of each robot showing it) draws
        at most :data:`DRAWN_BUDGET` triangles in all (at least 12 per part)."""
        raw = [sum(len(p[1]) for p in parts) for _, parts in self._raw]
        capped = [min(n, TRIANGLE_BUDGET) for n in raw]
        drawn = sum(u * n for u, n in zip(self._uses, capped, strict=True))
        scale = min(1.0, DRAWN_BUDGET / drawn) if drawn else 1.0
        return [
            min(n, max(12 * len(parts), int(scale * c)))
            for n, c, (_, parts) in zip(raw, capped, self._raw, strict=True)
        ]

    def _pack(self) -> None:
        """Simplify every file to its budget (:meth:`budgets`) and pack it into the
        buffer, once, when the uses are all known (the page's payload)."""
        if len(self.meshes) == len(self._raw):
            return
        for (name, read), budget in zip(self._raw, self.budgets(), strict=True):
            self.meshes.append(self._entry(name, _simplified(read, budget)))

    def _entry(self, name: str, parts: list[tuple[Any, ...]]) -> dict[str, Any]:
        # one geometry per file: the parts' vertices one after the other, one draw group
        # (and one material) per part
        sizes = [len(p[0]) for p in parts]
        base = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        vertices = np.concatenate([p[0] for p in parts])
        normals = np.concatenate([p[1] for p in parts])
        faces = np.concatenate([p[3] + b for p, b in zip(parts, base, strict=True)])
        entry: dict[str, Any] = {"file": name, "position": _quantised(vertices, self._blob)}
        entry["normal"] = self._blob.add(np.rint(np.clip(normals, -1, 1) * 127).astype("i1"))
        if any(p[2] is not None for p in parts):
            uv = np.concatenate([p[2] if p[2] is not None else np.zeros((n, 2)) for p, n in
                                 zip(parts, sizes, strict=True)])  # fmt: skip
            entry["uv"] = _quantised(uv, self._blob)
        index_type = "<u2" if len(vertices) <= 65535 else "<u4"
        entry["index"] = self._blob.add(faces.astype(index_type).reshape(-1))
        groups = []
        start = 0
        for _vertices, _normals, uv_k, faces_k, colour, texture in parts:
            group: dict[str, Any] = {"start": start, "count": 3 * len(faces_k)}
            group["colour"] = [float(c) for c in colour]
            if uv_k is not None and texture is not None:
                group["image"] = self._image(texture)
            groups.append(group)
            start += 3 * len(faces_k)
        entry["groups"] = groups
        self.triangles += len(faces)
        return entry

    def _image(self, uri: str) -> int:
        if uri not in self._image_ids:
            self._image_ids[uri] = len(self.images)
            self.images.append(_texture_uri(uri))
        return self._image_ids[uri]

    def add_array(self, values: np.ndarray) -> dict[str, Any]:
        """Append ``values`` as they are (their dtype); its segment."""
        return self._blob.add(np.asarray(values))

    def add_quantised(self, values: np.ndarray) -> dict[str, Any]:
        """Append ``values`` (n, k) as uint16 on their per-column range; its segment."""
        return _quantised(np.asarray(values, dtype=float), self._blob)

    def add_unit(self, values: np.ndarray) -> dict[str, Any]:
        """Append ``values`` in [-1, 1] (unit quaternions) as int16 (x 32767); its segment."""
        q = np.rint(np.clip(np.asarray(values, dtype=float), -1.0, 1.0) * 32767.0)
        return {**self._blob.add(q.astype("<i2")), "size": int(np.shape(values)[1])}

    def payload(self) -> dict[str, Any]:
        """What the page reads: the buffer (base64), the meshes (simplified to their
        budgets now) and the images."""
        self._pack()
        return {"blob": self._blob.base64(), "meshes": self.meshes, "images": self.images}


def decimated(
    vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None, budget: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(vertices, faces, uv)`` with at most ``budget`` triangles, by quadric edge
    collapse (``fast-simplification``, Fast-Quadric-Mesh-Simplification: each collapse
    the one that moves the surface least, measured by the quadric error of Garland and
    Heckbert).

    The vertices are welded first, one per position and texture coordinate (STL and
    COLLADA readers repeat them per corner), so the simplification sees the surface's
    connectivity; a texture seam (one position, two texture coordinates) stays an edge
    between two charts (a collapse follows an edge: the vertices merged into one are of one
    chart), and a vertex kept takes the mean texture coordinate of the vertices merged into
    it. A mesh within the budget is returned as it is.
    """
    if len(faces) <= budget:
        return vertices, faces, uv
    import fast_simplification

    key = vertices if uv is None else np.column_stack([vertices, uv])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    points, welded_uv = vertices[first], None if uv is None else uv[first]
    tri = _distinct(inverse[faces])
    target = budget
    for _ in range(8):  # the library may stop above its target: ask for fewer
        new_points, new_tri, collapses = fast_simplification.simplify(
            points, tri, target_count=min(target, len(tri) - 1), return_collapses=True
        )
        new_tri = _distinct(new_tri.astype(np.int64))
        if len(new_tri) <= budget:
            break
        target = max(4, int(target * budget / len(new_tri)) - 1)
    else:  # never seen: the budget holds, at the cost of holes
        new_tri = new_tri[:budget]
    new_uv = None
    if welded_uv is not None:  # the mean texture coordinate of the vertices merged into each
        _, _, mapping = fast_simplification.replay_simplification(points, tri, collapses)
        inside = (mapping >= 0) & (mapping < len(new_points))
        count = np.bincount(mapping[inside], minlength=len(new_points)).astype(float)
        new_uv = np.zeros((len(new_points), welded_uv.shape[1]))
        np.add.at(new_uv, mapping[inside], welded_uv[inside])
        new_uv /= np.maximum(count, 1.0)[:, None]
    used, new_tri = np.unique(new_tri, return_inverse=True)  # drop the unused vertices
    return (
        np.asarray(new_points, dtype=float)[used],
        new_tri.reshape(-1, 3),
        None if new_uv is None else new_uv[used],
    )


def _distinct(tri: np.ndarray) -> np.ndarray:
    """The triangles of ``tri`` (m, 3) with three distinct corners, each set of corners once
    (either winding: a fin where two faces met), in their order."""
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
    return tri[np.sort(first)]


def _read_raw(path: Path, roots: Any) -> list[tuple[Any, ...]]:
    """``(vertices, faces, uv, rgba, texture data URI)`` of each part of ``path``, as read."""
    import trimesh

    from ..model.resources import dae_with_textures

    if path.suffix.lower() == ".dae":
        text, resources = dae_with_textures(path, roots)  # warns of a texture it drops
        files: dict[str, bytes] = {}  # the textures dae_with_textures kept, by name
        for name, uri in resources.items():
            m = _DATA_URI.fullmatch(uri)
            if m is not None:
                files[name] = base64.b64decode(m.group(2))
        loaded = trimesh.load_scene(
            io.BytesIO(_no_doctype(text)), file_type="dae", resolver=files, process=False
        )
        images = {uri: uri for uri in resources.values()}
    else:
        loaded = trimesh.load_scene(str(path), file_type="stl", process=False)
        images = {}
    read: list[tuple[np.ndarray, np.ndarray, Any, list[float], str | None]] = []
    for name in loaded.graph.nodes_geometry:
        transform, geom_name = loaded.graph[name]
        mesh = loaded.geometry[geom_name]
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        mesh = mesh.copy()
        mesh.apply_transform(transform)
        colour, uv, texture = _material(mesh, images)
        vertices = np.asarray(mesh.vertices, dtype=float)
        read.append((vertices, np.asarray(mesh.faces, dtype=np.int64), uv, colour, texture))
    return read


def _reduced(read: list[tuple[Any, ...]], budget: int) -> list[tuple[Any, ...]]:
    """The parts of a file as :func:`_read_raw` reads them, simplified to ``budget``
    triangles in all, shared by the parts in proportion to their triangles (at least 12
    each)."""
    total = sum(len(faces) for _, faces, _, _, _ in read)
    out: list[tuple[Any, ...]] = []
    for vertices, faces, uv, colour, texture in read:
        part = max(12, int(budget * len(faces) / max(total, 1)))
        out.append((*decimated(vertices, faces, uv, part), colour, texture))
    return out


def _simplified(read: list[tuple[Any, ...]], budget: int) -> list[tuple[Any, ...]]:
    """``(vertices, normals, uv, faces, rgba, texture)`` of each part of a file
    (:func:`_reduced` to ``budget``), normals per vertex."""
    import trimesh

    out: list[tuple[Any, ...]] = []
    for vertices, faces, uv, colour, texture in _reduced(read, budget):
        shape = trimesh.Trimesh(vertices, faces, process=False)
        if uv is None:  # split vertices on sharp edges: flat faces stay flat
            shape = shape.smooth_shaded
            vertices = np.asarray(shape.vertices, dtype=float)
            faces = np.asarray(shape.faces, dtype=np.int64)
        normals = np.asarray(shape.vertex_normals, dtype=float)
        out.append((vertices, normals, uv, faces, colour, texture))
    return out


def _material(mesh: Any, images: dict[str, str]) -> tuple[list[float], Any, str | None]:
    """(rgba, uv or None, texture data URI or None) of a trimesh part."""
    visual = mesh.visual
    rgba = [0.9, 0.9, 0.9, 1.0]
    uv = None
    texture = None
    material = getattr(visual, "material", None)
    if material is not None:
        factor = getattr(material, "baseColorFactor", None)
        if factor is None:
            factor = getattr(material, "diffuse", None)
        if factor is not None:
            rgba = [float(c) / 255.0 for c in np.asarray(factor, dtype=float)[:4]]
            if len(rgba) == 3:
                rgba.append(1.0)
        image = getattr(material, "baseColorTexture", None)
        if image is None:
            image = getattr(material, "image", None)
        uv_array = getattr(visual, "uv", None)
        if image is not None and uv_array is not None and len(uv_array) == len(mesh.vertices):
            texture = _image_uri(image, images)
            if texture is not None:
                uv = np.asarray(uv_array, dtype=float)
    elif getattr(visual, "kind", None) == "face" or getattr(visual, "kind", None) == "vertex":
        colours = np.asarray(visual.main_color, dtype=float)[:4] / 255.0
        rgba = [float(c) for c in colours]
    return rgba, uv, texture


def _image_uri(image: Any, images: dict[str, str]) -> str | None:
    """The kept texture (its data URI, as read) that trimesh decoded into ``image``."""
    from PIL import Image

    try:
        pixels = image.tobytes()
    except (OSError, ValueError):
        return None
    for uri in images:
        m = _DATA_URI.fullmatch(uri)
        if m is None:
            continue
        try:
            with Image.open(io.BytesIO(base64.b64decode(m.group(2)))) as img:
                if img.size == image.size and img.mode == image.mode and img.tobytes() == pixels:
                    return uri
        except (OSError, ValueError):
            continue
    return None


def _no_doctype(text: str) -> bytes:
    """The COLLADA text as bytes without a document type declaration (no entity a parser
    could expand)."""
    from lxml import etree

    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    root = etree.fromstring(text.encode("utf-8"), parser)
    for entity in [e for e in root.iter() if isinstance(e, etree._Entity)]:
        parent = entity.getparent()
        if parent is not None:
            parent.remove(entity)
    return bytes(etree.tostring(root))
