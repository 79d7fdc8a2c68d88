"""Running a sweep: the plan drawn lazily, the pairs not done yet sent to an engine, each
row appended to ``runs.csv`` as it comes, then the sorted table, summary, report and
figures (:func:`run_sweep`)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from ...errors import ParameterError, ScenarioError, shown
from ...outputs import OutputFolder, atomic_write_text, json_text
from ..scenario import Scenario
from .distributions import Distribution
from .engines import SweepTask, dask_rows, default_workers, local_rows
from .plan import iter_samples, normalise_vary
from .spec import make_spec, prepare_out
from .table import append_row, pyarrow_module, typed_row, write_cells, write_parquet

__all__ = ["SweepResult", "run_sweep", "sweep_outputs"]


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its typed rows (sorted), summary and files."""

    out: Path
    spec: dict[str, Any]
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: dict[str, Path]
    ran: int  #: tasks run by this call
    resumed: int  #: rows found done in ``out`` and kept

    @property
    def table_path(self) -> Path:
        return self.out / "runs.csv"


def _controller_names(scenario: Scenario, controllers: Sequence[str] | None) -> list[str]:
    names = list(controllers) if controllers else scenario.controller_names
    if not names:
        raise ScenarioError(f"{scenario.source}: no controllers to run")
    if len(set(names)) != len(names):
        raise ParameterError(f"controllers: each name once, got {', '.join(names)}")
    for name in names:
        scenario.controller_params(name)
    return names


def sweep_outputs(keys: Sequence[str], figures: bool, parquet: bool = False) -> list[str]:
    """The files a sweep writes in its folder (relative names), for the varied ``keys``,
    with ``figures`` and ``parquet`` as :func:`run_sweep`'s."""
    from .report import figure_names

    names = ["sweep.json", "runs.csv", "summary.json", "report.md", "report.html"]
    names += ["runs.parquet"] if parquet else []
    names += [f"figures/{n}" for n in figure_names({"vary": keys})] if figures else []
    return names


def run_sweep(
    scenario: Scenario,
    vary: Mapping[str, Distribution | str],
    samples: int,
    controllers: Sequence[str] | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str | os.PathLike[str],
    seed: int = 0,
    progress: bool = True,
    overwrite: bool = False,
    figures: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    parquet: bool = False,
    retry_errors: bool = False,
    force: bool = False,
) -> SweepResult:
    """Run ``samples`` variants of ``scenario`` with every controller; write ``out``.

    ``vary``: key -> :class:`Distribution` (or its text); ``controllers``: default all of
    the scenario's. ``workers``: local worker processes (default: all cores);
    ``scheduler``: a Dask scheduler address instead. Resumes a sweep found in ``out``
    with the same spec; another spec raises SweepError unless ``overwrite``.
    On Ctrl-C the finished rows stay in ``out/runs.csv`` and KeyboardInterrupt propagates.
    ``on_row(row)`` is called with each new row once it is written (monitoring, timing).
    ``parquet``: also write the final table as ``runs.parquet`` (typed columns; needs
    pyarrow, ``pip install 'mmctrl[parquet]'``).

    The samples are drawn lazily (:func:`iter_samples`) and tasks are queued a few at a
    time, so memory does not grow with ``samples`` (at most
    :data:`mmctrl.limits.MAX_SAMPLES`). A run whose worker dies (out of memory, a signal;
    on Dask a KilledWorker) is an error row naming the cause and the sweep goes on; a
    resume keeps error rows as they are unless ``retry_errors``.

    ``seed``: of the draws (:func:`plan_samples`); ``progress``: a progress bar on stderr;
    ``figures``: also write the PNG figures.

    Files in ``out`` follow :class:`mmctrl.outputs.OutputFolder`'s rules: a file there that
    mmctrl did not write (not in the folder's manifest), or the scenario file, is refused
    before anything runs unless ``force``; a link or special file where the sweep would
    write or read is refused whatever ``force`` says.
    """
    if parquet:
        pyarrow_module()  # a clear error now, not after the runs
    dists = normalise_vary(vary)
    names = _controller_names(scenario, controllers)
    plan = iter_samples(scenario, dists, samples, seed)  # checked now, drawn lazily
    if workers is not None and scheduler is not None:
        raise ParameterError("give workers or scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ParameterError(f"workers must be an integer >= 1, got {shown(workers)}")
    out = Path(out)
    spec = make_spec(scenario, dists, samples, seed, names)
    source = Path(scenario.source)
    inputs = [source] if source.is_file() else []
    with OutputFolder(out, force=force, inputs=inputs) as folder:
        # a user's file, a link, a FIFO: refused before any run
        folder.plan(sweep_outputs(list(dists), figures, parquet))
        folder.claim()  # listed before they exist: a killed sweep resumes
        return _sweep_locked(
            folder,
            scenario,
            plan,
            names,
            spec,
            out,
            workers,
            scheduler,
            progress,
            overwrite,
            figures,
            on_row,
            parquet,
            samples,
            retry_errors,
        )


def _sweep_locked(
    folder: OutputFolder,
    scenario: Scenario,
    plan: Iterator[dict[str, Any]],
    names: list[str],
    spec: dict[str, Any],
    out: Path,
    workers: int | None,
    scheduler: str | None,
    progress: bool,
    overwrite: bool,
    figures: bool,
    on_row: Callable[[dict[str, Any]], None] | None,
    parquet: bool = False,
    samples: int = 0,
    retry_errors: bool = False,
) -> SweepResult:
    """:func:`run_sweep` once it holds the folder's lock."""
    from .report import summarize, write_figures, write_report

    columns: list[str] = spec["columns"]
    keys = list(spec["vary"])
    done, dropped = prepare_out(out, spec, overwrite, retry_errors)
    if dropped:
        print(
            f"mmctrl sweep: dropped {dropped} incomplete line(s) of {out / 'runs.csv'}",
            file=sys.stderr,
        )
    finished = {(int(r["sample"]), r["controller"]): r for r in done}
    base_dir = str(scenario.base_dir)
    tasks = (  # lazily: memory does not grow with the number of samples
        SweepTask(i, name, values, scenario.table, scenario.source, base_dir)
        for i, values in enumerate(plan)
        for name in names
        if (i, name) not in finished
    )
    total = samples * len(names)
    todo = total - len(finished)
    if todo > 0:
        if scheduler is not None:
            rows = dask_rows(tasks, scheduler)
        else:
            rows = local_rows(tasks, min(workers or default_workers(), todo))
        _stream(rows, out / "runs.csv", columns, finished, total, progress, on_row)
    order = {name: i for i, name in enumerate(names)}
    cells = sorted(finished.values(), key=lambda r: (int(r["sample"]), order[r["controller"]]))
    write_cells(out / "runs.csv", columns, cells)
    typed = [typed_row(r, keys) for r in cells]
    summary = summarize(typed, spec)
    folder.begin(keep=("sweep.json",))  # the previous summary, report and figures go first
    files: dict[str, Path] = {"runs.csv": out / "runs.csv", "sweep.json": out / "sweep.json"}
    if parquet:
        files["runs.parquet"] = write_parquet(typed, columns, out / "runs.parquet")
    files["summary.json"] = atomic_write_text(out / "summary.json", json_text(summary))
    if figures:
        files.update(write_figures(typed, spec, out / "figures"))
    figs = {k: v for k, v in files.items() if k.endswith(".png")}
    files["report.md"] = write_report(summary, out, figs)
    files["report.html"] = out / "report.html"
    for path in files.values():
        folder.wrote(path)
    folder.finish()
    return SweepResult(out, spec, typed, summary, files, max(todo, 0), len(done))


def _stream(
    rows: Generator[dict[str, Any], None, None],
    path: Path,
    columns: Sequence[str],
    finished: dict[tuple[int, str], dict[str, str]],
    total: int,
    progress: bool,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> None:
    """Append each row to ``path`` as it comes (one write and a flush per row)."""
    from tqdm import tqdm

    counts = {"diverged": 0, "tipped": 0, "error": 0}
    bar = tqdm(
        total=total,
        initial=len(finished),
        desc="sweep",
        unit="run",
        file=sys.stderr,
        disable=not progress,
        mininterval=0.5,
        dynamic_ncols=True,
    )
    try:
        flags = os.O_WRONLY | os.O_APPEND | os.O_CLOEXEC | getattr(os, "O_NOFOLLOW", 0)
        handle = os.fdopen(os.open(path, flags), "a", encoding="utf-8", newline="")
        with handle as f, contextlib.closing(rows):
            for row in rows:
                cells = append_row(f, columns, row)
                finished[(int(row["sample"]), str(row["controller"]))] = cells
                if row["status"] in counts:
                    counts[row["status"]] += 1
                    bar.set_postfix(counts, refresh=False)
                bar.update(1)
                if on_row is not None:
                    on_row(row)
    except KeyboardInterrupt:
        bar.close()
        print(
            f"mmctrl sweep: interrupted: {len(finished)} of {total} runs kept in {path}; "
            "run the same sweep again to resume",
            file=sys.stderr,
        )
        raise
    finally:
        bar.close()
