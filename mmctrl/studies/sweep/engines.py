"""The engines of a sweep: one task is one (sample, controller) run (:func:`run_task`,
the one function both engines call), on local worker processes
(:class:`~concurrent.futures.ProcessPoolExecutor`) or a Dask distributed cluster.

A task ships the scenario table (a plain dict) and the sample's values, never a log back,
only metrics. A run whose worker process dies (the out-of-memory killer, a signal; a Dask
``KilledWorker``) is an ``error`` row naming the cause, and the sweep goes on. Test hook:
``MMCTRL_SWEEP_TEST_KILL=SAMPLE:CONTROLLER`` in the environment makes the worker running
that task kill itself (for the tests of this path only).
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ...errors import MmctrlError, clip
from ..scenario import Scenario
from .plan import vary_label
from .table import ACTUATOR, INVALID_DRAW, METRICS, SweepError

__all__ = [
    "SweepTask",
    "actuator_columns",
    "check_scheduler",
    "dask_client",
    "dask_rows",
    "default_workers",
    "died_row",
    "local_rows",
    "one_line",
    "run_task",
    "worker_init",
]


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """One (sample, controller) run: plain data, so it pickles for both engines."""

    sample: int
    controller: str
    values: dict[str, Any]
    table: dict[str, Any]
    source: str
    base_dir: str


def one_line(text: str) -> str:
    """``text`` on one line (runs of white space, newlines included, as one space)."""
    return " ".join(str(text).split())


#: test hook: ``MMCTRL_SWEEP_TEST_KILL=SAMPLE:CONTROLLER`` makes the worker running that
#: task kill itself with SIGKILL (as the out-of-memory killer would); for tests only
_TEST_KILL = "MMCTRL_SWEEP_TEST_KILL"


class _InvalidDraw(Exception):
    """A drawn value the scenario refuses (its message is the scenario's error)."""


def run_task(task: SweepTask) -> dict[str, Any]:
    """Run one task; returns its row (metrics only, no log).

    A diverged run is a row with status ``diverged``; any error is a row with status
    ``error`` and the message. A drawn value the scenario refuses (a ``normal()`` tail
    giving a negative gain) is such a row whose message begins with
    :data:`~mmctrl.studies.sweep.table.INVALID_DRAW` and names the ``--vary`` key; it never runs.
    Never raises an Exception.
    """
    from ...sim.metrics import status_notes
    from ..experiment import run_controller

    start = time.perf_counter()
    row: dict[str, Any] = {"sample": task.sample, "controller": task.controller, **task.values}
    if os.environ.get(_TEST_KILL) == f"{task.sample}:{task.controller}":
        os.kill(os.getpid(), signal.SIGKILL)  # test hook: stands in for the OOM killer
    try:
        scenario = Scenario.from_dict(task.table, source=task.source, base_dir=task.base_dir)
        for key, value in task.values.items():
            try:
                scenario = scenario.with_value(key, value, origin=vary_label(key))
            except MmctrlError as exc:
                raise _InvalidDraw(exc) from None
        result = run_controller(scenario, task.controller)
        m = result.metrics
        # a diverged run's metrics are None (not comparable), as for an error row
        row.update({k: None if m[k] is None else float(m[k]) for k in METRICS})
        row.update(actuator_columns(m))
        row["t_end"] = float(m["duration"])
        row["status"] = str(m["status"])
        # a finished run says what it sat at (saturated, out of range, at a QP bound, ...)
        ok = m["status"] == "ok"
        row["message"] = (
            ", ".join(status_notes(m)) if ok else one_line(result.log.meta.get("message", ""))
        )
    except Exception as exc:  # a sweep records every failure as a row
        row.update(dict.fromkeys(METRICS))
        row.update(actuator_columns(None))
        row["t_end"] = None
        row["status"] = "error"
        if isinstance(exc, _InvalidDraw):
            prefix = INVALID_DRAW
        else:
            prefix = "" if isinstance(exc, MmctrlError) else f"{type(exc).__name__}: "
        row["message"] = one_line(f"{prefix}{exc}")
    row["wall_s"] = time.perf_counter() - start
    return row


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.5)


def worker_init(parent: int) -> None:
    """Local workers (of a sweep or a tuning): leave Ctrl-C to the parent process ``parent``,
    and exit if it dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def default_workers() -> int:
    """The local engine's default number of workers: the cores this process may use."""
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


def actuator_columns(metrics: dict[str, Any] | None) -> dict[str, Any]:
    """The :data:`~mmctrl.studies.sweep.table.ACTUATOR` cells and ``saturated`` of a run's
    ``metrics`` (None: a run without metrics, every cell empty)."""
    from ...sim.metrics import saturation_peak

    if metrics is None or metrics.get("saturation") is None:
        return {**dict.fromkeys(ACTUATOR), "saturated": ""}
    fraction, name = saturation_peak(metrics["saturation"])
    return {
        "peak_tau_cmd": float(metrics["peak_tau_cmd"]),
        "peak_tau": float(metrics["peak_tau"]),
        "saturation": fraction,
        "saturated": name,
    }


def died_row(task: SweepTask, cause: str) -> dict[str, Any]:
    """The error row of ``task`` whose worker died under it, naming the ``cause``."""
    row: dict[str, Any] = {"sample": task.sample, "controller": task.controller, **task.values}
    row.update(dict.fromkeys(METRICS))
    row.update(actuator_columns(None))
    row.update(t_end=None, status="error", wall_s=None)
    row["message"] = one_line(
        f"{cause}; not retried on resume unless --retry-errors (retry_errors=True)"
    )
    return row


def local_rows(tasks: Iterator[SweepTask], workers: int) -> Generator[dict[str, Any], None, None]:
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
                yield died_row(task, alone)


def _pool_rows(
    tasks: Iterator[SweepTask], workers: int, lost: list[SweepTask]
) -> Generator[dict[str, Any], None, str | None]:
    """Run ``tasks`` on one process pool; None when all ran, or the cause of a worker's
    death, with the tasks it took down appended to ``lost`` (the rest stay in ``tasks``)."""
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=worker_init,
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


def dask_client(address: str, timeout: float | None = None) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address`` (``tcp://HOST:PORT``), of a
    sweep or a tuning; SweepError (one line) if the package is missing or it cannot
    connect within ``timeout`` seconds (default :data:`mmctrl.limits.SCHEDULER_TIMEOUT`).

    Dask bounds its connect by ``timeout`` but not the handshake that follows it (a
    listener that accepts and stays silent waits forever; one that sends garbage or a
    1 TiB frame header fails inside ``Client.__init__`` and leaves a client whose
    ``__del__`` blocks 30 s). So the handshake is first made once on a connection of its
    own, bounded by ``timeout``, and only a peer that completes it gets a ``Client``
    (whose own connect, handshake and first replies Dask bounds by the same timeout).
    """
    seconds = check_scheduler(address, timeout)
    from distributed import Client

    try:
        return Client(address, set_as_default=False, timeout=seconds)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"cannot connect to the Dask scheduler {address}: {exc}") from None


def check_scheduler(address: str, timeout: float | None = None) -> float:
    """Connect to the Dask scheduler at ``address`` and complete Dask's handshake within
    ``timeout`` seconds (default :data:`mmctrl.limits.SCHEDULER_TIMEOUT`; returned), on a
    private event loop in a thread of its own, then drop the connection. SweepError (one
    line) on any failure: the package missing, a closed port, a silent listener, garbage,
    a huge frame header."""
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    from ...limits import SCHEDULER_TIMEOUT

    try:
        from distributed.comm import connect
    except ImportError:
        raise SweepError(
            "--scheduler needs the package distributed (pip install distributed)"
        ) from None
    seconds = SCHEDULER_TIMEOUT if timeout is None else float(timeout)

    async def probe() -> None:
        comm = await asyncio.wait_for(connect(address, timeout=seconds), seconds)
        comm.abort()

    with ThreadPoolExecutor(1, thread_name_prefix="mmctrl-dask-probe") as pool:
        try:
            pool.submit(asyncio.run, probe()).result()
        except (TimeoutError, asyncio.TimeoutError):
            raise SweepError(
                f"cannot connect to the Dask scheduler {address}: no Dask handshake within "
                f"{seconds:g} s (mmctrl.limits.SCHEDULER_TIMEOUT); is it a Dask scheduler?"
            ) from None
        except Exception as exc:  # garbage, a huge frame header (MemoryError), a reset
            reason = one_line(f"{type(exc).__name__}: {exc}")
            raise SweepError(
                f"cannot connect to the Dask scheduler {address}: {clip(reason)}"
            ) from None
    return seconds


def dask_rows(tasks: Iterator[SweepTask], address: str) -> Generator[dict[str, Any], None, None]:
    """Rows of ``tasks`` run on a Dask cluster; a bounded number in flight at a time. A
    task whose workers the scheduler saw die (KilledWorker) is an error row.

    ``address``: the scheduler's, ``tcp://HOST:PORT``; it is connected to at once
    (:func:`dask_client`), before the first row is asked for.
    """
    return _dask_stream(tasks, address, dask_client(address))


def _dask_stream(
    tasks: Iterator[SweepTask], address: str, client: Any
) -> Generator[dict[str, Any], None, None]:
    from distributed import as_completed as dask_completed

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
                row = died_row(task, one_line(f"KilledWorker: {exc}"))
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
