"""Declared layouts of the kernels' flat buffers, and the reference row.

A kernel works on two flat arrays: ``ip`` (int64) starts with a *header* of named slots
(sizes, options, and the offsets of the segments) followed by integer segments, and ``w``
(float64) holds float segments (gains, constant matrices, states, scratch). A layout is
declared once as the tuple of its slot names (:data:`mmctrl.kernels.sparse.SPARSE` first,
so the shared sparse kernels read every layout); the kernel module binds the names to
``range(len(names))`` and :class:`Layout` fills the segments at the offsets it chooses,
so no offset is written by hand. Python reads the segments back through
:func:`view`. What lies *inside* a segment (the output vector's named signals, a
controller's states) is declared as :class:`Segments`, a list of named segments whose
sizes are expressions in the dimensions (``n``, ``n_arm``, ``hidden``...): it yields every
offset (set into header slots with :meth:`Layout.offsets`), the slices of the Python
views and the slots of the logged signals.

The reference row (:meth:`mmctrl.signals.reference.Reference.table`) is declared here too:
:data:`BASE_COLUMNS` base columns, then ``q_d``, ``dq_d``, ``ddq_d`` of the arm joints.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

__all__ = [
    "BASE_COLUMNS",
    "BASE_WIDTH",
    "Layout",
    "Segment",
    "Segments",
    "arm_columns",
    "reference_width",
    "view",
]

#: the base columns of a reference row: pose, then velocity and acceleration commands
BASE_COLUMNS = ("x", "y", "th", "v", "omega", "v_dot", "omega_dot")
BASE_WIDTH = len(BASE_COLUMNS)


def reference_width(n_arm: int) -> int:
    """Entries of a reference row: the base columns and 3 per arm joint (``n_arm`` joints)."""
    return BASE_WIDTH + 3 * n_arm


def arm_columns(n_arm: int) -> tuple[slice, slice, slice]:
    """The slices of ``q_d``, ``dq_d`` and ``ddq_d`` in a reference row, for ``n_arm`` joints."""
    b = BASE_WIDTH
    return slice(b, b + n_arm), slice(b + n_arm, b + 2 * n_arm), slice(b + 2 * n_arm, None)


class Segment(NamedTuple):
    """One named segment of a flat buffer: ``size`` is an int or an expression in the
    dimensions (``"n"``, ``"n_arm"``, ``"n * hidden"``); ``scalar``: a single number (a
    logged scalar rather than an array, whatever its size)."""

    name: str
    size: int | str
    scalar: bool = False


class Segments:
    """A declared list of named segments laid end to end: every offset, size and view.

    ``segments``: :class:`Segment` or ``(name, size)`` tuples, in buffer order. The sizes
    are evaluated on the dimensions given to :meth:`slices` (a mapping such as ``{"n": 5,
    "n_arm": 3}``); a size expression may use only those names and integer arithmetic.
    """

    def __init__(self, *segments: Segment | tuple[str, int | str]) -> None:
        self.segments = tuple(Segment(*s) for s in segments)
        self.names = tuple(s.name for s in self.segments)
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"duplicate segment names in {self.names}")

    def __add__(self, other: Segments) -> Segments:
        return Segments(*self.segments, *other.segments)

    def sizes(self, dims: Mapping[str, int]) -> dict[str, int]:
        """Every segment's size on the dimensions ``dims``."""
        return {s.name: _size(s.size, dims) for s in self.segments}

    def size(self, dims: Mapping[str, int]) -> int:
        """The entries of all the segments together on the dimensions ``dims``."""
        return sum(self.sizes(dims).values())

    def slices(self, dims: Mapping[str, int], start: int = 0) -> dict[str, slice]:
        """Every segment's slice, the first at ``start``, on the dimensions ``dims``."""
        out: dict[str, slice] = {}
        at = start
        for name, size in self.sizes(dims).items():
            out[name] = slice(at, at + size)
            at += size
        return out

    def offsets(self, dims: Mapping[str, int], start: int = 0) -> dict[str, int]:
        """Every segment's offset (the first at ``start``) on the dimensions ``dims``."""
        return {name: sl.start for name, sl in self.slices(dims, start).items()}

    def signals(self, dims: Mapping[str, int], start: int = 0) -> dict[str, tuple[int, int, bool]]:
        """``name -> (start, stop, scalar)`` of every segment (the logged signals' slots)."""
        scalar = {s.name: s.scalar for s in self.segments}
        return {n: (sl.start, sl.stop, scalar[n]) for n, sl in self.slices(dims, start).items()}


def _size(size: int | str, dims: Mapping[str, int]) -> int:
    if isinstance(size, int):
        return size
    value = eval(size, {"__builtins__": {}}, dict(dims))  # a declared expression, not input
    if not isinstance(value, int) or value < 0:
        raise ValueError(f"segment size {size!r} on {dict(dims)} is {value!r}")
    return value


class Layout:
    """Builds ``ip`` and ``w`` of one kernel object from its declared header.

    ``header``: the slot names (their positions are the slot numbers the kernel module
    binds). ``set(slot, value)`` sets a header entry; ``ints(slot, values)`` appends an
    integer segment to ``ip`` and stores its offset in ``ip[slot]``; ``floats(slot,
    values_or_size)`` reserves a float segment of ``w`` (zeros, or the given values) and
    stores its offset in ``ip[slot]``. :meth:`build` returns ``(ip, w)``.
    """

    def __init__(self, header: Sequence[str]) -> None:
        self.names = tuple(header)
        self.header = np.zeros(len(self.names), dtype=np.int64)
        self._ints: list[int] = []
        self._floats: list[np.ndarray] = []
        self._size = 0

    def set(self, slot: int, value: int) -> None:
        self.header[slot] = int(value)

    def segments(
        self, slot: int, segments: Segments, dims: Mapping[str, int], slots: Mapping[str, int]
    ) -> dict[str, slice]:
        """Reserve the float segment ``slot`` for the declared ``segments`` (zeros) and set
        header entry ``slots[name]`` to each one's offset within it; the slices, for views."""
        self.floats(slot, segments.size(dims))
        self.offsets(slots, segments.offsets(dims))
        return segments.slices(dims)

    def offsets(self, slots: Mapping[str, int], offsets: Mapping[str, int]) -> None:
        """Set header entry ``slots[name]`` to ``offsets[name]`` for every name of ``slots``
        (the offsets of :meth:`Segments.offsets`)."""
        for name, slot in slots.items():
            self.header[slot] = int(offsets[name])

    def ints(self, slot: int, values: Sequence[int] | np.ndarray) -> None:
        self.header[slot] = len(self.names) + len(self._ints)
        self._ints.extend(int(v) for v in values)

    def floats(self, slot: int, values: int | Sequence[float] | np.ndarray) -> None:
        data = np.zeros(values) if isinstance(values, int) else np.asarray(values, dtype=float)
        self.header[slot] = self._size
        self._floats.append(data.ravel())
        self._size += data.size

    def build(self) -> tuple[np.ndarray, np.ndarray]:
        ip = np.concatenate([self.header, np.array(self._ints, dtype=np.int64)])
        w = np.concatenate([np.zeros(0), *self._floats])
        return ip, w


def view(ip: np.ndarray, w: np.ndarray, slot: int, start: int, size: int) -> np.ndarray:
    """A view of ``size`` entries of ``w`` at ``start`` within the float segment ``slot``.

    ``ip``: the int64 array whose header entry ``ip[slot]`` is the segment's offset in ``w``.
    """
    o = int(ip[slot]) + start
    return w[o : o + size]
