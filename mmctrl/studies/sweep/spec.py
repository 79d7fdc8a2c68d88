"""A sweep folder's spec and its resume: ``sweep.json`` (what identifies a sweep, and the
record of its duration, dt and overrides), the checks that let the same sweep resume or
grow (more samples, more controllers) and refuse another one, the rows kept from an
interrupted run, and the folder's lock.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from ...outputs import atomic_write_text, folder_lock, json_text, read_regular
from ..scenario import Scenario
from .distributions import Distribution
from .plan import SPEC_VERSION
from .table import SweepError, columns_of, read_cells, typed_row, write_cells

__all__ = [
    "SPEC_IDENTITY",
    "locked",
    "make_spec",
    "prepare_out",
    "read_spec",
    "read_table",
    "spec_differences",
    "table_differences",
    "table_hash",
]


def table_hash(table: Mapping[str, Any]) -> str:
    """The SHA-256 of a scenario ``table`` (its JSON with sorted keys): the sweep's identity."""
    text = json.dumps(table, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def make_spec(
    scenario: Scenario,
    vary: Mapping[str, Distribution],
    samples: int,
    seed: int,
    controllers: Sequence[str],
) -> dict[str, Any]:
    """The spec of a sweep (written to ``sweep.json``): the ``scenario`` (name, source, its
    table and the table's hash), ``vary``, ``samples``, ``seed``, ``controllers``, the
    table's columns and, for the record, duration, dt and overrides."""
    return {
        "version": SPEC_VERSION,
        "scenario": scenario.name,
        "scenario_source": scenario.source,
        "scenario_sha256": table_hash(scenario.table),
        # the values themselves, so a resume refused for them names the keys that differ
        "scenario_table": json.loads(json.dumps(scenario.table, default=str)),
        "vary": {key: str(dist) for key, dist in vary.items()},
        "samples": samples,
        "seed": seed,
        "controllers": list(controllers),
        "columns": columns_of(list(vary)),
        "duration": scenario.duration,
        "dt": scenario.dt,
        "overrides": scenario.override_dict(),
    }


SPEC_IDENTITY = ("version", "scenario", "scenario_sha256", "vary", "seed")


def read_spec(path: Path) -> dict[str, Any] | None:
    """The spec in ``path`` (a ``sweep.json``), or None if there is none."""
    raw = read_regular(path, follow=False)  # a FIFO or a link: refused, never waited on
    if raw is None:
        return None
    try:
        data = json.loads(raw.decode("utf-8"))
    except ValueError as exc:
        raise SweepError(f"{path}: unreadable sweep spec ({exc}); use --overwrite") from None
    if not isinstance(data, dict):
        raise SweepError(f"{path}: not a sweep spec; use --overwrite")
    return data


def spec_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """What keeps ``new`` from resuming ``old``: a different identity, fewer samples or
    controllers (a resume may add samples and controllers, never drop rows)."""
    out: list[str] = []
    old_n, new_n = old.get("samples"), new.get("samples")
    if not (isinstance(old_n, int) and isinstance(new_n, int) and new_n >= old_n):
        out.append(f"samples {json.dumps(old_n)} > {json.dumps(new_n)}: ask for {old_n} or more")
    old_c, new_c = old.get("controllers"), new.get("controllers")
    dropped = (
        [c for c in old_c or [] if c not in (new_c or [])] if isinstance(old_c, list) else None
    )
    if dropped is None or dropped:
        out.append(
            f"controllers {json.dumps(old_c)} not all in {json.dumps(new_c)}: "
            "a resume may add controllers, not drop them"
        )
    for key in SPEC_IDENTITY:
        a, b = old.get(key), new.get(key)
        if key == "vary" and isinstance(a, dict) and isinstance(b, dict):
            if list(a.items()) != list(b.items()):
                out.append(f"vary {json.dumps(a)} != {json.dumps(b)}")
        elif key == "scenario_sha256":
            if a != b:
                keys = table_differences(old.get("scenario_table"), new.get("scenario_table"))
                out.append(
                    f"the scenario's values differ at {', '.join(keys)}"
                    if keys
                    else "the scenario's values differ (this sweep.json does not record them)"
                )
        elif a != b:
            out.append(f"{key} {json.dumps(a)} != {json.dumps(b)}")
    return out


def prepare_out(
    out: Path, spec: Mapping[str, Any], overwrite: bool, retry_errors: bool = False
) -> tuple[list[dict[str, str]], int]:
    """Check or write ``sweep.json``; the rows already done (a resume) and lines dropped.
    With ``retry_errors`` the rows with status ``error`` are dropped, so they run again.

    ``out``: the folder; ``spec``: this sweep's (:func:`make_spec`); ``overwrite``: discard
    whatever sweep ``out`` holds.
    """
    out.mkdir(parents=True, exist_ok=True)
    spec_path, runs = out / "sweep.json", out / "runs.csv"
    columns = spec["columns"]
    old = read_spec(spec_path)
    if overwrite:  # the previous sweep's figures and reports go when the new ones are written
        runs.unlink(missing_ok=True)
        old = None
    elif old is None and runs.exists():
        raise SweepError(f"{runs} exists without a sweep.json; use --overwrite to start over")
    elif old is not None:
        diff = spec_differences(old, spec)
        if diff:
            raise SweepError(
                f"{out} holds a different sweep ({'; '.join(diff)}); resume it with the same "
                "arguments (more samples or controllers extend it), or use --overwrite or "
                "another --out"
            )
    atomic_write_text(spec_path, json_text(spec))
    if not runs.exists():
        write_cells(runs, columns, [])
        return [], 0
    rows, dropped = read_cells(runs, columns)
    samples, names = int(spec["samples"]), set(spec["controllers"])
    kept = [
        r
        for r in rows
        if int(r["sample"]) < samples
        and r["controller"] in names
        and not (retry_errors and r["status"] == "error")
    ]
    write_cells(runs, columns, kept)  # a clean file to append to
    return kept, dropped


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict) and value:
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(value, list) and value and all(isinstance(v, (dict, list)) for v in value):
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}.{i}" if prefix else str(i), out)
    else:
        out[prefix] = value


def table_differences(old: Any, new: Any) -> list[str]:
    """The dotted keys whose values differ between two scenario tables (``old`` and ``new``,
    as recorded in ``sweep.json``), in order; ``[]`` if either table is missing."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return []
    a: dict[str, Any] = {}
    b: dict[str, Any] = {}
    _flatten(old, "", a)
    _flatten(new, "", b)
    return [k for k in dict.fromkeys([*a, *b]) if a.get(k, ...) != b.get(k, ...)]


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``out/.lock`` (:func:`mmctrl.outputs.folder_lock`: an advisory lock the OS
    drops if the process dies, the lock file opened without following a link)."""
    with folder_lock(out):
        yield


def read_table(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a sweep folder's ``runs.csv`` with typed values.

    ``out``: the sweep folder.
    """
    out = Path(out)
    spec = read_spec(out / "sweep.json")
    if spec is None:
        raise SweepError(f"{out}: no sweep.json: not a sweep folder")
    keys = list(spec["vary"])
    rows, _ = read_cells(out / "runs.csv", columns_of(keys))
    return [typed_row(cells, keys) for cells in rows]
