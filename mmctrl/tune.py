"""Tuning controllers' gains on a randomised scenario with Optuna (``mmctrl tune``).

Each controller's tunable gains, their ranges and scales are declared once, on the fields
of its parameters (``tunable=(low, high, "log")``, :func:`tunable_gains`), and listed in
docs/tuning.md. One controller is one Optuna study: a TPE sampler searches those gains to
minimise the **objective**, an expression of the metrics (:func:`parse_objective`, e.g.
``sse_position + 0.001 * effort``) averaged over ``train`` samples of the scenario drawn by
the sweep's planner (:func:`mmctrl.sweep.plan_samples` with ``--vary``; the same samples for
every controller). Without ``--vary`` the scenario itself is the one training sample.

Penalty: a training run that diverged or failed counts :data:`PENALTY` (1e9) as its
objective, and so does a non-finite objective; so a trial with one diverged sample out of
``K`` scores at least ``1e9 / K``, worse than any trial whose runs all finished (for an
objective below 1e9). ``default_objective`` is the shipped gains (the scenario as given)
on the same training samples, scored the same way.

Reproducible and resumable: the study lives in ``DIR/study.db`` (SQLite through Optuna's
RDB storage: every ask and tell is one transaction, so a process killed at any instant,
SIGKILL included, leaves the database consistent, and SQLite's locks let other processes
read it). Trials are asked ``workers`` at a time, the sampler seeded afresh for each
from (seed, controller, trial number), and told in trial order, so the same command (the
same ``workers``) gives the same trials and best gains. A trial asked but never told (the process
was killed) is found on the next run with its parameters and evaluated then, under its
own number: no trial is lost, and none is asked twice (a trial killed before all its
parameters were stored is marked failed and never counted). With one worker a resumed
tuning is the same as one never interrupted; with more, the trials asked after the kill
may differ (the killed batch's trials are told later than they would have been).
Running the command again with more trials extends it.

Files in ``DIR``: ``study.db``, ``tune.json`` (the spec: a folder holding another spec is
refused), ``best.toml`` (the best gains as ``[controllers.NAME]`` tables, accepted by a
scenario and, one ``KEY=VALUE`` at a time, by ``--set``), ``summary.json``, ``report.md``,
``report.html`` and ``figures/tuning_curve.png``; with ``test``, the held-out sweeps
``heldout-tuned`` and ``heldout-default`` (:func:`held_out`).

Test hook: ``MMCTRL_TUNE_TEST_KILL=CONTROLLER:TRIAL`` makes the tuner kill itself with
SIGKILL once that trial is asked (for the tests of resuming only).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import os
import signal
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .controllers import CONTROLLERS
from .controllers._params import Tunable, tunable_gains
from .errors import MmctrlError, ParameterError
from .scenario import Scenario
from .sweep.distributions import Distribution
from .sweep.engines import SweepTask, one_line, run_task
from .sweep.plan import normalise_vary, plan_samples
from .sweep.spec import table_hash
from .sweep.table import METRICS

__all__ = [
    "DASK_RETRIES",
    "PENALTY",
    "Objective",
    "apply_gains",
    "held_out",
    "load_gains",
    "TuneError",
    "TuneResult",
    "parse_objective",
    "run_tune",
    "tunable_gains",
    "tunable_table",
]

#: the objective of a training run that diverged or failed (and of a non-finite objective)
PENALTY = 1e9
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
    (:data:`mmctrl.sweep.METRICS`: ``sse_position``, ``sse_velocity``, ``effort``,
    ``final_position_error`` and the readings ``sse_velocity_ref``, ``sse_position_base``,
    ``sse_total``), numbers,
    ``+ - * /``, unary minus and parentheses. Anything else (a function call, an attribute,
    another name, ``**``) raises ParameterError naming it. Parsed with :mod:`ast` and walked
    against that whitelist; never evaluated by Python. A division by zero gives infinity
    (then :data:`PENALTY`).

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


def _score(objective: Objective, row: Mapping[str, Any]) -> float:
    """One training run's objective: :data:`PENALTY` if it did not finish ok."""
    if row.get("status") != "ok" or any(row.get(k) is None for k in objective.names):
        return PENALTY
    value = objective({k: float(row[k]) for k in objective.names})
    return value if math.isfinite(value) else PENALTY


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
    curves: dict[str, list[float]]  #: per controller, each completed trial's objective


def _seed(*parts: int) -> int:
    import numpy as np

    return int(np.random.SeedSequence(list(parts)).generate_state(1)[0])


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode())


#: a training run whose Dask worker died under it (KilledWorker) is submitted again this
#: many times before it is recorded as a failed run (scored :data:`PENALTY`)
DASK_RETRIES = 1


def _remote_row(task: SweepTask, tag: str) -> dict[str, Any]:
    """One training run on a Dask worker (:func:`~mmctrl.sweep.engines.run_task`).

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


def _mean_scores(objective: Objective, rows: Sequence[Mapping[str, Any]]) -> tuple[float, int]:
    scores = [_score(objective, r) for r in rows]
    return sum(scores) / len(scores), sum(r.get("status") != "ok" for r in rows)


def _spec(
    scenario: Scenario,
    objective: Objective,
    vary: Mapping[str, Distribution],
    train: int,
    seed: int,
) -> dict[str, Any]:
    return {
        "version": 1,
        "scenario": scenario.name,
        "scenario_sha256": table_hash(scenario.table),
        "objective": objective.text,
        "vary": {k: str(d) for k, d in vary.items()},
        "train": train,
        "seed": seed,
        "penalty": PENALTY,
    }


def _check_spec(out: Path, spec: Mapping[str, Any]) -> None:
    from .outputs import atomic_write_text

    path = out / "tune.json"
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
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
        atomic_write_text(path, json.dumps(spec, indent=2) + "\n")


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
    progress: Callable[[str, int, float], None] | None = None,
    figures: bool = True,
    test: int = 0,
    scheduler: str | None = None,
) -> TuneResult:
    """Tune each of ``controllers`` on ``scenario`` for ``trials`` completed trials.

    ``objective``: an expression of the metrics (:func:`parse_objective`); ``vary``: key ->
    distribution (as ``mmctrl sweep --vary``) randomising the ``train`` training samples,
    drawn with ``seed`` (:func:`mmctrl.sweep.plan_samples`); ``seed`` also seeds each
    controller's sampler. ``workers``: trials evaluated at a time, on that many local
    processes (1: in this process). ``out``: the folder of the study and its outputs; the
    same call resumes an interrupted tuning, a larger ``trials`` extends it.
    ``progress(controller, trial, best)`` is called after each told trial; ``figures``:
    also write the tuning-curve figure. ``test``: held-out samples (0: none), drawn from
    ``vary`` with ``seed + 1`` (:func:`held_out`). ``scheduler``: a Dask scheduler's address
    (``tcp://HOST:PORT``, the cluster ``mmctrl sweep --scheduler`` uses): the training runs
    (``workers`` trials x ``train`` samples at a time) and the held-out sweeps run there;
    a run whose worker dies is submitted again, then scored as failed (:data:`DASK_RETRIES`).
    """
    import optuna

    from .outputs import folder_lock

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
    checks = (
        ("trials", trials, 1),
        ("train", train, 1),
        ("workers", workers, 1),
        ("test", test, 0),
    )
    for label, value, low in checks:
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise TuneError(f"--{label} must be an integer >= {low}, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise TuneError(f"--seed must be an integer >= 0, got {seed!r}")
    if test and not dists:
        raise TuneError("--test needs --vary: held-out samples are drawn from its distributions")
    samples = plan_samples(scenario, dists, train, seed) if dists else [{}]
    out = Path(out)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with folder_lock(out):
        _check_spec(out, _spec(scenario, obj, dists, train, seed))
        storage = optuna.storages.RDBStorage(
            f"sqlite:///{out.resolve() / 'study.db'}",
            engine_kwargs={"connect_args": {"timeout": 60}},
        )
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
                scenario, best, dists, test, seed + 1, obj, out, workers, scheduler=scheduler
            )
        return _write_outputs(out, scenario, obj, studies, spaces, len(samples), figures, heldout)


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
    progress: Callable[[str, int, float], None] | None,
) -> Any:
    """One controller's study, run until it holds ``trials`` completed trials."""
    from optuna.distributions import FloatDistribution
    from optuna.trial import TrialState

    study = optuna.create_study(
        study_name=name, storage=storage, direction="minimize", load_if_exists=True
    )
    if "default_objective" not in study.user_attrs:
        tasks = _tasks(scenario, name, samples, {})
        rows = evaluator.rows(tasks, [f"{name}:default:{t.sample}" for t in tasks])
        value, bad = _mean_scores(objective, rows)
        study.set_user_attr("default_objective", value)
        study.set_user_attr("default_failed", bad)
    dists = {k: FloatDistribution(t.low, t.high, log=t.log) for k, t in space.items()}
    startup = max(1, min(10, trials // 3))
    kill = os.environ.get(_TEST_KILL, "")

    study_id = storage.get_study_id_from_name(study.study_name)

    def evaluate(batch: Sequence[Any]) -> None:
        tasks, tags = [], []
        for trial in batch:
            for t in _tasks(scenario, name, samples, trial.params):
                tasks.append(t)
                tags.append(f"{name}:{trial.number}:{t.sample}")
        rows = evaluator.rows(tasks, tags)
        k = len(samples)
        for j, trial in enumerate(batch):  # told in trial order
            value, bad = _mean_scores(objective, rows[j * k : (j + 1) * k])
            trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
            storage.set_trial_user_attr(trial_id, "failed_runs", bad)
            study.tell(trial.number, value)
            if progress is not None:
                progress(name, trial.number, study.best_value)

    # trials asked but never told (a killed run): evaluated now, under their own numbers
    orphans = []
    for frozen in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        if set(frozen.params) == set(dists):
            orphans.append(frozen)
        else:  # killed while its parameters were stored: never evaluated, never counted
            study.tell(frozen.number, state=TrialState.FAIL)
    if orphans:
        evaluate(orphans)
    while True:
        done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
        if done >= trials:
            break
        batch = []
        for _ in range(min(evaluator.workers, trials - done)):
            number = len(study.get_trials(deepcopy=False))  # the number the next ask gets
            study.sampler = optuna.samplers.TPESampler(
                seed=_seed(seed, _name_key(name), number), n_startup_trials=startup
            )
            trial = study.ask(dists)
            batch.append(trial)
            if kill == f"{name}:{trial.number}":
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
    import tomllib

    where = Path(path)
    try:
        table = tomllib.loads(where.read_text(encoding="utf-8"))
    except OSError as exc:
        raise TuneError(f"--gains {where}: cannot read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise TuneError(f"--gains {where}: not TOML ({one_line(str(exc))})") from None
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
                    f"--gains {where}: controllers.{name}.{key}: expected a number, got {value!r}"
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
) -> dict[str, Any]:
    """The tuned and the shipped gains on ``samples`` fresh samples, compared pair by pair.

    Two sweeps (:func:`mmctrl.sweep.run_sweep`, resumable) in ``out/heldout-tuned`` (the
    scenario with ``best`` merged) and ``out/heldout-default`` (as given), drawn from
    ``vary`` with ``seed`` (the tuning's seed + 1, so the draws are independent of the
    training samples), on ``workers`` local processes or the Dask cluster at
    ``scheduler``. Per controller: the mean
    ``objective`` of each (failed runs scored :data:`PENALTY`) and the paired comparison
    of the per-sample objectives (Wilcoxon signed-rank, bootstrap interval; the sweep's
    :func:`~mmctrl.sweep.report.compare_paired`).
    """
    from .sweep import run_sweep
    from .sweep.report import compare_paired

    names = list(best)
    tuned = apply_gains(scenario, best)
    scores: dict[str, dict[str, list[float]]] = {}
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
        )
        rows = sorted(result.rows, key=lambda r: int(r["sample"]))
        scores[label] = {
            n: [_score(objective, r) for r in rows if r["controller"] == n] for n in names
        }
    controllers: dict[str, Any] = {}
    for name in names:
        a, b = scores["tuned"][name], scores["default"][name]
        diffs = [x - y for x, y in zip(a, b, strict=True)]
        controllers[name] = {
            "tuned_objective": sum(a) / len(a),
            "default_objective": sum(b) / len(b),
            "comparison": compare_paired(
                f"{name} tuned", f"{name} default", "objective", diffs, seed=seed
            ),
        }
    return {"samples": samples, "seed": seed, "controllers": controllers}


# ------------------------------------------------------------------ outputs


def _best(study: Any) -> tuple[dict[str, float], float, list[float]]:
    from optuna.trial import TrialState

    complete = sorted(
        study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number
    )
    values = [float(t.value) for t in complete]
    best = min(complete, key=lambda t: (t.value, t.number))
    return {k: float(v) for k, v in best.params.items()}, float(best.value), values


def _selected(study: Any) -> tuple[dict[str, float], float, bool]:
    """The gains the tuning selects: the best trial's, or the shipped gains (``{}``) when
    they scored lower on the same training samples (the shipped gains are a candidate like
    any trial, for every controller alike); with that objective and whether they were kept."""
    params, value, _ = _best(study)
    default = float(study.user_attrs["default_objective"])
    if default <= value:
        return {}, default, True
    return params, value, False


def best_toml(best: Mapping[str, Mapping[str, float]]) -> str:
    """The TOML fragment of the best gains: one ``[controllers.NAME]`` table each.

    ``best``: controller -> gain -> value (floats written exactly, ``repr``).
    """
    parts = ["# best gains found by mmctrl tune (merge into a scenario, or --set each)"]
    for name, gains in best.items():
        parts.append(f"\n[controllers.{name}]")
        if not gains:
            parts.append("# the shipped gains scored lower than every trial: kept as they are")
        parts.extend(f"{k} = {float(v)!r}" for k, v in gains.items())
    return "\n".join(parts) + "\n"


def _write_outputs(
    out: Path,
    scenario: Scenario,
    objective: Objective,
    studies: Mapping[str, Any],
    spaces: Mapping[str, Mapping[str, Tunable]],
    train: int,
    figures: bool,
    heldout: dict[str, Any] | None = None,
) -> TuneResult:
    from .outputs import atomic_write_text, record_written

    controllers: dict[str, Any] = {}
    curves: dict[str, list[float]] = {}
    best: dict[str, dict[str, float]] = {}
    for name, study in studies.items():
        _, _, values = _best(study)
        params, value, kept = _selected(study)
        best[name] = params
        curves[name] = values
        controllers[name] = {
            "best_params": params,
            "best_objective": value,
            "default_objective": float(study.user_attrs["default_objective"]),
            "trials": len(values),
            "shipped_kept": kept,
        }
    summary = {
        "scenario": scenario.name,
        "objective": objective.text,
        "train": train,
        "penalty": PENALTY,
        "controllers": controllers,
    }
    if heldout is not None:
        summary["heldout"] = heldout
    files = {"study.db": out / "study.db", "tune.json": out / "tune.json"}
    files["best.toml"] = atomic_write_text(out / "best.toml", best_toml(best))
    files["summary.json"] = atomic_write_text(
        out / "summary.json", json.dumps(summary, indent=2) + "\n"
    )
    if figures:
        files["figures/tuning_curve.png"] = _curve_figure(curves, objective, out / "figures")
    files.update(_write_report(out, summary, spaces, files.get("figures/tuning_curve.png")))
    record_written(files.values())
    return TuneResult(out, summary, files, curves)


def _curve_figure(curves: Mapping[str, list[float]], objective: Objective, folder: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .outputs import atomic_path

    folder.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    positive = True
    for name, values in curves.items():
        running, best = [], math.inf
        for v in values:
            best = min(best, v)
            running.append(best)
        positive = positive and all(v > 0 for v in running)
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
    from .document import Block, Figure, Heading, Paragraph, Table, render_html, render_markdown
    from .outputs import atomic_write_text
    from .sweep.report import report_opening

    doc: list[Block] = report_opening(
        f"Tuning: {summary['scenario']}",
        "Objective ",
        str(summary["objective"]),
        f", the mean over {summary['train']} training sample(s); a run that "
        f"diverged or failed counts {PENALTY:g}.",
    )
    doc += [
        Heading(2, "Best against default gains"),
        Table(
            [["controller", "trials", "default objective", "best objective", "selected"]]
            + [
                [
                    name,
                    str(c["trials"]),
                    f"{c['default_objective']:.6g}",
                    f"{c['best_objective']:.6g}",
                    "shipped gains" if c.get("shipped_kept") else "best trial",
                ]
                for name, c in summary["controllers"].items()
            ]
        ),
        Heading(2, "Tuned gains"),
        Table(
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
            Heading(2, "Held out"),
            Paragraph(
                f"{heldout['samples']} fresh samples (seed {heldout['seed']}), the tuned and "
                "the shipped gains on each (folders heldout-tuned and heldout-default)."
            ),
            Table(
                [["controller", "default objective", "tuned objective", "paired comparison"]]
                + [
                    [
                        name,
                        f"{c['default_objective']:.6g}",
                        f"{c['tuned_objective']:.6g}",
                        str(c["comparison"]["verdict"]),
                    ]
                    for name, c in heldout["controllers"].items()
                ]
            ),
        ]
    if figure is not None:
        doc.append(Figure("best objective against trials", figure, "figures/tuning_curve.png"))
    files = {"report.html": atomic_write_text(out / "report.html", render_html(doc))}
    files["report.md"] = atomic_write_text(out / "report.md", render_markdown(doc))
    return files
