"""The sweep's table: its columns, CSV cells that round-trip exactly, the rows of a
(possibly torn) ``runs.csv`` kept for a resume, atomic rewrites, and ``runs.parquet``.

One row per (sample, controller): ``sample``, ``controller``, each varied key's value,
the :data:`METRICS`, the :data:`ACTUATOR` columns (``peak_tau_cmd``, ``peak_tau`` [N m]
and ``saturation``, the largest fraction of the time one actuator spent at its effort
limit) and ``saturated`` (that actuator's name), ``t_end``, ``status`` (``ok``,
``diverged`` or ``error``), ``message`` (why a run did not finish; for a finished one what
it sat at, as its status line says it after ``ok``: ``saturated 83 %, at its traction
bound 100 %``, empty when nothing) and ``wall_s``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import MmctrlError, ParameterError
from ...outputs import atomic_path, read_regular
from ...sim.metrics import SCORED

__all__ = [
    "ACTUATOR",
    "INVALID_DRAW",
    "NUMERIC",
    "LEAD",
    "METRICS",
    "STATUSES",
    "TAIL",
    "SweepError",
    "append_row",
    "cell",
    "is_invalid_draw",
    "columns_of",
    "parse_cell",
    "pyarrow_module",
    "read_cells",
    "typed_row",
    "write_cells",
    "write_parquet",
]

#: the numeric metrics of a run, one column each (lower is better for all of them): the
#: scored metrics of :mod:`mmctrl.sim.metrics`, the alternative SSE readings included
METRICS: tuple[str, ...] = SCORED
#: the actuator columns of a run (``saturation``: the largest fraction over its actuators,
#: :func:`mmctrl.sim.metrics.saturation_peak`; the actuator is the ``saturated`` column)
ACTUATOR: tuple[str, ...] = ("peak_tau_cmd", "peak_tau", "saturation")
#: the columns holding a number (or nothing)
NUMERIC: tuple[str, ...] = (*METRICS, *ACTUATOR, "t_end", "wall_s")
#: the columns before the varied keys, and after them
LEAD: tuple[str, ...] = ("sample", "controller")
TAIL: tuple[str, ...] = (
    *METRICS,
    *ACTUATOR,
    "saturated",
    "t_end",
    "status",
    "message",
    "wall_s",
)
#: the statuses a row may have
STATUSES: tuple[str, ...] = ("ok", "diverged", "tipped", "error")
#: how the message of an ``error`` row whose drawn values the scenario refused begins
INVALID_DRAW = "invalid draw: "


def is_invalid_draw(row: Mapping[str, Any]) -> bool:
    """Whether ``row`` (typed or text cells) is a run refused for an invalid drawn value."""
    return row.get("status") == "error" and str(row.get("message") or "").startswith(INVALID_DRAW)


class SweepError(MmctrlError, ValueError):
    """A sweep cannot start or go on (a folder holding another sweep, a lost engine)."""


def cell(value: Any) -> str:
    """A CSV cell: floats as repr (exact round trip), lists as JSON, None empty.

    ``value``: a typed value of a row.
    """
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(value)
    return str(value)


def parse_cell(text: str) -> Any:
    """The value of a CSV ``text`` cell written by :func:`cell` (None for an empty one)."""
    if text == "":
        return None
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    if text in ("true", "false"):
        return text == "true"
    if text[:1] in "[{":
        with contextlib.suppress(ValueError):
            return json.loads(text)
    return text


def typed_row(cells: Mapping[str, str], keys: Sequence[str]) -> dict[str, Any]:
    """A row of text ``cells`` with typed values; ``keys`` are the varied keys' columns."""
    row: dict[str, Any] = {"sample": int(cells["sample"]), "controller": cells["controller"]}
    for key in keys:
        row[key] = parse_cell(cells[key])
    for name in NUMERIC:
        row[name] = float(cells[name]) if cells[name] else None
    row["saturated"] = cells["saturated"]
    row["status"] = cells["status"]
    row["message"] = cells["message"]
    return row


def pyarrow_module() -> Any:
    """The ``pyarrow`` module, or a ParameterError saying how to install it."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise ParameterError(
            "writing runs.parquet needs pyarrow: pip install 'mmctrl[parquet]' (or pyarrow)"
        ) from None
    return pyarrow


def write_parquet(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], path: Path) -> Path:
    """The typed rows (:attr:`SweepResult.rows`) as a Parquet file, columns in ``columns`` order.

    Numbers stay numbers (``sample`` int64, metrics float64, missing values null); a varied
    column whose values mix types (``choice(1, 'a')``) is stored as strings.

    ``path``: the file written (and returned).
    """
    pa = pyarrow_module()
    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        try:
            arrays[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[name] = pa.array([None if v is None else str(v) for v in values], pa.string())
    table = pa.table(arrays)
    with atomic_path(path) as tmp:
        pa.parquet.write_table(table, tmp)
    return path


def columns_of(keys: Sequence[str]) -> list[str]:
    """The table's columns for the varied ``keys``: :data:`LEAD`, ``keys``, :data:`TAIL`."""
    return [*LEAD, *keys, *TAIL]


def read_cells(path: Path, columns: Sequence[str]) -> tuple[list[dict[str, str]], int]:
    """The complete, well-formed rows of a runs file (first of each pair) and how many
    lines were dropped (a torn last line, malformed or duplicate rows).

    ``path``: the file; ``columns``: the sweep's (its header must be these).
    """
    raw = read_regular(path, follow=False)  # a FIFO or a link: refused, never waited on
    text = "" if raw is None else raw.decode("utf-8")
    if not text:
        return [], 0
    dropped = 0
    if not text.endswith("\n"):  # a torn last line: the writer died mid-row
        text = text[: text.rfind("\n") + 1]
        dropped += 1
    lines = text.splitlines()
    if not lines:
        return [], dropped
    header = next(csv.reader([lines[0]]))
    if header != list(columns):
        raise SweepError(
            f"{path}: its columns ({', '.join(header)}) are not this sweep's; "
            "use --overwrite to start over"
        )
    rows: list[dict[str, str]] = []
    seen: set[tuple[int, str]] = set()
    for line in lines[1:]:
        fields = next(csv.reader([line]), [])
        if len(fields) != len(columns):
            dropped += 1
            continue
        cells = dict(zip(columns, fields))
        try:
            pair = (int(cells["sample"]), cells["controller"])
            for name in NUMERIC:
                if cells[name]:
                    float(cells[name])
        except ValueError:
            dropped += 1
            continue
        if pair in seen or cells["status"] not in STATUSES:
            dropped += 1
            continue
        seen.add(pair)
        rows.append(cells)
    return rows, dropped


def write_cells(path: Path, columns: Sequence[str], rows: Sequence[Mapping[str, str]]) -> None:
    """Write a whole table atomically (a temporary file, then a rename).

    ``path``: the file; ``columns``: its header; ``rows``: text cells by column.
    """
    with atomic_path(path) as tmp, tmp.open("w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        for cells in rows:
            writer.writerow([cells[c] for c in columns])


def append_row(f: Any, columns: Sequence[str], row: Mapping[str, Any]) -> dict[str, str]:
    """Append ``row`` (typed values) to the open text file ``f`` as one CSV line of
    ``columns`` and flush it; returns the row's cells (text)."""
    cells = {c: cell(row.get(c)) for c in columns}
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([cells[c] for c in columns])
    f.write(buffer.getvalue())
    f.flush()
    return cells
