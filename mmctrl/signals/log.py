"""Simulation logs: preallocated arrays, saved as ``.npz`` (stored members) and as a tidy CSV.

Every array has one row per control tick ``t_k = k dt``, ``k = 0..N`` (the last row is
the final state; its ``tau`` is what the controller would apply next, not applied).

A log read back may come from anyone (``mmctrl replay`` of a file sent by mail), so
:meth:`SimulationLog.load` checks the archive's directory before anything is decompressed:
at most :data:`MAX_LOG_MEMBERS` members, each named like a log array (``t.npy``,
``signal__s.npy``), stored or deflated, at most :data:`MAX_LOG_BYTES` unpacked in all
(``meta`` at most :data:`MAX_META_BYTES`); each array's header must declare a plain numeric
type (text for ``meta``) whose size fits the member. Nothing is unpickled.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MmctrlError
from ..outputs import atomic_path

__all__ = ["MAX_LOG_BYTES", "MAX_LOG_MEMBERS", "MAX_META_BYTES", "SimulationLog", "thinning_note"]


def thinning_note(log: SimulationLog, every: int) -> str:
    """What a CSV thinned to every ``every``-th tick holds, in words (its first line).

    ``log``: the log written (its ``dt`` gives the rate).
    """
    dt = log.meta.get("dt")
    if dt is None and len(log.t) > 1:
        dt = float(log.t[1] - log.t[0])
    if not dt:
        return f"one row every {every} control ticks; the full log (.npz) has every tick"
    return (
        f"one row every {every} control ticks: {1.0 / (every * float(dt)):g} Hz "
        f"(dt = {float(dt):g} s); the full log (.npz) has every tick"
    )


#: [B] the most a log may unpack to (``mmctrl replay --max-log-mb`` raises it).
MAX_LOG_BYTES = 1 << 30
#: the most arrays a log may hold.
MAX_LOG_MEMBERS = 256
#: [B] the most its JSON metadata may unpack to.
MAX_META_BYTES = 4 << 20
_MEMBER = re.compile(r"(?!.*\.\.)[A-Za-z0-9_.\-]{1,120}\.npy")
_ARRAYS = ("t", "coords", "eta", "tau", "ref_pose", "ref_velocity", "q_d", "dq_d")


def _refuse(path: Any, problem: str) -> MmctrlError:
    return MmctrlError(f"{path}: not a usable mmctrl simulation log: {problem}")


def _check_archive(path: str | os.PathLike[str], max_bytes: float) -> None:
    """Check a log's zip directory and array headers against the limits, unpacking nothing
    but the headers."""
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise _refuse(path, f"not an .npz archive ({exc})") from None
    with archive:
        infos = archive.infolist()
        if len(infos) > MAX_LOG_MEMBERS:
            raise _refuse(path, f"{len(infos)} members (at most {MAX_LOG_MEMBERS})")
        names = [info.filename for info in infos]
        if len(set(names)) != len(names):
            raise _refuse(path, "a member name appears twice")
        total = 0
        for info in infos:
            name = info.filename
            if not _MEMBER.fullmatch(name):
                raise _refuse(path, f"unexpected member {name[:80]!r}")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise _refuse(path, f"{name}: unsupported compression")
            total += info.file_size
            if name == "meta.npy" and info.file_size > MAX_META_BYTES:
                raise _refuse(
                    path, f"meta unpacks to {info.file_size} B (at most {MAX_META_BYTES})"
                )
            if total > max_bytes:
                raise _refuse(
                    path,
                    f"unpacks to more than {max_bytes / 2**20:g} MB ({name} alone declares "
                    f"{info.file_size / 2**20:.0f} MB); if you trust the file, raise the limit "
                    "with --max-log-mb",
                )
        for info in infos:
            _check_header(path, archive, info)


def _check_header(path: Any, archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    fmt = np.lib.format
    try:
        with archive.open(info) as fh:
            version = fmt.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = fmt.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = fmt.read_array_header_2_0(fh)
            else:
                raise ValueError(f"unsupported .npy version {version}")
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise _refuse(path, f"{info.filename}: bad array header ({exc})") from None
    kinds = "U" if info.filename == "meta.npy" else "fiub"
    if dtype.hasobject or dtype.fields is not None or dtype.kind not in kinds:
        raise _refuse(path, f"{info.filename}: unexpected array type {dtype.str}")
    if math.prod(shape) * dtype.itemsize > info.file_size:
        raise _refuse(path, f"{info.filename}: shape {shape} does not fit the member")


@dataclasses.dataclass
class SimulationLog:
    """The record of one closed-loop run: one row per control tick ``t_k = k dt``.

    Shapes use N control periods, ``nv`` coordinates, ``n`` reduced velocities and ``n_arm``
    arm joints; the orders and names are in ``meta``.

    Fields
    ------
    t:
        ``(N+1,)`` tick times [s].
    coords:
        ``(N+1, nv)`` x, y [m], theta [rad] of P0, then every joint coordinate [rad or m]
        (``meta["coordinate_names"]``).
    eta:
        ``(N+1, n)`` reduced velocity ``(v [m/s], omega [rad/s], arm joint rates [rad/s])``
        (``meta["eta_names"]``).
    tau:
        ``(N+1, n)`` input applied over ``[t_k, t_k+1)``: wheel torques (right, left) then
        arm torques [N m] (``meta["tau_names"]``); the last row is not applied.
    ref_pose, ref_velocity:
        ``(N+1, 3)`` reference cart pose ``(x_r, y_r, theta_r)`` and ``(N+1, 2)`` its
        ``(v_r, omega_r)``.
    q_d, dq_d:
        ``(N+1, n_arm)`` desired arm joint positions [rad] and velocities [rad/s], eta order.
    signals:
        what the controller reports per tick, name -> ``(N+1, ...)`` array (``e_s``,
        ``lyapunov``, sliding surface, adaptive states ...).
    meta:
        JSON-ready facts of the run: scenario, controller and its parameters, robot,
        the names above, ``dt``, ``status`` and ``message`` (with actuators in the loop
        also ``effort_limits``, one per tau entry, ``None``: unlimited).
    tau_cmd:
        ``(N+1, n)`` the controller's command when actuators (docs/model.md section 8.1)
        stood between it and the plant (``tau`` is then the applied torque); ``None``
        otherwise: the command is ``tau`` itself (:attr:`commanded`).

    :meth:`save` / :meth:`load` keep everything (``.npz``); :meth:`to_csv` writes the flat
    :meth:`columns`, optionally thinned.
    """

    t: np.ndarray  # (N+1,) [s]
    coords: np.ndarray  # (N+1, nv) pose of P0 then joint coordinates
    eta: np.ndarray  # (N+1, n) reduced velocity
    tau: np.ndarray  # (N+1, n) input applied over [t_k, t_k+1)
    ref_pose: np.ndarray  # (N+1, 3) reference cart pose
    ref_velocity: np.ndarray  # (N+1, 2) reference cart (v_r, omega_r)
    q_d: np.ndarray  # (N+1, n_arm) desired arm positions
    dq_d: np.ndarray  # (N+1, n_arm) desired arm velocities
    signals: dict[str, np.ndarray]  # controller-reported signals, (N+1, ...) each
    meta: dict[str, Any]  # robot, names, dt, controller, status, message
    tau_cmd: np.ndarray | None = None  # (N+1, n) commanded torque; None: equal to tau

    @property
    def commanded(self) -> np.ndarray:
        """The controller's torque command per tick: :attr:`tau_cmd`, else :attr:`tau`."""
        return self.tau if self.tau_cmd is None else self.tau_cmd

    @property
    def status(self) -> str:
        return str(self.meta.get("status", "ok"))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def truncated(self, length: int) -> SimulationLog:
        """The first ``length`` rows (used to keep what a diverged run logged)."""
        return SimulationLog(
            t=self.t[:length],
            coords=self.coords[:length],
            eta=self.eta[:length],
            tau=self.tau[:length],
            ref_pose=self.ref_pose[:length],
            ref_velocity=self.ref_velocity[:length],
            q_d=self.q_d[:length],
            dq_d=self.dq_d[:length],
            signals={k: v[:length] for k, v in self.signals.items()},
            meta=dict(self.meta),
            tau_cmd=None if self.tau_cmd is None else self.tau_cmd[:length],
        )

    # ------------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike[str], *, compress: bool = False) -> Path:
        """Write the log as an ``.npz`` (atomically: a temporary file, then a rename).

        The members are stored, not deflated, unless ``compress``: a log's float series
        hardly compress (a Case B log: 3.2 MB stored, 2.1 MB deflated) while deflating them
        costs about 0.15 s of CPU a log, most of what ``mmctrl compare`` spends writing.
        Either file reads back the same (:meth:`load`).
        """
        path = Path(path)
        arrays = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("signals", "meta", "tau_cmd")
        }
        if self.tau_cmd is not None:
            arrays["tau_cmd"] = self.tau_cmd
        arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
        with atomic_path(path) as tmp, tmp.open("wb") as fh:
            write = np.savez_compressed if compress else np.savez
            write(fh, meta=np.array(json.dumps(self.meta)), **arrays)
        return path

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, max_bytes: float = MAX_LOG_BYTES
    ) -> SimulationLog:
        """Read a log written by :meth:`save`, checked against the limits of the module
        docstring before anything is unpacked (``max_bytes``: the unpacked size limit)."""
        if not (math.isfinite(max_bytes) and max_bytes > 0):
            raise MmctrlError(f"the log size limit must be a number > 0, got {max_bytes:g} B")
        if Path(path).is_dir():
            raise MmctrlError(f"{path}: is a folder, not a simulation log (.npz)")
        _check_archive(path, max_bytes)
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                signals = {
                    k.removeprefix("signal__"): data[k]
                    for k in data.files
                    if k.startswith("signal__")
                }
                fields = {
                    f.name: data[f.name]
                    for f in dataclasses.fields(cls)
                    if f.name not in ("signals", "meta", "tau_cmd")
                }
                if "tau_cmd" in data.files:
                    fields["tau_cmd"] = data["tau_cmd"]
        except (OSError, KeyError, ValueError, RecursionError, zipfile.BadZipFile) as exc:
            reason = " ".join(str(exc).split())[:200]
            raise MmctrlError(f"{path}: not an mmctrl simulation log ({reason})") from None
        _check_shapes(path, meta, fields, signals)
        return cls(signals=signals, meta=meta, **fields)

    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns (one per scalar series), for the CSV and data frames."""
        meta = self.meta
        cols: dict[str, np.ndarray] = {"t": self.t}
        for i, name in enumerate(meta.get("coordinate_names", range(self.coords.shape[1]))):
            cols[f"q.{name}"] = self.coords[:, i]
        for i, name in enumerate(meta.get("eta_names", range(self.eta.shape[1]))):
            cols[f"eta.{name}"] = self.eta[:, i]
        for i, name in enumerate(meta.get("tau_names", range(self.tau.shape[1]))):
            cols[f"tau.{name}"] = self.tau[:, i]
            if self.tau_cmd is not None:
                cols[f"tau_cmd.{name}"] = self.tau_cmd[:, i]
        for i, name in enumerate(("x", "y", "theta")):
            cols[f"ref.{name}"] = self.ref_pose[:, i]
        cols["ref.v"] = self.ref_velocity[:, 0]
        cols["ref.omega"] = self.ref_velocity[:, 1]
        arm_names = meta.get("eta_names", [])[2:]
        for i in range(self.q_d.shape[1]):
            name = arm_names[i] if i < len(arm_names) else str(i)
            cols[f"ref.q.{name}"] = self.q_d[:, i]
            cols[f"ref.dq.{name}"] = self.dq_d[:, i]
        for key, value in self.signals.items():
            flat = value.reshape(value.shape[0], -1)
            if flat.shape[1] == 1:
                cols[f"signal.{key}"] = flat[:, 0]
            else:
                for i in range(flat.shape[1]):
                    cols[f"signal.{key}.{i}"] = flat[:, i]
        return cols

    def to_csv(self, path: str | os.PathLike[str], every: int = 1) -> Path:
        """Tidy CSV: one row per logged tick (every ``every``-th), one column per series.

        A thinned file (``every > 1``) begins with one comment line that says so
        (:func:`thinning_note`, e.g. ``# one row every 10 control ticks: 100 Hz (dt = 0.001
        s) ...``); read it with ``pandas.read_csv(path, comment="#")`` or ``numpy.loadtxt``.
        """
        path = Path(path)
        cols = self.columns()
        names = list(cols)
        every = max(1, int(every))
        table = np.column_stack([cols[n][::every] for n in names])  # the rows kept only
        with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
            if every > 1:
                fh.write(f"# {thinning_note(self, every)}\n")
            csv.writer(fh).writerow(names)  # a name may need quoting
            # the rows as csv.writer writes floats (repr: the shortest text that reads back
            # the same float; no quoting), without its per-field calls: 40% less CPU
            fh.writelines(",".join(map(repr, row)) + "\r\n" for row in table.tolist())
        return path


def _check_shapes(
    path: Any, meta: Any, fields: dict[str, np.ndarray], signals: dict[str, np.ndarray]
) -> None:
    """One row per tick in every array, the widths a log has, finite non-decreasing times."""
    if not isinstance(meta, dict):
        raise _refuse(path, "meta is not a JSON object")
    t = fields["t"]
    if t.ndim != 1 or t.size == 0:
        raise _refuse(path, f"t has shape {t.shape}, expected (N,) with N >= 1")
    n = t.size
    widths = {"ref_pose": 3, "ref_velocity": 2}
    for name in _ARRAYS[1:]:
        a = fields[name]
        if a.ndim != 2 or a.shape[0] != n or a.shape[1] != widths.get(name, a.shape[1]):
            raise _refuse(path, f"{name} has shape {a.shape}, expected ({n}, ...)")
    if "tau_cmd" in fields and fields["tau_cmd"].shape != fields["tau"].shape:
        raise _refuse(path, "tau_cmd and tau differ in shape")
    for first, second in (("eta", "tau"), ("q_d", "dq_d")):
        if fields[first].shape != fields[second].shape:
            raise _refuse(path, f"{first} and {second} differ in shape")
    for key, value in signals.items():
        if value.ndim == 0 or value.shape[0] != n:
            raise _refuse(path, f"signal {key!r} has {value.shape[:1]} rows, expected {n}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise _refuse(path, "t must be finite and non-decreasing")
