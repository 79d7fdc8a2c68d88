"""Declared layouts of the kernels' flat buffers, and the reference row.

A kernel works on two flat arrays: ``ip`` (int64) starts with a *header* of named slots
(sizes, options, and the offsets of the segments) followed by integer segments, and ``w``
(float64) holds float segments (gains, constant matrices, states, scratch). A layout is
declared once as the tuple of its slot names (:data:`mmctrl.kernels.sparse.SPARSE` first,
so the shared sparse kernels read every layout); the kernel module binds the names to
``range(len(names))`` and :class:`Layout` fills the segments at the offsets it chooses,
so no offset is written by hand. Python reads the segments back through
:func:`view`.

The reference row (:meth:`mmctrl.reference.Reference.table`) is declared here too:
:data:`BASE_COLUMNS` base columns, then ``q_d``, ``dq_d``, ``ddq_d`` of the arm joints.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "BASE_COLUMNS",
    "BASE_WIDTH",
    "Layout",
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
