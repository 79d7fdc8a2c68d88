"""Tuning controllers' gains on a randomised scenario with Optuna (``mmctrl tune``).

Each controller's tunable gains, their ranges and scales are declared once, on the fields
of its parameters (``tunable=(low, high, "log")``, :func:`tunable_gains`), and listed in
docs/tuning.md. One controller is one Optuna study: a TPE sampler searches those gains to
minimise the **objective**, an expression of the metrics (:func:`parse_objective`, e.g.
``sse_position + 0.001 * effort``) averaged over ``train`` samples of the scenario drawn by
the sweep's planner (:func:`mmctrl.studies.sweep.plan_samples` with ``--vary``; the same samples for
every controller). Without ``--vary`` the scenario itself is the one training sample.

Failed runs: a training run that diverged, tipped over or failed, or whose objective is
not finite, has no objective. A trial is ranked by the key (failed runs, mean objective
over its finished runs): a trial with a failed run ranks after every trial whose runs all
finished, whatever the objective's scale or sign (a trial where every run failed has no
mean and ranks last among those with as many failed runs). Optuna is told a trial whose
runs all finished as ``COMPLETE`` with its mean, and one with a failed run as ``PRUNED``
(its intermediate value: the mean over its finished runs, at the step of how many
finished), which TPE ranks after every complete trial. ``default_objective`` is the shipped
gains (the scenario as given) on the same training samples, ranked by the same key.

Reproducible and resumable: the study lives in ``DIR/study.db`` (SQLite through Optuna's
RDB storage: every ask and tell is one transaction, so a process killed at any instant,
SIGKILL included, leaves the database consistent, and SQLite's locks let other processes
read it). Trials are asked ``workers`` at a time, the sampler seeded afresh for each
from (seed, controller, the trial's index among the trials that count: every trial but
those failed by a kill), and told in trial order, so the same command (the same
``workers``) gives the same trials and best gains. A trial asked but never told (the
process was killed) is found on the next run with its parameters and evaluated then, under
its own number: no trial is lost, and none is asked twice. A trial killed before all its
parameters were stored is marked failed and never counted: the next trial is asked with
the seed it had, so it draws the same parameters. With one worker a resumed tuning is the
same as one never interrupted (the same parameters and objectives in the same order; trial
numbers after a kill mid-ask are one higher); with more, the trials asked after the kill
may differ (the killed batch's trials are told later than they would have been).
Running the command again with more trials extends it.

Files in ``DIR``: ``study.db``, ``tune.json`` (the spec: a folder holding another spec is
refused), ``best.toml`` (the best gains as ``[controllers.NAME]`` tables, accepted by a
scenario and, one ``KEY=VALUE`` at a time, by ``--set``), ``summary.json``, ``report.md``,
``report.html`` and ``figures/tuning_curve.png``; with ``test``, the held-out sweeps
``heldout-tuned`` and ``heldout-default`` (:func:`held_out`).

A ``study.db`` is checked before Optuna opens it (:func:`check_study_db`): an SQLite file
of Optuna's current schema, at most :data:`mmctrl.limits.MAX_TRIALS` trials, each trial's
parameters the controller's tunable gains within their ranges, finite values; anything else
is refused in one line naming the file.

Test hook: ``MMCTRL_TUNE_TEST_KILL=CONTROLLER:TRIAL[:PARAMS]`` makes the tuner kill itself
with SIGKILL once that trial is asked (with ``PARAMS``: once that many of its parameters
are stored; for the tests of resuming only).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import os
import re
import signal
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .._ranges import Range
from ..controllers import CONTROLLERS
from ..controllers._params import Tunable, tunable_gains
from ..errors import MmctrlError, ParameterError, shown
from ..limits import MAX_SAMPLES, MAX_TRAIN, MAX_TRIALS
from .scenario import Scenario
from .sweep.distributions import Distribution
from .sweep.engines import SweepTask, one_line, run_task
from .sweep.plan import normalise_vary, plan_samples
from .sweep.spec import table_hash
from .sweep.table import METRICS

__all__ = [
    "DASK_RETRIES",
    "Objective",
    "Ranked",
    "apply_gains",
    "check_study_db",
    "held_out",
    "load_gains",
    "objective_text",
    "TuneError",
    "tune_outputs",
    "TuneResult",
    "parse_objective",
    "run_tune",
    "tunable_gains",
    "tunable_table",
]

#: the longest objective expression accepted
_MAX_OBJECTIVE = 500
_TEST_KILL = "MMCTRL_TUNE_TEST_KILL"

_TEST_WORKER_KILL = "MMCTRL_TUNE_TEST_WORKER_KILL"


class TuneError(MmctrlError, ValueError):
    """A tuning that cannot start or resume (another spec in the folder, bad arguments)."""


# ------------------------------------------------------------------ objective

_BINARY: dict[type, Callable[[float, float], float]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b if b != 0 else math.inf,
}


@dataclasses.dataclass(frozen=True)
class Objective:
    """A checked objective expression over the metrics (:func:`parse_objective`)."""

    text: str
    tree: ast.expr
    names: tuple[str, ...]

    def __call__(self, metrics: Mapping[str, float]) -> float:
        """The expression's value for ``metrics`` (metric name -> value)."""
        return float(self._eval(self.tree, metrics))

    def _eval(self, node: ast.expr, metrics: Mapping[str, float]) -> float:
        if isinstance(node, ast.Constant):
            return float(node.value)  # type: ignore[arg-type]  # checked: a number
        if isinstance(node, ast.Name):
            return float(metrics[node.id])
        if isinstance(node, ast.UnaryOp):
            value = self._eval(node.operand, metrics)
            return -value if isinstance(node.op, ast.USub) else value
        assert isinstance(node, ast.BinOp)
        return _BINARY[type(node.op)](
            self._eval(node.left, metrics), self._eval(node.right, metrics)
        )

    def __str__(self) -> str:
        return self.text


def parse_objective(text: str) -> Objective:
    """The objective ``text`` checked against a tiny grammar: metric names
    (:data:`mmctrl.studies.sweep.METRICS`: ``sse_position``, ``sse_velocity``, ``effort``,
    ``final_position_error`` and the readings ``sse_velocity_ref``, ``sse_position_base``,
    ``sse_total``), numbers,
    ``+ - * /``, unary minus and parentheses. Anything else (a function call, an attribute,
    another name, ``**``) raises ParameterError naming it. Parsed with :mod:`ast` and walked
    against that whitelist; never evaluated by Python. A division by zero gives infinity
    (then the run counts as failed).

    ``text``: e.g. ``"sse_position + 0.001 * effort"``.
    """
    where = f"--objective {text!r}"
    if not isinstance(text, str) or not text.strip():
        raise ParameterError("--objective: expected an expression of the metrics")
    if len(text) > _MAX_OBJECTIVE:
        raise ParameterError(f"--objective: longer than {_MAX_OBJECTIVE} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval").body
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise ParameterError(f"{where}: not an expression") from None
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            if node.id not in METRICS:
                raise ParameterError(
                    f"{where}: unknown metric {node.id!r}; metrics: {', '.join(METRICS)}"
                )
            names.append(node.id)
        elif isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise ParameterError(f"{where}: {node.value!r} is not a number")
            try:
                finite = math.isfinite(float(node.value))
            except OverflowError:
                finite = False
            if not finite:
                raise ParameterError(f"{where}: a number is too large")
        elif isinstance(node, ast.BinOp):
            if type(node.op) not in _BINARY:
                raise ParameterError(f"{where}: only + - * / and parentheses are allowed")
        elif isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, (ast.USub, ast.UAdd)):
                raise ParameterError(f"{where}: only + - * / and parentheses are allowed")
        elif isinstance(node, ast.Call):
            raise ParameterError(f"{where}: function calls are not allowed")
        elif not isinstance(node, (ast.Load, ast.operator, ast.unaryop)):
            raise ParameterError(f"{where}: {type(node).__name__.lower()} is not allowed")
    if not names:
        raise ParameterError(f"{where}: names no metric; metrics: {', '.join(METRICS)}")
    return Objective(text.strip(), tree, tuple(dict.fromkeys(names)))


def _score(objective: Objective, row: Mapping[str, Any]) -> float | None:
    """One training run's objective: None if it did not finish ok or is not finite."""
    if row.get("status") != "ok" or any(row.get(k) is None for k in objective.names):
        return None
    value = objective({k: float(row[k]) for k in objective.names})
    return value if math.isfinite(value) else None


@dataclasses.dataclass(frozen=True, order=True)
class Ranked:
    """The place of a set of runs (a trial, the shipped gains) in a tuning's ranking:
    fewer failed runs first, then the lower mean objective over the finished runs (none:
    every run failed, last). Compare two with ``<``.

    ``failed``: runs that diverged, tipped over, failed or gave a non-finite objective;
    ``objective``: the mean objective over the others (None when there are none);
    ``runs``: how many runs in all.
    """

    failed: int
    objective: float | None = dataclasses.field(compare=False)
    runs: int = dataclasses.field(compare=False)
    _key: float = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        key = math.inf if self.objective is None else float(self.objective)
        object.__setattr__(self, "_key", key)

    def __str__(self) -> str:
        return objective_text(self.objective, self.failed, self.runs)


def objective_text(objective: float | None, failed: int, runs: int, digits: int = 6) -> str:
    """A mean objective as reports print it: ``0.412``, ``0.412 (1 of 8 runs failed)``, or
    ``every run failed (8 of 8)``; never a sentinel number.

    ``objective``: the mean over the finished runs (None: none finished); ``failed`` of
    ``runs`` failed; ``digits``: significant digits.
    """
    if objective is None:
        return f"every run failed ({failed} of {runs})"
    text = f"{objective:.{digits}g}"
    return f"{text} ({failed} of {runs} runs failed)" if failed else text


def _rank(objective: Objective, rows: Sequence[Mapping[str, Any]]) -> Ranked:
    """The place of ``rows`` (one set of training runs) in the ranking (:class:`Ranked`)."""
    scores = [_score(objective, r) for r in rows]
    done = [v for v in scores if v is not None]
    mean = sum(done) / len(done) if done else None
    if mean is not None and not math.isfinite(mean):  # finite terms, an overflowing sum
        mean, done = None, []
    return Ranked(len(scores) - len(done), mean, len(scores))


# ------------------------------------------------------------------ declarations


def _toml_key(controller: str, field: str) -> str:
    """The spelling of ``field`` in a scenario (``lambda`` for ``lambda_``)."""
    aliases = CONTROLLERS[controller][1].aliases
    return next((alias for alias, name in aliases.items() if name == field), field)


def _space(controller: str) -> dict[str, Tunable]:
    entry = CONTROLLERS.get(controller)
    if entry is None:
        raise TuneError(
            f"--controllers: unknown controller {controller!r}; known: {', '.join(CONTROLLERS)}"
        )
    space = tunable_gains(entry[1])
    if not space:
        raise TuneError(f"--controllers: {controller} declares no tunable gains")
    return {_toml_key(controller, name): t for name, t in space.items()}


def tunable_table() -> str:
    """The Markdown table of every controller's tunable gains (docs/tuning.md holds it)."""
    lines = ["| controller | gain | low | high | scale |", "|---|---|---|---|---|"]
    for name in CONTROLLERS:
        for key, t in _space_or_empty(name).items():
            lines.append(f"| `{name}` | `{key}` | {t.low:g} | {t.high:g} | {t.scale} |")
    return "\n".join(lines) + "\n"


def _space_or_empty(controller: str) -> dict[str, Tunable]:
    try:
        return _space(controller)
    except TuneError:
        return {}


# ------------------------------------------------------------------ running


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """A finished tuning: per controller its best gains and objective, the default gains'
    objective and the number of completed trials (``summary``), and the files written."""

    out: Path
    summary: dict[str, Any]
    files: dict[str, Path]
    #: per controller, each told trial's objective in trial order (None: a run failed)
    curves: dict[str, list[float | None]]


def _seed(*parts: int) -> int:
    import numpy as np

    return int(np.random.SeedSequence(list(parts)).generate_state(1)[0])


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode())


#: a training run whose Dask worker died under it (KilledWorker) is submitted again this
#: many times before it is recorded as a failed run
DASK_RETRIES = 1


def _remote_row(task: SweepTask, tag: str) -> dict[str, Any]:
    """One training run on a Dask worker (:func:`~mmctrl.studies.sweep.engines.run_task`).

    ``tag``: ``CONTROLLER:TRIAL:SAMPLE``, matched by the test hook
    ``MMCTRL_TUNE_TEST_WORKER_KILL=TAG[@FILE][,TAG[@FILE]...]``, which makes the worker
    kill itself with SIGKILL (with ``@FILE``: only the first time, the file marking that it
    did); for the tests only.
    """
    for hook in os.environ.get(_TEST_WORKER_KILL, "").split(","):
        target, _, once = hook.partition("@")
        if not hook or target != tag:
            continue
        try:
            if once:
                os.close(os.open(once, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        os.kill(os.getpid(), signal.SIGKILL)  # test hook: a worker dying mid-trial
    return run_task(task)


class _Evaluator:
    """Runs training tasks in this process (one worker), on local worker processes, or on
    a Dask cluster (``scheduler``, its address)."""

    def __init__(self, workers: int, scheduler: str | None = None) -> None:
        self.workers = workers
        self.scheduler = scheduler
        self._pool: Any = None
        self._client: Any = None

    def rows(self, tasks: Sequence[SweepTask], tags: Sequence[str]) -> list[dict[str, Any]]:
        """The rows of ``tasks``, in order; ``tags``: each one's ``CONTROLLER:TRIAL:SAMPLE``."""
        if self.scheduler is not None:
            return self._dask_rows(tasks, tags)
        if self.workers == 1 or len(tasks) == 1:
            return [run_task(t) for t in tasks]
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            from .sweep.engines import worker_init

            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=worker_init,
                initargs=(os.getpid(),),
            )
        from concurrent.futures.process import BrokenProcessPool

        try:
            return list(self._pool.map(run_task, tasks))
        except BrokenProcessPool:
            self._pool = None
            raise TuneError(
                "a worker process died (out of memory, or a signal); the trials told so far "
                "are kept: run the same command again to resume"
            ) from None

    def client(self) -> Any:
        """The Dask client (connected on first use)."""
        if self._client is None:
            from .sweep.engines import dask_client

            assert self.scheduler is not None
            self._client = dask_client(self.scheduler)
        return self._client

    def _dask_rows(self, tasks: Sequence[SweepTask], tags: Sequence[str]) -> list[dict[str, Any]]:
        client = self.client()
        futures = [client.submit(_remote_row, t, g, pure=False) for t, g in zip(tasks, tags)]
        return [self._dask_result(f, t, g) for f, t, g in zip(futures, tasks, tags)]

    def _dask_result(self, future: Any, task: SweepTask, tag: str) -> dict[str, Any]:
        """A task's row; a KilledWorker is submitted again (:data:`DASK_RETRIES`), then
        recorded as a failed run, so the trial is told, never lost nor asked again."""
        from .sweep.engines import died_row

        for attempt in range(DASK_RETRIES + 1):
            try:
                return dict(future.result())
            except Exception as exc:
                if type(exc).__name__ != "KilledWorker":  # the cluster itself failed
                    raise TuneError(
                        f"the Dask cluster at {self.scheduler} lost a task "
                        f"({type(exc).__name__}: {one_line(str(exc))}); the trials told so far "
                        "are kept: run the same command again to resume"
                    ) from None
                cause = one_line(f"KilledWorker: {exc}")
                if attempt < DASK_RETRIES:
                    future = self.client().submit(_remote_row, task, tag, pure=False)
        row = died_row(task, cause)
        row["message"] = f"{cause}; submitted {DASK_RETRIES + 1} times, scored as a failed run"
        return row

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._client is not None:
            import contextlib

            with contextlib.suppress(Exception):
                self._client.close()
            self._client = None


def _tasks(
    scenario: Scenario, controller: str, samples: Sequence[Mapping[str, Any]], gains: Mapping
) -> list[SweepTask]:
    extra = {f"controllers.{controller}.{k}": float(v) for k, v in gains.items()}
    return [
        SweepTask(
            i,
            controller,
            {**values, **extra},
            scenario.table,
            scenario.source,
            str(scenario.base_dir),
        )
        for i, values in enumerate(samples)
    ]


def _spec(
    scenario: Scenario,
    objective: Objective,
    vary: Mapping[str, Distribution],
    train: int,
    seed: int,
) -> dict[str, Any]:
    return {
        "version": 2,  # 2: failed runs ranked after finished ones (no 1e9 penalty)
        "scenario": scenario.name,
        "scenario_sha256": table_hash(scenario.table),
        "objective": objective.text,
        "vary": {k: str(d) for k, d in vary.items()},
        "train": train,
        "seed": seed,
    }


def tune_outputs(figures: bool, test: int) -> dict[str, list[str]]:
    """The files a tuning writes: folder (relative to its ``--out``, ``""`` for itself) ->
    file names in it (each folder has its own manifest), with ``figures`` and ``test`` as
    :func:`run_tune`'s."""
    from .sweep import sweep_outputs

    own = ["tune.json", "study.db", "best.toml", "summary.json", "report.md", "report.html"]
    files = {"": own + (["figures/tuning_curve.png"] if figures else [])}
    for label in ("tuned", "default") if test else ():
        files[f"heldout-{label}"] = sweep_outputs([], figures=False)
    return files


def _check_spec(out: Path, spec: Mapping[str, Any]) -> None:
    from ..outputs import atomic_write_text, json_text, read_regular

    path = out / "tune.json"
    raw = read_regular(path, follow=False)  # a FIFO or a link: refused, never waited on
    if raw is not None:
        try:
            old = json.loads(raw.decode("utf-8"))
        except ValueError:
            raise TuneError(f"{path}: unreadable; choose another --out") from None
        differ = sorted(k for k in set(spec) | set(old) if spec.get(k) != old.get(k))
        if differ:
            raise TuneError(
                f"{out}: holds a tuning with another {', '.join(differ)}; "
                "choose another --out (the same command resumes or extends it)"
            )
    elif (out / "study.db").exists():
        raise TuneError(f"{out}: holds a study.db without tune.json; choose another --out")
    else:
        atomic_write_text(path, json_text(spec))


#: each size argument of a tuning: its range and the limit it is checked against (``None``:
#: none beyond a 64-bit integer), checked before any work
_SIZES: dict[str, tuple[Range, str | None]] = {
    "trials": (Range(1, MAX_TRIALS, integer=True), "mmctrl.limits.MAX_TRIALS"),
    "train": (Range(1, MAX_TRAIN, integer=True), "mmctrl.limits.MAX_TRAIN"),
    "test": (Range(0, MAX_SAMPLES, integer=True), "mmctrl.limits.MAX_SAMPLES, a sweep's"),
    "workers": (Range(1, None, integer=True), None),
    "seed": (Range(0, None, integer=True), None),
}


def _check_sizes(**values: Any) -> None:
    """Each size argument (``trials``, ``train``, ``test``, ``workers``, ``seed``) against
    its range and limit (:data:`_SIZES`), before anything runs."""
    for label, value in values.items():
        allowed, limit = _SIZES[label]
        problem = allowed.problem(value)
        if problem is not None:
            where = f" (the limit: {limit})" if limit else ""
            raise TuneError(f"--{label} {problem}{where}")


def run_tune(
    scenario: Scenario,
    controllers: Sequence[str],
    trials: int,
    objective: str | Objective,
    *,
    out: str | os.PathLike[str],
    vary: Mapping[str, Distribution | str] | None = None,
    train: int = 1,
    seed: int = 0,
    workers: int = 1,
    progress: Callable[[str, int, str], None] | None = None,
    figures: bool = True,
    test: int = 0,
    scheduler: str | None = None,
    force: bool = False,
) -> TuneResult:
    """Tune each of ``controllers`` on ``scenario`` for ``trials`` completed trials.

    ``objective``: an expression of the metrics (:func:`parse_objective`); ``vary``: key ->
    distribution (as ``mmctrl sweep --vary``) randomising the ``train`` training samples,
    drawn with ``seed`` (:func:`mmctrl.studies.sweep.plan_samples`); ``seed`` also seeds each
    controller's sampler. ``workers``: trials evaluated at a time, on that many local
    processes (1: in this process). ``out``: the folder of the study and its outputs; the
    same call resumes an interrupted tuning, a larger ``trials`` extends it.
    ``progress(controller, trial, best)`` is called after each told trial (``best``: the
    best trial's objective as reports print it, :func:`objective_text`); ``figures``:
    also write the tuning-curve figure. ``test``: held-out samples (0: none), drawn from
    ``vary`` with ``seed + 1`` (:func:`held_out`). ``scheduler``: a Dask scheduler's address
    (``tcp://HOST:PORT``, the cluster ``mmctrl sweep --scheduler`` uses): the training runs
    (``workers`` trials x ``train`` samples at a time) and the held-out sweeps run there;
    a run whose worker dies is submitted again, then scored as failed (:data:`DASK_RETRIES`).
    ``force``: overwrite files in ``out`` that mmctrl did not write (as ``run --force``;
    :class:`mmctrl.outputs.OutputFolder`); links and special files are refused regardless.
    """
    import optuna

    from ..outputs import OutputFolder, check_folder, check_inside, input_files

    obj = objective if isinstance(objective, Objective) else parse_objective(objective)
    dists = normalise_vary(vary or {})
    names = list(controllers)
    if not names:
        raise TuneError("--controllers: expected at least one controller")
    if len(set(names)) != len(names):
        raise TuneError(f"--controllers: each name once, got {', '.join(names)}")
    spaces = {name: _space(name) for name in names}
    for name in names:
        scenario.controller_params(name)  # the controller must be in the scenario
    _check_sizes(trials=trials, train=train, workers=workers, test=test, seed=seed)
    if test and not dists:
        raise TuneError("--test needs --vary: held-out samples are drawn from its distributions")
    samples = plan_samples(scenario, dists, train, seed) if dists else [{}]
    out = Path(out)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with OutputFolder(out, force=force, inputs=input_files(scenario.source)) as folder:
        inputs = input_files(scenario.source)
        for sub, files in tune_outputs(figures, test).items():  # refused before any trial
            if not sub:
                folder.plan(files)
            else:
                check_folder(folder.subfolder(sub), files, force=force, inputs=inputs)
        for sidecar in ("-journal", "-wal", "-shm"):  # SQLite's own files beside the study
            check_inside(out, f"study.db{sidecar}")
        folder.claim()  # listed before they exist: a killed tuning resumes
        _check_spec(out, _spec(scenario, obj, dists, train, seed))
        storage = _open_storage(optuna, out / "study.db", spaces, len(samples))
        evaluator = _Evaluator(workers, scheduler)
        try:
            studies = {
                name: _tune_one(
                    optuna,
                    storage,
                    scenario,
                    name,
                    spaces[name],
                    samples,
                    obj,
                    trials,
                    seed,
                    evaluator,
                    progress,
                )
                for name in names
            }
        finally:
            evaluator.close()
        heldout = None
        if test:
            best = {name: _selected(study)[0] for name, study in studies.items()}
            heldout = held_out(
                scenario,
                best,
                dists,
                test,
                seed + 1,
                obj,
                out,
                workers,
                scheduler=scheduler,
                force=force,
            )
        return _write_outputs(
            out, scenario, obj, studies, spaces, len(samples), figures, heldout, folder
        )


#: the tables of Optuna's RDB schema a study.db must hold (Optuna 3.2 and later)
_TABLES = frozenset(
    {
        "studies",
        "study_directions",
        "study_user_attributes",
        "study_system_attributes",
        "trials",
        "trial_user_attributes",
        "trial_system_attributes",
        "trial_params",
        "trial_values",
        "trial_intermediate_values",
        "version_info",
        "alembic_version",
    }
)
#: trial states Optuna stores
_STATES = ("RUNNING", "COMPLETE", "PRUNED", "FAIL", "WAITING")


def check_study_db(
    path: str | os.PathLike[str], spaces: Mapping[str, Mapping[str, Tunable]], runs: int
) -> None:
    """Check an existing ``study.db`` before Optuna opens it; TuneError (one line naming the
    file and the problem) if it is not an SQLite database of Optuna's tables, holds more
    than :data:`mmctrl.limits.MAX_TRIALS` trials, or, in a study of ``spaces`` (controller
    -> its tunable gains), a trial state, parameter (name, value, range), objective or
    attribute mmctrl does not write (``runs``: the training runs per trial). The schema
    version is checked by :func:`_open_storage`.

    ``path``: the file (nothing to check when it does not exist).
    """
    import sqlite3
    from urllib.parse import quote

    where = Path(path)
    if not where.exists():
        return
    if not where.is_file():
        raise TuneError(f"{where}: not a regular file; choose another --out")
    try:
        with where.open("rb") as f:
            header = f.read(16)
    except OSError as exc:
        raise TuneError(f"{where}: cannot read ({exc.strerror or exc})") from None
    if header != b"SQLite format 3\x00":
        raise TuneError(f"{where}: not an SQLite database; choose another --out")
    uri = f"file:{quote(str(where.resolve()))}?mode=ro"
    try:
        con = sqlite3.connect(uri, uri=True, timeout=60)
    except sqlite3.Error as exc:
        raise TuneError(f"{where}: cannot open ({one_line(str(exc))})") from None
    try:
        _check_study_rows(con, where, spaces, runs)
    except sqlite3.Error as exc:
        raise TuneError(
            f"{where}: a damaged or truncated database ({one_line(str(exc))}); choose another --out"
        ) from None
    finally:
        con.close()


def _check_study_rows(
    con: Any, where: Path, spaces: Mapping[str, Mapping[str, Tunable]], runs: int
) -> None:
    """The checks of :func:`check_study_db` on the open database ``con``."""
    (check,) = con.execute("PRAGMA quick_check(1)").fetchone()
    if check != "ok":
        raise TuneError(
            f"{where}: a damaged database ({one_line(str(check))}); choose another --out"
        )
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    missing = sorted(_TABLES - tables)
    if missing:
        raise TuneError(
            f"{where}: not an Optuna study database (no table {missing[0]!r}); choose another --out"
        )
    (count,) = con.execute("SELECT COUNT(*) FROM trials").fetchone()
    if count > MAX_TRIALS:
        raise TuneError(
            f"{where}: holds {count} trials, over the limit of {MAX_TRIALS} "
            "(mmctrl.limits.MAX_TRIALS); choose another --out"
        )
    studies = {
        name: sid
        for sid, name in con.execute("SELECT study_id, study_name FROM studies")
        if name in spaces
    }
    for name, sid in studies.items():
        space = spaces[name]
        at = f"{where}: study {name!r}"
        for key, value in con.execute(
            "SELECT key, value_json FROM study_user_attributes WHERE study_id = ?", (sid,)
        ):
            _check_attr(at, key, value, runs)
        for number, state, key, value in con.execute(
            "SELECT t.number, t.state, p.param_name, p.param_value FROM trials t "
            "LEFT JOIN trial_params p ON p.trial_id = t.trial_id WHERE t.study_id = ?",
            (sid,),
        ):
            trial = f"{at}, trial {number}"
            if state not in _STATES:
                raise TuneError(f"{trial}: unknown state {state!r}")
            if key is None:
                continue
            gain = space.get(key)
            if gain is None:
                known = ", ".join(repr(k) for k in space)
                raise TuneError(
                    f"{trial}: unknown parameter {one_line(repr(key))[:80]}; "
                    f"{name}'s tunable gains: {known}"
                )
            if not _in_range(value, gain.low, gain.high):
                raise TuneError(
                    f"{trial}: parameter {key} = {value!r} is not a number in "
                    f"[{gain.low:g}, {gain.high:g}]"
                )
        for number, value, kind in con.execute(
            "SELECT t.number, v.value, v.value_type FROM trials t "
            "JOIN trial_values v ON v.trial_id = t.trial_id WHERE t.study_id = ?",
            (sid,),
        ):
            if kind != "FINITE" or not _in_range(value, -math.inf, math.inf):
                shown = value if kind == "FINITE" else kind
                raise TuneError(f"{at}, trial {number}: objective {shown!r} is not finite")
        for number, key, value in con.execute(
            "SELECT t.number, a.key, a.value_json FROM trials t "
            "JOIN trial_user_attributes a ON a.trial_id = t.trial_id WHERE t.study_id = ?",
            (sid,),
        ):
            _check_attr(f"{at}, trial {number}", key, value, runs)


def _in_range(value: Any, low: float, high: float) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(value)
        and low <= value <= high
    )


#: the user attributes mmctrl stores: on a study (the shipped gains' place) and on a trial
_ATTRS = ("runs", "default_objective", "default_failed", "failed_runs")


def _check_attr(where: str, key: Any, text: Any, runs: int) -> None:
    """One stored user attribute (``key``, its JSON ``text``) as mmctrl writes it: the
    objective a finite number or null, a count of failed runs an integer in [0, runs]."""
    if key not in _ATTRS:
        raise TuneError(f"{where}: unknown attribute {one_line(repr(key))[:80]}")
    try:
        value = json.loads(text) if isinstance(text, str) else text
    except ValueError:
        value = text
    if key == "default_objective":
        ok = value is None or _in_range(value, -math.inf, math.inf)
        want = "a finite number or null"
    elif key == "runs":
        ok = value == runs and isinstance(value, int) and not isinstance(value, bool)
        want = f"{runs} (the training samples)"
    else:
        ok = isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= runs
        want = f"an integer in [0, {runs}]"
    if not ok:
        raise TuneError(f"{where}: {key} = {one_line(repr(value))[:80]}, expected {want}")


def _open_storage(
    optuna: Any, path: Path, spaces: Mapping[str, Mapping[str, Tunable]], runs: int
) -> Any:
    """Optuna's storage on ``path`` (created if missing), after :func:`check_study_db` and
    a check that its schema is the one this Optuna writes (no upgrade, no table created in
    a file that has them not)."""
    exists = path.exists()
    check_study_db(path, spaces, runs)
    try:
        storage = optuna.storages.RDBStorage(
            f"sqlite:///{path.resolve()}",
            engine_kwargs={"connect_args": {"timeout": 60}},
            skip_compatibility_check=exists,
            skip_table_creation=exists,
        )
        if exists:
            version, head = storage.get_current_version(), storage.get_head_version()
            if version != head:
                raise TuneError(
                    f"{path}: Optuna schema {one_line(str(version))[:40]!r}, this Optuna "
                    f"({optuna.__version__}) reads {head!r}; choose another --out"
                )
    except TuneError:
        raise
    except Exception as exc:  # sqlalchemy's errors on a database the checks let through
        raise TuneError(
            f"{path}: not a study Optuna can open ({type(exc).__name__}: "
            f"{one_line(str(exc))[:200]}); choose another --out"
        ) from None
    return storage


def _tune_one(
    optuna: Any,
    storage: Any,
    scenario: Scenario,
    name: str,
    space: Mapping[str, Tunable],
    samples: Sequence[Mapping[str, Any]],
    objective: Objective,
    trials: int,
    seed: int,
    evaluator: _Evaluator,
    progress: Callable[[str, int, str], None] | None,
) -> Any:
    """One controller's study, run until it holds ``trials`` told trials (``COMPLETE``:
    every run finished; ``PRUNED``: a run failed)."""
    from optuna.trial import TrialState

    study = optuna.create_study(
        study_name=name, storage=storage, direction="minimize", load_if_exists=True
    )
    study_id = storage.get_study_id_from_name(study.study_name)
    if "runs" not in study.user_attrs:
        study.set_user_attr("runs", len(samples))
    if "default_objective" not in study.user_attrs:
        tasks = _tasks(scenario, name, samples, {})
        rows = evaluator.rows(tasks, [f"{name}:default:{t.sample}" for t in tasks])
        place = _rank(objective, rows)
        study.set_user_attr("default_failed", place.failed)
        study.set_user_attr("default_objective", place.objective)
    startup = max(1, min(10, trials // 3))
    kill = os.environ.get(_TEST_KILL, "")
    told = (TrialState.COMPLETE, TrialState.PRUNED)

    def evaluate(batch: Sequence[Any]) -> None:
        tasks, tags = [], []
        for trial in batch:
            for t in _tasks(scenario, name, samples, trial.params):
                tasks.append(t)
                tags.append(f"{name}:{trial.number}:{t.sample}")
        rows = evaluator.rows(tasks, tags)
        k = len(samples)
        for j, trial in enumerate(batch):  # told in trial order
            place = _rank(objective, rows[j * k : (j + 1) * k])
            trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
            storage.set_trial_user_attr(trial_id, "failed_runs", place.failed)
            if not place.failed:
                study.tell(trial.number, place.objective)
            else:  # ranked after every complete trial, by TPE too
                if place.objective is not None:
                    storage.set_trial_intermediate_value(
                        trial_id, place.runs - place.failed, place.objective
                    )
                study.tell(trial.number, state=TrialState.PRUNED)
            if progress is not None:
                progress(name, trial.number, str(_best(study)[1]))

    # trials asked but never told (a killed run): evaluated now, under their own numbers
    orphans = []
    for frozen in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if set(frozen.params) == set(space):
            orphans.append(frozen)
        else:  # killed while its parameters were stored: never evaluated, never counted
            study.tell(frozen.number, state=TrialState.FAIL)
    if orphans:
        evaluate(orphans)
    while True:
        done = len(study.get_trials(deepcopy=False, states=told))
        if done >= trials:
            break
        batch = []
        for _ in range(min(evaluator.workers, trials - done)):
            # the trial's index among those that count (not the ones a kill failed), so a
            # resumed tuning seeds each trial as one never interrupted would
            index = len(study.get_trials(deepcopy=False, states=(*told, TrialState.RUNNING)))
            study.sampler = optuna.samplers.TPESampler(
                seed=_seed(seed, _name_key(name), index), n_startup_trials=startup
            )
            trial = study.ask()
            hook = kill.split(":")
            stop = len(hook) in (2, 3) and hook[:2] == [name, str(trial.number)]
            for i, (key, gain) in enumerate(space.items()):
                if stop and len(hook) == 3 and hook[2] == str(i):
                    os.kill(os.getpid(), signal.SIGKILL)  # test hook: killed mid-ask
                trial.suggest_float(key, gain.low, gain.high, log=gain.log)
            batch.append(trial)
            if stop and len(hook) == 2:
                os.kill(os.getpid(), signal.SIGKILL)  # test hook: a killed tuning
        evaluate(batch)
    return study


# ------------------------------------------------------------------ gains files


def load_gains(path: str | os.PathLike[str]) -> dict[str, dict[str, float]]:
    """The gains of a ``best.toml`` (``[controllers.NAME]`` tables of numbers): controller ->
    gain -> value. A file that is missing, not TOML, or holds anything else raises
    TuneError naming the file and the key.

    ``path``: the file (as ``mmctrl tune`` writes it, or written by hand).
    """
    from ..limits import load_user_toml  # bounded, regular files only

    where = Path(path)
    table = load_user_toml(where, f"--gains {where}", error=TuneError, invalid="not TOML")
    extra = sorted(set(table) - {"controllers"})
    if extra or not isinstance(table.get("controllers"), dict) or not table["controllers"]:
        what = f"unknown key {extra[0]!r}" if extra else "no [controllers.NAME] table"
        raise TuneError(f"--gains {where}: {what}; expected [controllers.NAME] tables of gains")
    out: dict[str, dict[str, float]] = {}
    for name, gains in table["controllers"].items():
        if not isinstance(gains, dict):
            raise TuneError(f"--gains {where}: controllers.{name}: expected a table of gains")
        for key, value in gains.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TuneError(
                    f"--gains {where}: controllers.{name}.{key}: expected a number, "
                    f"got {shown(value)}"
                )
        out[str(name)] = {str(k): float(v) for k, v in gains.items()}
    return out


def apply_gains(
    scenario: Scenario, gains: Mapping[str, Mapping[str, float]], origin: str = "best.toml"
) -> Scenario:
    """``scenario`` with ``gains`` (controller -> gain -> value) merged, each checked as a
    ``--set controllers.NAME.KEY=VALUE`` would be (errors name ``origin``)."""
    for name, values in gains.items():
        for key, value in values.items():
            scenario = scenario.with_value(f"controllers.{name}.{key}", value, origin=origin)
    return scenario


# ------------------------------------------------------------------ held out


def held_out(
    scenario: Scenario,
    best: Mapping[str, Mapping[str, float]],
    vary: Mapping[str, Distribution],
    samples: int,
    seed: int,
    objective: Objective,
    out: Path,
    workers: int,
    scheduler: str | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """The tuned and the shipped gains on ``samples`` fresh samples, compared pair by pair.

    Two sweeps (:func:`mmctrl.studies.sweep.run_sweep`, resumable) in ``out/heldout-tuned`` (the
    scenario with ``best`` merged) and ``out/heldout-default`` (as given), drawn from
    ``vary`` with ``seed`` (the tuning's seed + 1, so the draws are independent of the
    training samples), on ``workers`` local processes or the Dask cluster at
    ``scheduler``. Per controller: the mean
    ``objective`` of each over its finished runs with the number of failed runs, and the
    paired comparison of the per-sample objectives on the samples where both finished (the
    verdict names the failed runs) (Wilcoxon signed-rank, bootstrap interval; the sweep's
    :func:`~mmctrl.studies.sweep.report.compare_paired`). ``force``: the sweeps' (a file there
    mmctrl did not write).
    """
    from .sweep import run_sweep
    from .sweep.report import compare_paired

    names = list(best)
    tuned = apply_gains(scenario, best)
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for label, variant in (("tuned", tuned), ("default", scenario)):
        result = run_sweep(
            variant,
            vary,
            samples,
            names,
            workers=None if scheduler else workers,
            scheduler=scheduler,
            out=out / f"heldout-{label}",
            seed=seed,
            progress=False,
            overwrite=True,
            figures=False,
            force=force,
        )
        rows = sorted(result.rows, key=lambda r: int(r["sample"]))
        runs[label] = {n: [r for r in rows if r["controller"] == n] for n in names}
    controllers: dict[str, Any] = {}
    for name in names:
        a, b = (runs[label][name] for label in ("tuned", "default"))
        mine, shipped = _rank(objective, a), _rank(objective, b)
        pairs = [(_score(objective, x), _score(objective, y)) for x, y in zip(a, b, strict=True)]
        diffs = [x - y for x, y in pairs if x is not None and y is not None]
        comparison = compare_paired(
            f"{name} tuned", f"{name} default", "objective", diffs, seed=seed
        )
        if mine.failed or shipped.failed:
            comparison["verdict"] += (
                f"; failed runs (not compared): tuned {mine.failed} of {samples}, "
                f"default {shipped.failed} of {samples}"
            )
        controllers[name] = {
            "tuned_objective": mine.objective,
            "tuned_failed_runs": mine.failed,
            "default_objective": shipped.objective,
            "default_failed_runs": shipped.failed,
            "comparison": comparison,
        }
    return {"samples": samples, "seed": seed, "controllers": controllers}


# ------------------------------------------------------------------ outputs


def _place(study: Any, trial: Any) -> Ranked:
    """A told trial's place in the ranking (:class:`Ranked`)."""
    from optuna.trial import TrialState

    runs = int(study.user_attrs.get("runs", 0))
    failed = int(trial.user_attrs.get("failed_runs", 0))
    if trial.state == TrialState.COMPLETE and not failed:
        return Ranked(0, float(trial.value), runs)
    value = None if trial.value is None else float(trial.value)
    return Ranked(max(failed, 1), value, runs)


def _best(study: Any) -> tuple[dict[str, float], Ranked, list[float | None]]:
    """The best told trial's gains and place, and each told trial's objective in trial order
    (None for a trial with a failed run). The best: the lowest :class:`Ranked`, then the
    lowest trial number."""
    from optuna.trial import TrialState

    told = sorted(
        study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)),
        key=lambda t: t.number,
    )
    places = [_place(study, t) for t in told]
    curve = [p.objective if not p.failed else None for p in places]
    best, place = min(zip(told, places), key=lambda tp: (tp[1], tp[0].number))
    return {k: float(v) for k, v in best.params.items()}, place, curve


def _default_place(study: Any) -> Ranked:
    value = study.user_attrs["default_objective"]
    runs = int(study.user_attrs.get("runs", 0))
    return Ranked(
        int(study.user_attrs.get("default_failed", 0)),
        None if value is None else float(value),
        runs,
    )


def _selected(study: Any) -> tuple[dict[str, float], Ranked, bool]:
    """The gains the tuning selects: the best trial's, or the shipped gains (``{}``) when
    they rank no lower on the same training samples (the shipped gains are a candidate like
    any trial, for every controller alike; :class:`Ranked`: fewer failed runs, then the
    lower mean objective); with their place and whether the shipped gains were kept."""
    params, place, _ = _best(study)
    default = _default_place(study)
    if not place < default:
        return {}, default, True
    return params, place, False


def best_toml(best: Mapping[str, Mapping[str, float]]) -> str:
    """The TOML fragment of the best gains: one ``[controllers.NAME]`` table each.

    ``best``: controller -> gain -> value (floats written exactly, ``repr``; every name
    written as a TOML key, quoted unless it is a bare key, so no name can add a table).
    """
    parts = ["# best gains found by mmctrl tune (merge into a scenario, or --set each)"]
    for name, gains in best.items():
        parts.append(f"\n[controllers.{_toml_key_text(name)}]")
        if not gains:
            parts.append("# the shipped gains ranked no lower than every trial: kept as they are")
        for k, v in gains.items():
            value = float(v)
            if not math.isfinite(value):
                raise TuneError(f"best.toml: {name}.{k} = {value!r} is not a finite number")
            parts.append(f"{_toml_key_text(k)} = {value!r}")
    return "\n".join(parts) + "\n"


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key_text(key: str) -> str:
    """``key`` as a TOML key: bare when it may be, else a basic string with ``"``, ``\\``
    and every control character escaped (TOML 1.0, section Keys)."""
    if _BARE_KEY.fullmatch(key):
        return key
    out = []
    for ch in key:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        elif 0xD800 <= ord(ch) <= 0xDFFF:  # a lone surrogate: not text TOML can hold
            raise TuneError(f"best.toml: the key {key!r} is not valid text")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _write_outputs(
    out: Path,
    scenario: Scenario,
    objective: Objective,
    studies: Mapping[str, Any],
    spaces: Mapping[str, Mapping[str, Tunable]],
    train: int,
    figures: bool,
    heldout: dict[str, Any] | None = None,
    folder: Any = None,
) -> TuneResult:
    from ..outputs import atomic_write_text, json_text

    controllers: dict[str, Any] = {}
    curves: dict[str, list[float | None]] = {}
    best: dict[str, dict[str, float]] = {}
    for name, study in studies.items():
        _, _, values = _best(study)
        params, place, kept = _selected(study)
        unknown = sorted(set(params) - set(spaces[name]))
        if unknown:  # check_study_db refuses them; never written into best.toml
            raise TuneError(
                f"{out / 'study.db'}: study {name!r}: unknown parameter "
                f"{one_line(repr(unknown[0]))[:80]}"
            )
        default = _default_place(study)
        best[name] = params
        curves[name] = values
        controllers[name] = {
            "best_params": params,
            "best_objective": place.objective,
            "best_failed_runs": place.failed,
            "default_objective": default.objective,
            "default_failed_runs": default.failed,
            "trials": len(values),
            "failed_trials": sum(v is None for v in values),
            "shipped_kept": kept,
        }
    summary = {
        "scenario": scenario.name,
        "objective": objective.text,
        "train": train,
        "controllers": controllers,
    }
    if heldout is not None:
        summary["heldout"] = heldout
    if folder is not None:
        folder.begin(keep=("tune.json",))  # the previous summary, report, figure go first
    files = {"study.db": out / "study.db", "tune.json": out / "tune.json"}
    files["best.toml"] = atomic_write_text(out / "best.toml", best_toml(best))
    files["summary.json"] = atomic_write_text(out / "summary.json", json_text(summary))
    if figures:
        files["figures/tuning_curve.png"] = _curve_figure(curves, objective, out / "figures")
    files.update(_write_report(out, summary, spaces, files.get("figures/tuning_curve.png")))
    if folder is not None:
        for path in files.values():
            folder.wrote(path)
        folder.finish()
    return TuneResult(out, summary, files, curves)


def _curve_figure(
    curves: Mapping[str, list[float | None]], objective: Objective, folder: Path
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..outputs import atomic_path

    folder.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    positive = True
    for name, values in curves.items():
        running, best = [], math.inf
        for v in values:  # a trial with a failed run (None) ranks after every finished one
            if v is not None:
                best = min(best, v)
            running.append(best if math.isfinite(best) else math.nan)
        positive = positive and all(not v <= 0 for v in running)
        ax.step(range(1, len(running) + 1), running, where="post", label=name)
    if positive:
        ax.set_yscale("log")
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # trials are whole numbers
    ax.set_xlabel("trial")
    ax.set_ylabel(f"best objective ({objective.text})")
    ax.set_title("Tuning curves")
    ax.legend()
    ax.grid(True, alpha=0.3)
    path = folder / "tuning_curve.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _write_report(
    out: Path,
    summary: Mapping[str, Any],
    spaces: Mapping[str, Mapping[str, Tunable]],
    figure: Path | None,
) -> dict[str, Path]:
    from ..outputs import atomic_write_text
    from ..reports import document
    from .sweep.report import report_opening

    runs = int(summary["train"])
    doc: list[document.Block] = report_opening(
        f"Tuning: {summary['scenario']}",
        "Objective ",
        str(summary["objective"]),
        f", the mean over {summary['train']} training sample(s). A run that diverged, "
        "tipped over or failed has no objective: a trial with one ranks after every trial "
        "whose runs all finished (then by its failed runs and the mean over its finished ones).",
    )
    doc += [
        document.Heading(2, "Best against default gains"),
        document.Table(
            [["controller", "trials", "default objective", "best objective", "selected"]]
            + [
                [
                    name,
                    str(c["trials"]),
                    objective_text(c["default_objective"], c["default_failed_runs"], runs),
                    objective_text(c["best_objective"], c["best_failed_runs"], runs),
                    "shipped gains" if c.get("shipped_kept") else "best trial",
                ]
                for name, c in summary["controllers"].items()
            ]
        ),
        document.Heading(2, "Tuned gains"),
        document.Table(
            [["controller", "gain", "tuned", "searched"]]
            + [
                [
                    name,
                    key,
                    f"{value:.6g}",
                    f"{spaces[name][key].low:g} to {spaces[name][key].high:g} "
                    f"({spaces[name][key].scale})",
                ]
                for name, c in summary["controllers"].items()
                for key, value in c["best_params"].items()
            ]
        ),
    ]
    heldout = summary.get("heldout")
    if heldout is not None:
        doc += [
            document.Heading(2, "Held out"),
            document.Paragraph(
                f"{heldout['samples']} fresh samples (seed {heldout['seed']}), the tuned and "
                "the shipped gains on each (folders heldout-tuned and heldout-default)."
            ),
            document.Table(
                [["controller", "default objective", "tuned objective", "paired comparison"]]
                + [
                    [
                        name,
                        objective_text(
                            c["default_objective"], c["default_failed_runs"], heldout["samples"]
                        ),
                        objective_text(
                            c["tuned_objective"], c["tuned_failed_runs"], heldout["samples"]
                        ),
                        str(c["comparison"]["verdict"]),
                    ]
                    for name, c in heldout["controllers"].items()
                ]
            ),
        ]
    if figure is not None:
        doc.append(
            document.Figure("best objective against trials", figure, "figures/tuning_curve.png")
        )
    files = {"report.html": atomic_write_text(out / "report.html", document.render_html(doc))}
    files["report.md"] = atomic_write_text(out / "report.md", document.render_markdown(doc))
    return files
