"""Figures of runs (matplotlib, PNG). Imported only when plotting.

The paper's Fig. 3 (Case A) is ``xy``, ``sse`` and ``effort``; its Fig. 4 (Case B) is
``xy``, ``performance``, ``errors``, ``velocities``, ``torques`` and ``sliding`` (drawn only
when a controller reports a sliding surface).
``arm_errors`` and ``arm_torques`` show every arm joint (one column per arm); a robot
without arms has neither (the function returns ``None`` and writes nothing).
``ee_<name>`` (:func:`figure_ee`) shows each end-effector task. Every function reads
logs only.
"""

from __future__ import annotations

import dataclasses
import functools
import io
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..outputs import atomic_path  # noqa: E402
from ..sim.metrics import (  # noqa: E402
    arm_error,
    cumulative,
    ee_signal,
    effort_rate,
    platform_error,
    position_error,
    velocity_error,
)
from .figure_list import CAPTIONS, ee_figure_name  # noqa: E402
from .palette import controller_colour  # noqa: E402

__all__ = [
    "FIGURES",
    "GRIDS",
    "Grid",
    "all_figures",
    "ee_figure_name",
    "figure_ee",
    "figure_files",
    "largest_first",
    "prepare",
    "render_figures",
]

colour = controller_colour


#: fixed margins [in] around the axes grid and between its cells (no tight-layout pass:
#: it draws every tick label once more only to measure it, half a figure's cost)
MARGINS = {"left": 0.9, "right": 0.2, "bottom": 0.55, "top": 0.4, "title": 0.3, "wspace": 0.95}


def _fixed_layout(fig: Any) -> None:
    """Place the axes of ``fig`` (one grid) with the fixed :data:`MARGINS`: room for the
    y tick labels and label at the left of each column, the x labels below the bottom
    row, a title above each row that has one, the figure's title above all."""
    axes = [ax for ax in fig.axes if ax.get_visible()]
    if not axes:
        return
    spec = axes[0].get_subplotspec().get_gridspec()
    rows, cols = spec.get_geometry()
    width, height = fig.get_size_inches()
    m = MARGINS
    titled = any(ax.get_title() for ax in axes)
    top = m["top"] + (m["title"] if fig.get_suptitle() and titled else 0.0)
    if not titled and not fig.get_suptitle():
        top = 0.2
    # between rows: the titles of the lower rows, the tick labels of unshared x axes
    gap = 0.25
    lower = [ax for ax in axes if ax.get_subplotspec().rowspan.start > 0]
    if any(ax.get_title() for ax in lower):
        gap += m["title"]
    shared = axes[0].get_shared_x_axes().get_siblings(axes[0])
    if rows > 1 and any(ax not in shared for ax in axes):  # unshared: labels on every row
        gap += m["bottom"]
    cell_h = (height - top - m["bottom"] - gap * (rows - 1)) / rows
    cell_w = (width - m["left"] - m["right"] - m["wspace"] * (cols - 1)) / cols
    fig.subplots_adjust(
        left=m["left"] / width,
        right=1.0 - m["right"] / width,
        bottom=m["bottom"] / height,
        top=1.0 - top / height,
        hspace=gap / cell_h if rows > 1 else 0.0,
        wspace=m["wspace"] / cell_w if cols > 1 else 0.0,
    )


#: titles sit at the top of their axes (``axes.titley = 1``): matplotlib's automatic title
#: height measures the x axis's tick labels at every draw, in case they are at the top
RC: dict[Any, Any] = {"axes.titley": 1.0}


def _subplots(*args: Any, **kwargs: Any) -> Any:
    """``plt.subplots(*args, **kwargs)`` with the axes made under :data:`RC`."""
    with plt.rc_context(RC):
        return plt.subplots(*args, **kwargs)


@dataclasses.dataclass(frozen=True)
class Grid:
    """The axes grid of a figure whose layout does not depend on the data: ``rows`` x
    ``cols`` axes in a ``width`` x ``height`` [in] figure, rows sharing their x axis
    (``sharex``)."""

    rows: int
    cols: int
    width: float
    height: float
    sharex: bool = False

    def make(self) -> Any:
        """A new ``(figure, axes)`` of this grid (one axes, or an array of them)."""
        if self.rows == self.cols == 1:
            return _subplots(figsize=(self.width, self.height))
        return _subplots(
            self.rows, self.cols, figsize=(self.width, self.height), sharex=self.sharex
        )


#: the grids of the figures whose layout is fixed (the arm and end-effector figures' grids
#: depend on the robot and the tasks)
GRIDS = {
    "xy": Grid(1, 1, 6.0, 5.5),
    "sse": Grid(2, 1, 7.0, 6.0, sharex=True),
    "effort": Grid(1, 1, 7.0, 3.5),
    "performance": Grid(1, 3, 9.0, 3.5),
    "errors": Grid(3, 1, 7.0, 7.0, sharex=True),
    "velocities": Grid(2, 1, 7.0, 5.5, sharex=True),
    "torques": Grid(2, 1, 7.0, 5.5, sharex=True),
    "sliding": Grid(2, 1, 7.0, 5.5, sharex=True),
}

#: figure name -> a ``(figure, axes)`` of its grid made by :func:`prepare`, not yet drawn
_PREPARED: dict[str, Any] = {}

#: tick marks made ahead on each axis of a prepared figure (a drawing takes what it needs)
PREPARED_TICKS = 10


def prepare(names: Iterable[str] | None = None, until: Callable[[], bool] | None = None) -> None:
    """Make the figures and axes of ``names`` (keys of :data:`GRIDS`; all of them, the
    most axes first, by default) now, with their tick marks, for the drawing of each to
    take later (:func:`_figure`) instead of making them: a third of a figure's time, which
    the figures' worker spends while the command simulates. A figure drawn from a
    prepared one has the same bytes. ``until``: checked before each figure, stops when
    true (the worker's results have come: the rest are made as they are drawn)."""
    for name in largest_first(GRIDS) if names is None else names:
        if until is not None and until():
            return
        if name in _PREPARED:
            continue
        fig, axes = GRIDS[name].make()
        for ax in np.atleast_1d(axes).ravel():
            ax.xaxis.get_major_ticks(PREPARED_TICKS)
            ax.yaxis.get_major_ticks(PREPARED_TICKS)
        _PREPARED[name] = (fig, axes)


def _figure(name: str) -> Any:
    """``(figure, axes)`` for figure ``name`` (a key of :data:`GRIDS`): the one
    :func:`prepare` made (once), else a new one."""
    prepared = _PREPARED.pop(name, None)
    return prepared if prepared is not None else GRIDS[name].make()


_Target = TypeVar("_Target", Path, io.BytesIO)


def _save(fig: Any, path: _Target) -> _Target:
    """Place the axes of ``fig`` (:func:`_fixed_layout`), write it as PNG to ``path`` (a
    file, atomically, or a buffer :func:`render_figures` reads) and close it."""
    _fixed_layout(fig)
    try:
        if isinstance(path, io.BytesIO):
            fig.savefig(path, dpi=DPI, format="png", pil_kwargs=PNG)
        else:
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=DPI, format="png", pil_kwargs=PNG)
    finally:
        plt.close(fig)
    return path


#: the figures' resolution [dots per inch]
DPI = 110
#: the PNG writer's settings: zlib's fastest level (the default, 6, took a tenth of a
#: figure's time for files a sixth smaller)
PNG = {"compress_level": 1}


def thinned(x: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` with at most about four points per pixel column: in each of ``columns``
    runs of consecutive samples, the first, the lowest, the highest and the last (in
    their order). The polyline drawn through them covers the same pixels as the full one
    (every column's extremes and the joins between columns are kept), so a figure looks
    the same. Series with a non-finite value, or short ones, are returned unchanged.

    ``x``: increasing (the time grid); ``y``: the values; ``columns``: the pixel width.
    """
    n = len(y)
    size = -(-n // max(columns, 1))  # samples per column
    if size < 5 or not np.all(np.isfinite(y)):
        return x, y
    count = -(-n // size)
    padded = np.concatenate([y, np.full(count * size - n, y[-1])]).reshape(count, size)
    starts = np.arange(count) * size
    picks = np.stack(
        [
            starts,
            starts + np.argmin(padded, axis=1),
            starts + np.argmax(padded, axis=1),
            np.minimum(starts + size - 1, n - 1),
        ],
        axis=1,
    )
    index = np.minimum(np.sort(picks, axis=1).ravel(), n - 1)
    return x[index], y[index]


def _line(ax: Any, x: np.ndarray, y: np.ndarray, *fmt: str, **style: Any) -> Any:
    """``ax.plot(x, y, *fmt, **style)`` of a time series, :func:`thinned` to the figure's
    pixel width."""
    columns = int(ax.figure.get_figwidth() * DPI)
    tx, ty = thinned(np.asarray(x), np.asarray(y), columns)
    return ax.plot(tx, ty, *fmt, **style)


def _plot_two(axes: Any, results: Mapping[str, Any], pick: Any, **style: Any) -> None:
    """Per controller, the two series ``pick(log)`` against ``t`` on ``axes[0]`` and
    ``axes[1]``, in the controller's colour (``style``: more ``plot`` keywords)."""
    for i, (name, r) in enumerate(results.items()):
        top, bottom = pick(r.log)
        _line(axes[0], r.log.t, top, color=colour(name, i), **style, label=name)
        _line(axes[1], r.log.t, bottom, color=colour(name, i), **style, label=name)


def _finish_two(
    fig: Any,
    axes: Any,
    path: Path,
    ylabels: tuple[str, str],
    title: str,
    *,
    both_legends: bool = False,
) -> Path:
    """Labels, title (top panel), grid and legend of a two-panel figure over ``t``; saved.
    The legend is on the top panel only (the same lines in both), on both with
    ``both_legends`` (panels with lines of their own)."""
    axes[0].set_ylabel(ylabels[0])
    axes[1].set_ylabel(ylabels[1])
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(alpha=0.3)
    for ax in axes if both_legends else axes[:1]:
        ax.legend()
    return _save(fig, path)


def figure_xy(results: Mapping[str, Any], path: Path) -> Path:
    fig, ax = _figure("xy")
    first = next(iter(results.values())).log
    ax.plot(first.ref_pose[:, 0], first.ref_pose[:, 1], "k--", lw=1.2, label="reference")
    for i, (name, r) in enumerate(results.items()):
        ax.plot(r.log.coords[:, 0], r.log.coords[:, 1], color=colour(name, i), lw=1.4, label=name)
        ax.plot(r.log.coords[0, 0], r.log.coords[0, 1], "o", color=colour(name, i), ms=4)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Platform paths (P0) against the reference cart")
    ax.axis("equal")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def figure_sse(results: Mapping[str, Any], path: Path) -> Path:
    fig, axes = _figure("sse")
    _plot_two(
        axes,
        results,
        lambda log: (
            cumulative(log, np.sum(position_error(log) ** 2, axis=1)),
            cumulative(log, np.sum(velocity_error(log) ** 2, axis=1)),
        ),
    )
    axes[1].set_title("Running SSE of the velocity error e_s")
    return _finish_two(
        fig,
        axes,
        path,
        ("SSE position [m² s, rad² s]", "SSE velocity [(m/s)² s, (rad/s)² s]"),
        "Running SSE of the overall position error (e1, e2, e3, arm joints)",
    )


def figure_effort(results: Mapping[str, Any], path: Path) -> Path:
    fig, ax = _figure("effort")
    for i, (name, r) in enumerate(results.items()):
        _line(ax, r.log.t, effort_rate(r.log), color=colour(name, i), lw=0.9, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("sum |tau| [N m]")
    ax.set_title("Absolute magnitude sum of the applied torques")
    ax.set_yscale("symlog", linthresh=10.0)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def _value(x: Any) -> float:
    return float("nan") if x is None else float(x)


def figure_performance(results: Mapping[str, Any], path: Path) -> Path | None:
    """SSE and effort of the controllers side by side; ``None`` (nothing written) for one
    controller, which has nothing to compare (its numbers are in ``metrics.json``)."""
    names = list(results)
    keys = [
        ("sse_position", "SSE position"),
        ("sse_velocity", "SSE velocity"),
        ("effort", "effort [N m s]"),
    ]
    if len(names) < 2:
        return None
    fig, axes = _figure("performance")
    for ax, (key, label) in zip(axes, keys):
        # a diverged run has no comparable value (None): no bar
        values = [_value(results[n].metrics[key]) for n in names]
        ax.bar(names, values, color=[colour(n, i) for i, n in enumerate(names)])
        ax.set_title(label)
        ax.set_ylabel(label)
        ax.set_xlabel("controller")
        ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)


def figure_errors(results: Mapping[str, Any], path: Path) -> Path:
    fig, axes = _figure("errors")
    labels = ["e1 (tangential) [m]", "e2 (normal) [m]", "e3 (heading) [rad]"]
    for i, (name, r) in enumerate(results.items()):
        e = platform_error(r.log)
        for k in range(3):
            _line(axes[k], r.log.t, e[:, k], color=colour(name, i), label=name)
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[0].set_title("Platform tracking errors in the robot frame")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def figure_velocities(results: Mapping[str, Any], path: Path) -> Path:
    fig, axes = _figure("velocities")
    first = next(iter(results.values())).log
    _line(axes[0], first.t, first.ref_velocity[:, 0], "k--", lw=1, label="v_r")
    _line(axes[1], first.t, first.ref_velocity[:, 1], "k--", lw=1, label="omega_r")
    _plot_two(axes, results, lambda log: (log.eta[:, 0], log.eta[:, 1]))
    return _finish_two(
        fig, axes, path, ("v [m/s]", "omega [rad/s]"), "Platform velocities", both_legends=True
    )


def figure_torques(results: Mapping[str, Any], path: Path) -> Path:
    """The wheel torques against ``t``, with the wheels' effort limits (dashed) when the
    actuators have them; a symmetric log scale only when a spike would flatten the rest."""
    fig, axes = _figure("torques")
    _plot_two(axes, results, lambda log: (log.tau[:, 0], log.tau[:, 1]), lw=0.9)
    for k, ax in enumerate(axes):
        _effort_limit_lines(ax, results, k)
        _symlog_if_spiky(ax, [r.log.tau[:, k] for r in results.values()])
    return _finish_two(
        fig,
        axes,
        path,
        ("tau right wheel [N m]", "tau left wheel [N m]"),
        "Wheel torques",
    )


def _effort_limit_lines(ax: Any, results: Mapping[str, Any], index: int) -> None:
    """Dashed lines at +- the effort limit of actuator ``index`` (tau order), from the first
    log that records the actuators' limits (``meta["effort_limits"]``); none without."""
    for r in results.values():
        limits = r.log.meta.get("effort_limits")
        if limits and index < len(limits) and limits[index] is not None:
            limit = float(limits[index])
            ax.axhline(limit, color="0.4", ls="--", lw=0.8, label="effort limit")
            ax.axhline(-limit, color="0.4", ls="--", lw=0.8)
            return


def figure_sliding(results: Mapping[str, Any], path: Path) -> Path | None:
    """The base components of the sliding surfaces of the controllers that report one;
    ``None`` (nothing written) when none does."""
    with_s = {n: r for n, r in results.items() if "S" in r.log.signals}
    if not with_s:
        return None  # no controller reports a sliding surface: nothing to draw
    fig, axes = _figure("sliding")

    def surfaces(log: Any) -> tuple[np.ndarray, np.ndarray]:
        S = log.signals["S"].reshape(len(log), -1)
        return S[:, 0], S[:, 1]

    _plot_two(axes, with_s, surfaces)
    return _finish_two(
        fig,
        axes,
        path,
        ("S_v [m/s]", "S_omega [rad/s]"),
        "Sliding surfaces S = e_s + lambda int e_s (base components)",
    )


def _arm_groups(log: Any) -> dict[str, list[str]]:
    """Arm -> its joints (eta order) from a log; older logs without ``arms``: one group."""
    joints = list(log.meta.get("eta_names", []))[2:]
    arms = log.meta.get("arms")
    if not arms:
        return {"arm": joints} if joints else {}
    return {str(arm): [j for j in names if j in joints] for arm, names in arms.items()}


def _symlog_if_spiky(ax: Any, series: list[np.ndarray]) -> None:
    """A symmetric log scale when a start-up spike would flatten the rest of the curve."""
    values = np.abs(np.concatenate(series))
    values = values[np.isfinite(values)]
    if values.size == 0:
        return
    typical = float(np.percentile(values, 95.0))
    if typical > 0 and float(values.max()) > 10.0 * typical:
        from matplotlib.ticker import FuncFormatter, SymmetricalLogLocator

        linthresh = float(10.0 ** np.ceil(np.log10(typical)))
        ax.set_yscale("symlog", linthresh=linthresh)
        # ticks at 0, +-linthresh and the decades beyond, written as plain numbers
        ax.yaxis.set_major_locator(SymmetricalLogLocator(base=10.0, linthresh=linthresh))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))


def _figure_arms(results: Mapping[str, Any], path: Path, what: str) -> Path | None:
    first = next(iter(results.values())).log
    groups = {arm: joints for arm, joints in _arm_groups(first).items() if joints}
    if not groups:
        return None
    units = first.meta.get("joint_units", {})
    # per controller, one column per eta entry (the base's two unused)
    series = {
        name: np.column_stack([np.zeros((len(r.log), 2)), arm_error(r.log)])
        if what == "errors"
        else r.log.tau
        for name, r in results.items()
    }
    rows = max(len(j) for j in groups.values())
    fig, axes = _subplots(
        rows,
        len(groups),
        figsize=(3.6 * len(groups) + 1.0, 1.7 * rows + 1.0),
        sharex=True,
        squeeze=False,
    )
    for col, (arm, joints) in enumerate(groups.items()):
        for row in range(rows):
            ax = axes[row, col]
            if row >= len(joints):
                ax.set_visible(False)
                continue
            joint = joints[row]
            unit = units.get(joint, "rad")
            for i, (name, r) in enumerate(results.items()):
                y = series[name][:, list(r.log.meta["eta_names"]).index(joint)]
                _line(ax, r.log.t, y, color=colour(name, i), lw=0.9, label=name)
            if what == "errors":
                ax.set_ylabel(f"z {joint} [{unit}]", fontsize=8)
            else:
                ax.set_ylabel(f"tau {joint} [{'N' if unit == 'm' else 'N m'}]", fontsize=8)
            if what == "torques":
                _effort_limit_lines(ax, results, list(first.meta["eta_names"]).index(joint))
                _symlog_if_spiky(
                    ax,
                    [
                        series[n][:, list(r.log.meta["eta_names"]).index(joint)]
                        for n, r in results.items()
                    ],
                )
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            if row == 0:
                ax.set_title(f"arm {arm}", fontsize=10)
            if row == len(joints) - 1:
                ax.set_xlabel("t [s]")
                ax.xaxis.set_tick_params(labelbottom=True)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        "Arm joint tracking errors z = q - q_d"
        if what == "errors"
        else "Arm joint torques (inputs applied)"
    )
    return _save(fig, path)


def figure_arm_errors(results: Mapping[str, Any], path: Path) -> Path | None:
    """Per arm and joint, ``z = q - q_d`` for every controller; ``None`` without arms."""
    return _figure_arms(results, path, "errors")


def figure_arm_torques(results: Mapping[str, Any], path: Path) -> Path | None:
    """Per arm and joint, the applied torque for every controller; ``None`` without arms."""
    return _figure_arms(results, path, "torques")


_FUNCTIONS = {
    "xy": figure_xy,
    "sse": figure_sse,
    "effort": figure_effort,
    "performance": figure_performance,
    "errors": figure_errors,
    "velocities": figure_velocities,
    "torques": figure_torques,
    "sliding": figure_sliding,
    "arm_errors": figure_arm_errors,
    "arm_torques": figure_arm_torques,
}
#: name -> (function, caption); a function returns None where the figure does not apply
FIGURES = {name: (_FUNCTIONS[name], text) for name, text in CAPTIONS.items()}


def figure_ee(results: Mapping[str, Any], name: str, path: Path) -> Path | None:
    """End-effector task ``name``: its frame's world position (x, y, z, by forward
    kinematics of the logged coordinates) for every controller against its reference
    (black, dashed), and the distance between the two, from the settle time on (a dotted
    line), written to ``path``; ``None`` when no log of ``results`` (name -> run) holds
    the task."""
    runs = {k: r for k, r in results.items() if ee_signal(name, "position") in r.log.signals}
    if not runs:
        return None
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    first = next(iter(runs.values())).log
    reference = first.signals[ee_signal(name, "reference")]
    spec = first.meta["ee_tasks"][name]
    for j, axis in enumerate("xyz"):
        axes[0].plot(first.t, reference[:, j], "k--", lw=1.0, label="reference" if j == 0 else None)
        axes[0].annotate(axis, (first.t[-1], reference[-1, j]), fontsize=8)
    for i, (controller, r) in enumerate(runs.items()):
        position = r.log.signals[ee_signal(name, "position")]
        ref = r.log.signals[ee_signal(name, "reference")]
        for j in range(3):
            axes[0].plot(
                r.log.t,
                position[:, j],
                color=colour(controller, i),
                lw=1.0,
                label=controller if j == 0 else None,
            )
        error = np.linalg.norm(position - ref, axis=1)
        axes[1].plot(r.log.t, error, color=colour(controller, i), lw=1.0, label=controller)
    axes[1].axvline(float(spec["settle"]), color="0.5", ls=":", lw=1.0, label="settle")
    axes[1].set_yscale("log")
    axes[0].set_ylabel("position x, y, z [m]")
    axes[1].set_ylabel("|p - p_ref| [m]")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(f"end effector {name} ({spec['frame']}) against its reference")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def _drawings(results: Mapping[str, Any]) -> Iterator[tuple[str, Callable[[Any], Any]]]:
    """``(file name, draw)`` for every figure of ``results``: ``draw(target)`` writes it
    to ``target`` (a path or a buffer), or returns None where it does not apply."""
    for key, (fn, _) in FIGURES.items():
        yield f"{key}.png", functools.partial(fn, results)
    tasks: dict[str, Any] = {}
    for r in results.values():
        tasks.update(r.log.meta.get("ee_tasks") or {})
    for name in tasks:  # one figure per end-effector task
        yield ee_figure_name(name), functools.partial(figure_ee, results, name)


def all_figures(results: Mapping[str, Any], out: Path) -> dict[str, Path]:
    """Write every figure that applies as ``out/<name>.png`` (no arm figures without arms).

    ``results``: name -> :class:`~mmctrl.studies.experiment.RunResult`.
    """
    out = Path(out)
    written: dict[str, Path] = {}
    for file, draw in _drawings(results):
        if draw(out / file) is not None:
            written[file] = out / file
    return written


def figure_files(results: Mapping[str, Any]) -> list[str]:
    """The file names of every figure :func:`all_figures` may write for ``results``, in the
    order it writes them (a figure that does not apply is not written).

    ``results``: name -> :class:`~mmctrl.studies.experiment.RunResult`.
    """
    return [file for file, _ in _drawings(results)]


def largest_first(files: Iterable[str]) -> list[str]:
    """``files`` (of :func:`figure_files`, or figure names) in the order two processes
    sharing them should take them so that they finish together: the most axes first (a
    figure's drawing time grows with its axes; the arm figures have one per arm joint, an
    end-effector figure two), the same order for equal ones."""

    def axes(file: str) -> int:
        name = file.removesuffix(".png")
        if name in GRIDS:
            return GRIDS[name].rows * GRIDS[name].cols
        return 2 if name.startswith("ee_") else 8

    return sorted(files, key=lambda file: -axes(file))


def render_figures(
    results: Mapping[str, Any], files: Iterable[str] | None = None
) -> dict[str, bytes]:
    """The PNG bytes of the figures :func:`all_figures` writes, by file name (the same
    bytes), written nowhere (:mod:`mmctrl.reports.figure_worker` draws them in a worker):
    all of them, or those of ``files`` (names of :func:`figure_files`) that apply.

    ``results``: name -> :class:`~mmctrl.studies.experiment.RunResult`.
    """
    drawings = dict(_drawings(results))
    wanted = list(drawings) if files is None else list(files)
    unknown = [file for file in wanted if file not in drawings]
    if unknown:
        raise ValueError(f"no figure {unknown[0]!r} for these results")
    images: dict[str, bytes] = {}
    for file in wanted:
        buffer = io.BytesIO()
        if drawings[file](buffer) is not None:
            images[file] = buffer.getvalue()
    return images
