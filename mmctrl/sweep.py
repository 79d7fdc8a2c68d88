"""Monte Carlo sweeps: many random variants of a scenario, every controller on each.

A sweep draws ``samples`` variants of a scenario, each with the values at some dotted
keys (``uncertainty.0.link_mass.base_link``, ``controllers.hsmnn.k_v``,
``initial.pose.2``) drawn from a distribution (``uniform(a, b)``, ``normal(mu, sigma)``,
``choice(a, b, ...)``), and runs every chosen controller on every variant. The draws are
seeded (:func:`plan_samples`), and every controller sees the same variants, so the
comparisons are paired::

    from mmctrl.scenario import load_scenario
    from mmctrl.sweep import run_sweep

    result = run_sweep(
        load_scenario("case-b").with_value("duration", 2.0),
        {"uncertainty.0.link_mass.base_link": "uniform(0, 40)"},
        200,
        ["ctc", "hsmnn"],
        out="results/sweep",
    )
    print(result.summary["comparisons"][0]["verdict"])

One task is one (sample, controller) pair, run by :func:`run_task` (the one function both
engines call). The engine is local worker processes (:class:`ProcessPoolExecutor`,
``workers``, default all cores) or a Dask distributed cluster (``scheduler`` =
``tcp://HOST:PORT``, package ``distributed``); nothing else differs. A task ships the
scenario table (a plain dict) and the sample's values, never a log back, only metrics.

Files in ``out``:

* ``sweep.json``: the sweep's spec (scenario, its table's hash, vary, samples, seed,
  controllers; for the record also its duration, dt and ``overrides``, the values fixed
  by ``--set`` and ``--duration``). A folder holding another spec is refused unless
  ``overwrite``; the same spec with more samples or more controllers extends the sweep
  (sample ``i`` has the same values whatever the number of samples, see
  :func:`plan_samples`), runs only the new pairs and keeps every row done.
* ``runs.csv``: the tidy table, one row per (sample, controller): ``sample``,
  ``controller``, each varied key's value, ``sse_position``, ``sse_velocity``,
  ``effort``, ``final_position_error``, ``t_end`` (the simulated time reached),
  ``status`` (``ok``, ``diverged`` or ``error``), ``message`` and ``wall_s``. Rows are
  appended (and flushed) as runs finish, so an interrupted sweep keeps them; running the
  same sweep again skips the pairs already done (a torn last line is dropped). At the
  end the table is rewritten sorted by (sample, controller order). A run whose worker
  process dies (the out-of-memory killer, a signal; a Dask ``KilledWorker``) is an
  ``error`` row naming the cause, and the sweep goes on; a resume does not run error
  rows again unless ``retry_errors`` (``--retry-errors``). Test hook:
  ``MMCTRL_SWEEP_TEST_KILL=SAMPLE:CONTROLLER`` in the environment makes the worker running
  that task kill itself (for the tests of this path only).
* ``runs.parquet`` (with ``parquet=True`` / ``--parquet``): the same final table with
  typed columns, for pandas, polars or DuckDB.
* ``summary.json``, ``report.md``, ``report.html`` and ``figures/``: see
  :mod:`mmctrl.sweep_report`.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

import numpy as np

from ._ranges import COUNT, DURATION, SEED
from .errors import MmctrlError, ParameterError, ScenarioError
from .scenario import Scenario, apply_overrides, load_scenario
from .scenario import toml_literal as _literal

__all__ = [
    "METRICS",
    "Distribution",
    "SweepError",
    "SweepResult",
    "SweepTask",
    "add_sweep_parser",
    "parse_distribution",
    "parse_vary",
    "iter_samples",
    "plan_samples",
    "write_parquet",
    "read_table",
    "run_sweep",
    "run_task",
    "validate_key",
]

#: the numeric metrics of a run, one column each (lower is better for all of them)
METRICS: tuple[str, ...] = ("sse_position", "sse_velocity", "effort", "final_position_error")
_LEAD = ("sample", "controller")
_TAIL = (*METRICS, "t_end", "status", "message", "wall_s")
SPEC_VERSION = 2  # 2: one random stream per varied key (plans extend by prefix)


class SweepError(MmctrlError, ValueError):
    """A sweep cannot start or go on (a folder holding another sweep, a lost engine)."""


# ------------------------------------------------------------------ distributions

_CALL = re.compile(r"^\s*([A-Za-z_]\w*)\s*\((.*)\)\s*$", re.DOTALL)
_KINDS = {"uniform": "uniform(a, b) with a < b", "normal": "normal(mu, sigma) with sigma > 0"}


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A distribution of one scenario value: ``uniform``, ``normal`` or ``choice``.

    ``args`` are ``(a, b)`` for uniform (``a < b``), ``(mu, sigma)`` for normal
    (``sigma > 0``), and the values to choose from (equally likely) for choice.
    """

    kind: str
    args: tuple[Any, ...]

    def __post_init__(self) -> None:
        if self.kind in _KINDS:
            if len(self.args) != 2:
                raise ParameterError(f"{self.kind}: expected {_KINDS[self.kind]}")
            for value in self.args:
                if not _is_number(value) or not math.isfinite(float(value)):
                    raise ParameterError(f"{self}: arguments must be finite numbers")
            a, b = (float(v) for v in self.args)
            object.__setattr__(self, "args", (a, b))
            if self.kind == "uniform" and not a < b:
                raise ParameterError(f"{self}: needs a < b, got a = {a:g}, b = {b:g}")
            if self.kind == "normal" and not b > 0:
                raise ParameterError(f"{self}: needs sigma > 0, got sigma = {b:g}")
        elif self.kind == "choice":
            if not self.args:
                raise ParameterError("choice(): needs at least one value")
            object.__setattr__(self, "args", tuple(self.args))
        else:
            raise ParameterError(
                f"unknown distribution {self.kind!r}; known: uniform(a, b), normal(mu, sigma), "
                "choice(a, b, ...)"
            )

    def __str__(self) -> str:
        if self.kind == "choice":
            return f"choice({', '.join(json.dumps(v) for v in self.args)})"
        return f"{self.kind}({', '.join(repr(float(v)) for v in self.args)})"

    @property
    def numeric(self) -> bool:
        """Whether every value it draws is a number."""
        return self.kind != "choice" or all(_is_number(v) for v in self.args)

    def sample(self, rng: np.random.Generator, size: int) -> list[Any]:
        """``size`` draws as plain Python values (floats, or the choice's own values)."""
        if self.kind == "uniform":
            return [float(x) for x in rng.uniform(self.args[0], self.args[1], size)]
        if self.kind == "normal":
            return [float(x) for x in rng.normal(self.args[0], self.args[1], size)]
        picks = rng.integers(0, len(self.args), size)
        return [self.args[int(i)] for i in picks]


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _split_args(text: str) -> list[str]:
    """Split on the commas outside brackets and quotes."""
    parts: list[str] = []
    depth, quote, start = 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    if len(parts) == 1 and not parts[0].strip():
        return []
    return [p.strip() for p in parts]


def parse_distribution(text: str) -> Distribution:
    """``uniform(a,b)``, ``normal(mu,sigma)`` or ``choice(a,b,...)`` from text.

    Raises ParameterError naming the problem (syntax, ``a < b``, ``sigma > 0``).
    Choice values are TOML literals (``1``, ``2.5``, ``"tsai"``, ``[1, 2]``, ``true``) or
    bare words (``tsai``).
    """
    match = _CALL.match(text)
    if match is None:
        raise ParameterError(
            f"distribution {text!r}: expected uniform(a,b), normal(mu,sigma) or choice(a,b,...)"
        )
    kind, inner = match.group(1), match.group(2)
    args = _split_args(inner)
    if any(not a for a in args):
        raise ParameterError(f"distribution {text!r}: empty argument")
    if kind in _KINDS:
        numbers: list[float] = []
        for a in args:
            try:
                numbers.append(float(a))
            except ValueError:
                raise ParameterError(
                    f"distribution {text!r}: {a!r} is not a number; expected {_KINDS[kind]}"
                ) from None
        return Distribution(kind, tuple(numbers))
    return Distribution(kind, tuple(_literal(a) for a in args))


def parse_vary(item: str) -> tuple[str, Distribution]:
    """``KEY=DIST`` (a ``--vary`` argument) as ``(key, distribution)``."""
    key, sep, dist = item.partition("=")
    key = key.strip()
    if not sep or not key or not dist.strip():
        raise ParameterError(f"--vary {item!r}: expected KEY=DIST, e.g. controllers.hsmnn.k_v=...")
    try:
        return key, parse_distribution(dist)
    except ParameterError as exc:
        raise ParameterError(f"--vary {key}: {exc}") from None


def _normalise_vary(vary: Mapping[str, Distribution | str]) -> dict[str, Distribution]:
    out: dict[str, Distribution] = {}
    for key, dist in vary.items():
        if isinstance(dist, str):
            try:
                dist = parse_distribution(dist)
            except ParameterError as exc:
                raise ParameterError(f"{key}: {exc}") from None
        if key in _LEAD or key in _TAIL:
            raise ScenarioError(f"{key}: not a scenario key (a column of the sweep's table)")
        out[key] = dist
    return out


# ------------------------------------------------------------------ keys and plans


def _param_fields(controller: str) -> list[str] | None:
    from .controllers import CONTROLLERS

    entry = CONTROLLERS.get(controller)
    if entry is None:
        return None
    return [f.name for f in dataclasses.fields(entry[1])]


def validate_key(scenario: Scenario, key: str, dist: Distribution | None = None) -> None:
    """Raise ScenarioError unless ``key`` addresses one value of ``scenario``.

    ``controllers.<name>.<param>`` may be absent from the table (a default) if
    ``<param>`` is a field of that controller's parameters. A key holding a table is
    refused, and so is a key holding a list when ``dist`` draws numbers (address one
    entry, ``initial.pose.2``). The values ``dist`` can draw must be valid for the key
    (:func:`_check_support`).
    """
    _check_address(scenario, key, dist)
    if dist is not None:
        _check_support(scenario, key, dist)


def _check_support(scenario: Scenario, key: str, dist: Distribution) -> None:
    """The scenario's own checks on the values ``dist`` draws: both ends of a uniform
    (just inside them), the mean of a normal (whose tails are the user's choice), every
    value of a choice. So a range no run could use is refused before the sweep."""
    if dist.kind == "uniform":
        a, b = dist.args
        values: tuple[Any, ...] = (float(np.nextafter(a, b)), float(np.nextafter(b, a)))
    elif dist.kind == "normal":
        values = (dist.args[0],)
    else:
        values = dist.args
    for value in values:
        scenario.with_value(key, value, origin=f"--vary {key}={dist}")


def _check_address(scenario: Scenario, key: str, dist: Distribution | None) -> None:
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError(f"{scenario.source}: {key!r}: not a dotted key")
    try:
        current = scenario.value(key)
    except ScenarioError:
        if len(parts) == 3 and parts[0] == "controllers":
            name, param = parts[1], parts[2]
            scenario.controller_params(name)  # the controller must be in the scenario
            fields = _param_fields(name)
            if fields is not None and param in fields:
                return
            known = ", ".join(fields) if fields else "none known"
            raise ScenarioError(
                f"{scenario.source}: {key}: {name} has no parameter {param!r}; parameters: {known}"
            ) from None
        raise
    if isinstance(current, dict):
        raise ScenarioError(
            f"{scenario.source}: {key}: holds a table; vary one of its values: "
            + ", ".join(f"{key}.{k}" for k in current)
        )
    if isinstance(current, list) and dist is not None and dist.numeric:
        raise ScenarioError(
            f"{scenario.source}: {key}: holds a list; vary one entry ({key}.0 ...), "
            "or draw whole lists with choice([...], [...])"
        )


def plan_samples(
    scenario: Scenario,
    vary: Mapping[str, Distribution | str],
    samples: int,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """The values of each sample: ``samples`` dicts ``key -> value``, in ``vary`` order.

    Every key is validated against ``scenario`` first (:func:`validate_key`). The k-th key
    draws from its own stream, ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``,
    so a plan is reproducible, and a plan of more samples starts with the plan of fewer
    (a sweep can be extended); every controller of a sweep runs on the same plan.
    ``samples`` is at most :data:`mmctrl.limits.MAX_SAMPLES`. A sweep itself draws the
    same values lazily (:func:`iter_samples`), so its memory does not grow with ``samples``.
    """
    return list(iter_samples(scenario, vary, samples, seed))


#: samples drawn at a time by :func:`iter_samples` (draws in chunks equal one big draw)
_CHUNK = 4096


def iter_samples(
    scenario: Scenario,
    vary: Mapping[str, Distribution | str],
    samples: int,
    seed: int = 0,
) -> Iterator[dict[str, Any]]:
    """:func:`plan_samples` as an iterator: the same values, drawn ``4096`` samples at a
    time (numpy's generators give the same stream in chunks), so memory stays flat
    whatever ``samples``. The arguments are checked now, not at the first draw."""
    from .limits import MAX_SAMPLES

    dists = _normalise_vary(vary)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ParameterError(f"samples must be an integer >= 1, got {samples!r}")
    if samples > MAX_SAMPLES:
        raise ParameterError(
            f"samples {samples} is over the limit of {MAX_SAMPLES} samples per sweep "
            "(mmctrl.limits.MAX_SAMPLES); run fewer, or split the sweep over several --out "
            "folders with different --seed"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    for key, dist in dists.items():
        validate_key(scenario, key, dist)
    return _draw(dists, samples, seed)


def _draw(dists: dict[str, Distribution], samples: int, seed: int) -> Iterator[dict[str, Any]]:
    rngs = [
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
        for k in range(len(dists))
    ]
    for start in range(0, samples, _CHUNK):
        size = min(_CHUNK, samples - start)
        columns = [dist.sample(rng, size) for rng, dist in zip(rngs, dists.values(), strict=True)]
        for i in range(size):
            yield {key: column[i] for key, column in zip(dists, columns, strict=True)}


# ------------------------------------------------------------------ one task


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """One (sample, controller) run: plain data, so it pickles for both engines."""

    sample: int
    controller: str
    values: dict[str, Any]
    table: dict[str, Any]
    source: str
    base_dir: str


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


#: test hook: ``MMCTRL_SWEEP_TEST_KILL=SAMPLE:CONTROLLER`` makes the worker running that
#: task kill itself with SIGKILL (as the out-of-memory killer would); for tests only
_TEST_KILL = "MMCTRL_SWEEP_TEST_KILL"


def run_task(task: SweepTask) -> dict[str, Any]:
    """Run one task; returns its row (metrics only, no log).

    A diverged run is a row with status ``diverged``; any error (an MmctrlError such as a
    sampled value out of a parameter's range, or another exception) is a row with
    status ``error`` and the message. Never raises an Exception.
    """
    from .experiment import run_controller

    start = time.perf_counter()
    row: dict[str, Any] = {"sample": task.sample, "controller": task.controller, **task.values}
    if os.environ.get(_TEST_KILL) == f"{task.sample}:{task.controller}":
        os.kill(os.getpid(), signal.SIGKILL)  # test hook: stands in for the OOM killer
    try:
        scenario = Scenario.from_dict(task.table, source=task.source, base_dir=task.base_dir)
        for key, value in task.values.items():
            scenario = scenario.with_value(key, value)
        result = run_controller(scenario, task.controller)
        m = result.metrics
        # a diverged run's metrics are None (not comparable), as for an error row
        row.update({k: None if m[k] is None else float(m[k]) for k in METRICS})
        row["t_end"] = float(m["duration"])
        row["status"] = str(m["status"])
        row["message"] = (
            _one_line(result.log.meta.get("message", "")) if m["status"] != "ok" else ""
        )
    except Exception as exc:  # a sweep records every failure as a row
        row.update(dict.fromkeys(METRICS))
        row["t_end"] = None
        row["status"] = "error"
        prefix = "" if isinstance(exc, MmctrlError) else f"{type(exc).__name__}: "
        row["message"] = _one_line(f"{prefix}{exc}")
    row["wall_s"] = time.perf_counter() - start
    return row


# ------------------------------------------------------------------ engines


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.5)


def _worker_init(parent: int) -> None:
    """Local workers: leave Ctrl-C to the sweep, and exit if the sweep process dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _death_cause(exitcode: int | None) -> str:
    """What killed a worker process, from its exit code."""
    if exitcode is None:
        return "its worker process died"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        oom = " (out of memory?)" if -exitcode == signal.SIGKILL else ""
        return f"its worker process was killed by {name}{oom}"
    return f"its worker process exited with code {exitcode}"


def _exit_code(processes: Sequence[Any]) -> int | None:
    """The first non-zero exit code among a broken pool's processes (the pool's own thread
    may be reaping them at the same moment: look again for up to a second)."""
    for _ in range(50):
        codes = [p.exitcode for p in processes if p.exitcode not in (None, 0)]
        if codes:
            return int(codes[0])
        time.sleep(0.02)
    return None


def _died_row(task: SweepTask, cause: str) -> dict[str, Any]:
    """The error row of a task whose worker died under it."""
    row: dict[str, Any] = {"sample": task.sample, "controller": task.controller, **task.values}
    row.update(dict.fromkeys(METRICS))
    row.update(t_end=None, status="error", wall_s=None)
    row["message"] = _one_line(
        f"{cause}; not retried on resume unless --retry-errors (retry_errors=True)"
    )
    return row


def _local_rows(tasks: Iterator[SweepTask], workers: int) -> Generator[dict[str, Any], None, None]:
    """Rows of ``tasks`` run on ``workers`` local processes, as they finish.

    At most ``2 workers`` tasks are queued at a time, so memory does not grow with the
    number of tasks. A worker that dies (the out-of-memory killer, a signal) breaks the
    pool: the pool is restarted, the tasks that were in flight run again one at a time in
    a one-worker pool, and one that kills its worker even alone becomes an error row
    naming the cause; the sweep goes on.
    """
    while True:
        lost: list[SweepTask] = []
        cause = yield from _pool_rows(tasks, workers, lost)
        if cause is None:
            return
        for task in lost:
            again: list[SweepTask] = []
            alone = yield from _pool_rows(iter([task]), 1, again)
            if alone is not None:
                yield _died_row(task, alone)


def _pool_rows(
    tasks: Iterator[SweepTask], workers: int, lost: list[SweepTask]
) -> Generator[dict[str, Any], None, str | None]:
    """Run ``tasks`` on one process pool; None when all ran, or the cause of a worker's
    death, with the tasks it took down appended to ``lost`` (the rest stay in ``tasks``)."""
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    inflight: dict[Future[dict[str, Any]], SweepTask] = {}
    processes: list[Any] = []
    finished = False
    try:
        while True:
            broken = False
            while len(inflight) < 2 * workers:
                task = next(tasks, None)
                if task is None:
                    break
                try:
                    inflight[executor.submit(run_task, task)] = task
                except BrokenProcessPool:
                    lost.append(task)
                    broken = True
                    break
            if not inflight and not broken:
                finished = True
                return None
            processes = list((getattr(executor, "_processes", None) or {}).values()) or processes
            if not broken:
                done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
                for future in done:
                    if isinstance(future.exception(), BrokenProcessPool):
                        broken = True
                        continue
                    inflight.pop(future)
                    yield future.result()
            if broken:
                wait(list(inflight))  # a broken pool fails every task it holds at once
                for future, task in inflight.items():
                    if future.exception() is None:
                        yield future.result()
                    else:
                        lost.append(task)
                inflight.clear()
                return _death_cause(_exit_code(processes))
    finally:
        if finished:
            executor.shutdown(wait=True)
        else:  # interrupted or broken: drop the queue, stop the running tasks
            alive = list((getattr(executor, "_processes", None) or {}).values()) or processes
            executor.shutdown(wait=False, cancel_futures=True)
            for process in alive:
                with contextlib.suppress(Exception):
                    process.terminate()


def _dask_rows(tasks: Iterator[SweepTask], address: str) -> Generator[dict[str, Any], None, None]:
    """Rows of ``tasks`` run on a Dask cluster; a bounded number in flight at a time. A
    task whose workers the scheduler saw die (KilledWorker) is an error row."""
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise SweepError(
            "--scheduler needs the package distributed (pip install distributed)"
        ) from None
    try:
        client = Client(address, set_as_default=False, timeout=15)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"cannot connect to the Dask scheduler {address}: {exc}") from None
    futures: dict[Any, SweepTask] = {}
    try:
        try:
            threads = int(sum(client.nthreads().values()))
        except Exception:  # an old or odd scheduler: a fixed window
            threads = 4
        window = max(8, 2 * threads)

        def submit() -> Any:
            task = next(tasks, None)
            if task is None:
                return None
            future = client.submit(run_task, task, pure=False)
            futures[future] = task
            return future

        first = [f for f in (submit() for _ in range(window)) if f is not None]
        queue = dask_completed(first, loop=client.loop)
        for future in queue:
            task = futures.pop(future)
            try:
                row = future.result()
            except Exception as exc:  # KilledWorker: the task's workers died under it
                if type(exc).__name__ != "KilledWorker":  # CancelledError: the cluster failed
                    raise SweepError(
                        f"the Dask cluster at {address} lost a task ({type(exc).__name__}: "
                        f"{exc}); the finished runs are kept: run the same sweep again to resume"
                    ) from None
                row = _died_row(task, _one_line(f"KilledWorker: {exc}"))
            future.release()
            nxt = submit()
            if nxt is not None:
                queue.add(nxt)
            yield row
    finally:
        with contextlib.suppress(Exception):
            client.cancel([f for f in futures if not f.done()])
        with contextlib.suppress(Exception):
            client.close()


# ------------------------------------------------------------------ table files


def _cell(value: Any) -> str:
    """A CSV cell: floats as repr (exact round trip), lists as JSON, None empty."""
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


def _parse_cell(text: str) -> Any:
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


def _typed(cells: Mapping[str, str], keys: Sequence[str]) -> dict[str, Any]:
    row: dict[str, Any] = {"sample": int(cells["sample"]), "controller": cells["controller"]}
    for key in keys:
        row[key] = _parse_cell(cells[key])
    for name in (*METRICS, "t_end", "wall_s"):
        row[name] = float(cells[name]) if cells[name] else None
    row["status"] = cells["status"]
    row["message"] = cells["message"]
    return row


def _pyarrow() -> Any:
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
    """
    pa = _pyarrow()
    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        try:
            arrays[name] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[name] = pa.array([None if v is None else str(v) for v in values], pa.string())
    table = pa.table(arrays)
    pa.parquet.write_table(table, path)
    return path


def _columns(keys: Sequence[str]) -> list[str]:
    return [*_LEAD, *keys, *_TAIL]


def _read_cells(path: Path, columns: Sequence[str]) -> tuple[list[dict[str, str]], int]:
    """The complete, well-formed rows of a runs file (first of each pair) and how many
    lines were dropped (a torn last line, malformed or duplicate rows)."""
    text = path.read_text(encoding="utf-8")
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
            for name in (*METRICS, "t_end", "wall_s"):
                if cells[name]:
                    float(cells[name])
        except ValueError:
            dropped += 1
            continue
        if pair in seen or cells["status"] not in ("ok", "diverged", "error"):
            dropped += 1
            continue
        seen.add(pair)
        rows.append(cells)
    return rows, dropped


def _write_cells(path: Path, columns: Sequence[str], rows: Sequence[Mapping[str, str]]) -> None:
    """Write a whole table atomically (a temporary file, then a rename)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        for cells in rows:
            writer.writerow([cells[c] for c in columns])
    os.replace(tmp, path)


def read_table(out: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a sweep folder's ``runs.csv`` with typed values."""
    out = Path(out)
    spec = _read_spec(out / "sweep.json")
    if spec is None:
        raise SweepError(f"{out}: no sweep.json: not a sweep folder")
    keys = list(spec["vary"])
    rows, _ = _read_cells(out / "runs.csv", _columns(keys))
    return [_typed(cells, keys) for cells in rows]


# ------------------------------------------------------------------ spec and resume


def _table_hash(table: Mapping[str, Any]) -> str:
    text = json.dumps(table, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _make_spec(
    scenario: Scenario,
    vary: Mapping[str, Distribution],
    samples: int,
    seed: int,
    controllers: Sequence[str],
) -> dict[str, Any]:
    return {
        "version": SPEC_VERSION,
        "scenario": scenario.name,
        "scenario_source": scenario.source,
        "scenario_sha256": _table_hash(scenario.table),
        "vary": {key: str(dist) for key, dist in vary.items()},
        "samples": samples,
        "seed": seed,
        "controllers": list(controllers),
        "columns": _columns(list(vary)),
        "duration": scenario.duration,
        "dt": scenario.dt,
        "overrides": scenario.override_dict(),
    }


_SPEC_IDENTITY = ("version", "scenario", "scenario_sha256", "vary", "seed")


def _read_spec(path: Path) -> dict[str, Any] | None:
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SweepError(f"{path}: unreadable sweep spec ({exc}); use --overwrite") from None
    if not isinstance(data, dict):
        raise SweepError(f"{path}: not a sweep spec; use --overwrite")
    return data


def _spec_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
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
    for key in _SPEC_IDENTITY:
        a, b = old.get(key), new.get(key)
        if key == "vary" and isinstance(a, dict) and isinstance(b, dict):
            if list(a.items()) != list(b.items()):
                out.append(f"vary {json.dumps(a)} != {json.dumps(b)}")
        elif key == "scenario_sha256":
            if a != b:
                out.append("the scenario's values differ")
        elif a != b:
            out.append(f"{key} {json.dumps(a)} != {json.dumps(b)}")
    return out


def _prepare_out(
    out: Path, spec: Mapping[str, Any], overwrite: bool, retry_errors: bool = False
) -> tuple[list[dict[str, str]], int]:
    """Check or write ``sweep.json``; the rows already done (a resume) and lines dropped.
    With ``retry_errors`` the rows with status ``error`` are dropped, so they run again."""
    out.mkdir(parents=True, exist_ok=True)
    spec_path, runs = out / "sweep.json", out / "runs.csv"
    columns = spec["columns"]
    old = _read_spec(spec_path)
    if overwrite:
        runs.unlink(missing_ok=True)
        figures = out / "figures"
        if figures.is_dir():
            for png in figures.glob("*.png"):
                png.unlink()
        old = None
    elif old is None and runs.exists():
        raise SweepError(f"{runs} exists without a sweep.json; use --overwrite to start over")
    elif old is not None:
        diff = _spec_differences(old, spec)
        if diff:
            raise SweepError(
                f"{out} holds a different sweep ({'; '.join(diff)}); resume it with the same "
                "arguments (more samples or controllers extend it), or use --overwrite or "
                "another --out"
            )
    spec_path.write_text(json.dumps(spec, indent=2) + "\n", encoding="utf-8")
    if not runs.exists():
        _write_cells(runs, columns, [])
        return [], 0
    rows, dropped = _read_cells(runs, columns)
    samples, names = int(spec["samples"]), set(spec["controllers"])
    kept = [
        r
        for r in rows
        if int(r["sample"]) < samples
        and r["controller"] in names
        and not (retry_errors and r["status"] == "error")
    ]
    _write_cells(runs, columns, kept)  # a clean file to append to
    return kept, dropped


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold ``out/.lock`` (an advisory lock the OS drops if the process dies)."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        yield
        return
    with (out / ".lock").open("w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(f"{out}: another sweep is running in this folder") from None
        yield


# ------------------------------------------------------------------ the sweep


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
    """
    if parquet:
        _pyarrow()  # a clear error now, not after the runs
    dists = _normalise_vary(vary)
    names = _controller_names(scenario, controllers)
    plan = iter_samples(scenario, dists, samples, seed)  # checked now, drawn lazily
    if workers is not None and scheduler is not None:
        raise ParameterError("give workers or scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    out = Path(out)
    spec = _make_spec(scenario, dists, samples, seed, names)
    with _locked(out):
        return _sweep_locked(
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
    from .sweep_report import summarize, write_figures, write_report

    columns: list[str] = spec["columns"]
    keys = list(spec["vary"])
    done, dropped = _prepare_out(out, spec, overwrite, retry_errors)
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
            rows = _dask_rows(tasks, scheduler)
        else:
            rows = _local_rows(tasks, min(workers or _default_workers(), todo))
        _stream(rows, out / "runs.csv", columns, finished, total, progress, on_row)
    order = {name: i for i, name in enumerate(names)}
    cells = sorted(finished.values(), key=lambda r: (int(r["sample"]), order[r["controller"]]))
    _write_cells(out / "runs.csv", columns, cells)
    typed = [_typed(r, keys) for r in cells]
    summary = summarize(typed, spec)
    files: dict[str, Path] = {"runs.csv": out / "runs.csv", "sweep.json": out / "sweep.json"}
    if parquet:
        files["runs.parquet"] = write_parquet(typed, columns, out / "runs.parquet")
    path = out / "summary.json"
    path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    files["summary.json"] = path
    if figures:
        files.update(write_figures(typed, spec, out / "figures"))
    figs = {k: v for k, v in files.items() if k.endswith(".png")}
    files["report.md"] = write_report(summary, out, figs)
    files["report.html"] = out / "report.html"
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

    counts = {"diverged": 0, "error": 0}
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
        with path.open("a", encoding="utf-8", newline="") as f, contextlib.closing(rows):
            for row in rows:
                cells = {c: _cell(row.get(c)) for c in columns}
                buffer = io.StringIO()
                csv.writer(buffer, lineterminator="\n").writerow([cells[c] for c in columns])
                f.write(buffer.getvalue())
                f.flush()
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


# ------------------------------------------------------------------ command line


def add_sweep_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``mmctrl sweep`` to the CLI's subparsers (``build_parser`` calls it)."""
    p: argparse.ArgumentParser = sub.add_parser(
        "sweep",
        help="Monte Carlo sweep: random variants of a scenario, every controller on each",
        description=(
            "Run SAMPLES random variants of a scenario (values drawn for each --vary KEY) "
            "with every controller, on local worker processes or a Dask cluster; write a "
            "tidy table (runs.csv), summary.json, report.md and figures to --out. Running "
            "the same command again resumes an interrupted sweep."
        ),
    )
    p.add_argument("scenario", help="scenario TOML file or built-in name (case-a, case-b, ...)")
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="a folder of package:// meshes, trusted for the robot's files (repeatable; "
        "ROS_PACKAGE_PATH is searched too)",
    )
    p.add_argument(
        "--samples",
        type=COUNT.argtype(),  # maximum: the sweep's budget
        required=True,
        metavar="N",
        help="number of samples, at most 1000000 (a larger N on an existing --out extends "
        "that sweep)",
    )
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=DIST",
        help="a scenario value and its distribution: uniform(a,b), normal(mu,sigma) or "
        "choice(a,b,...), e.g. controllers.hsmnn.k_v=uniform(2,20) (repeatable)",
    )
    p.add_argument("--controllers", metavar="A,B,...", help="controllers (default: all)")
    engine = p.add_mutually_exclusive_group()
    engine.add_argument(
        "--workers",
        type=COUNT.argtype(),
        metavar="K",
        help="local worker processes (default: all cores)",
    )
    engine.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask distributed scheduler"
    )
    p.add_argument("--seed", type=SEED.argtype(), default=0, help="seed of the samples (default 0)")
    p.add_argument(
        "--duration", type=DURATION.argtype(), help="override the scenario's duration [s]"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fix a scenario value for every sample, e.g. dt=0.002 (repeatable)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--overwrite", action="store_true", help="discard a different sweep found in --out"
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--parquet", action="store_true", help="also write runs.parquet (needs pyarrow)")
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="on a resume, run again the rows with status error (a worker that died, ...)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_cli_sweep)
    return p


def _cli_sweep(args: argparse.Namespace) -> int:
    scenario = apply_overrides(
        load_scenario(args.scenario).with_package_dirs(args.package_dir), args.set, args.duration
    )
    vary: dict[str, Distribution] = {}
    for item in args.vary:
        key, dist = parse_vary(item)
        if key in vary:
            raise ParameterError(f"--vary {key}: given twice")
        vary[key] = dist
    names = None
    if args.controllers is not None:
        names = [n.strip() for n in args.controllers.split(",") if n.strip()]
        if not names:
            raise MmctrlError("--controllers: expected a comma-separated list of names")
    result = run_sweep(
        scenario,
        vary,
        args.samples,
        names,
        workers=args.workers,
        scheduler=args.scheduler,
        out=args.out,
        seed=args.seed,
        progress=not args.quiet,
        overwrite=args.overwrite,
        figures=not args.no_figures,
        parquet=args.parquet,
        retry_errors=args.retry_errors,
    )
    summary = result.summary
    if args.json:
        print(json.dumps(summary))
        return 0
    from .sweep_report import summary_lines

    for line in summary_lines(summary):
        print(line)
    resumed = f" ({result.resumed} resumed)" if result.resumed else ""
    figures = sum(name.endswith(".png") for name in result.files)
    parquet = ", runs.parquet" if "runs.parquet" in result.files else ""
    print(
        f"wrote {len(result.rows)} rows{resumed} to {result.table_path}, with summary.json"
        f"{parquet}, report.md, report.html and {figures} figures"
    )
    print(f"report: {result.files['report.html']}")
    return 0
