"""Simulation logs: preallocated arrays, saved as ``.npz`` and as a tidy CSV.

Every array has one row per control tick ``t_k = k dt``, ``k = 0..N`` (the last row is
the final state; its ``tau`` is what the controller would apply next, not applied).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MmctrlError
from .outputs import atomic_path

__all__ = ["SimulationLog", "thinning_note"]


def thinning_note(log: SimulationLog, every: int) -> str:
    """What a CSV thinned to every ``every``-th tick holds, in words (its first line)."""
    dt = log.meta.get("dt")
    if dt is None and len(log.t) > 1:
        dt = float(log.t[1] - log.t[0])
    if not dt:
        return f"one row every {every} control ticks; the full log (.npz) has every tick"
    return (
        f"one row every {every} control ticks: {1.0 / (every * float(dt)):g} Hz "
        f"(dt = {float(dt):g} s); the full log (.npz) has every tick"
    )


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
        the names above, ``dt``, ``status`` and ``message``.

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
        )

    # ------------------------------------------------------------------- I/O
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the log as a compressed ``.npz`` (atomically: a temporary file, then a rename)."""
        path = Path(path)
        arrays = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("signals", "meta")
        }
        arrays.update({f"signal__{k}": v for k, v in self.signals.items()})
        with atomic_path(path) as tmp, tmp.open("wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(self.meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SimulationLog:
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
                    if f.name not in ("signals", "meta")
                }
        except (OSError, KeyError, ValueError) as exc:
            raise MmctrlError(f"{path}: not an mmctrl simulation log ({exc})") from None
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
        table = np.column_stack([cols[n] for n in names])[::every]
        with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
            if every > 1:
                fh.write(f"# {thinning_note(self, every)}\n")
            writer = csv.writer(fh)
            writer.writerow(names)
            writer.writerows(table.tolist())
        return path
