"""The PNG figures of a command, drawn in a worker process while the command goes on.

A :class:`FigureDrawer` forks a worker at the start of a command (``mmctrl run``,
``compare``): the worker imports matplotlib (about 0.7 s of CPU) and makes the figures'
axes (:func:`mmctrl.reports.plotting.prepare`, a third of their drawing) while the command
simulates, takes the runs' results when they are done (:meth:`FigureDrawer.submit`) and
draws the figures (:func:`mmctrl.reports.plotting.render_figures`), with a helper it forks
then, the two taking them from one queue, while the command writes
its logs, CSVs and metrics, builds its replay or runs its studies; :meth:`FigureDrawer.write`
waits for the PNG bytes and writes them (atomically, through :mod:`mmctrl.outputs`) in the
command's own process. The worker writes no file, so a killed worker leaves nothing behind.
The files are the ones :func:`~mmctrl.reports.plotting.all_figures` writes, byte for byte.

The worker never outlives the command: it dies with its parent (``PR_SET_PDEATHSIG`` on
Linux, and it exits when the pipe to its parent closes), ignores Ctrl-C (the terminal's
SIGINT goes to the whole process group: the command stops it), and :meth:`FigureDrawer.close`
kills and reaps it on every way out of the command.

The figures are drawn in the command's process instead (the same bytes) where a fork is not
safe or not there: outside Linux, in a process that runs other threads (a fork copies one
thread only), with ``MMCTRL_FIGURE_WORKER=0``, or when the worker fails or dies (a bug in a
figure then raises in the command, as without a worker).
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..outputs import atomic_write_bytes

__all__ = ["FigureDrawer", "worker_possible"]

#: the environment variable that, set to ``0``, draws the figures in the command's process
ENVIRONMENT = "MMCTRL_FIGURE_WORKER"


def worker_possible() -> bool:
    """Whether a figure worker may be forked here: Linux, no other thread running in this
    process, and ``MMCTRL_FIGURE_WORKER`` not ``0``."""
    return (
        sys.platform.startswith("linux")
        and threading.active_count() == 1
        and os.environ.get(ENVIRONMENT, "1").strip() != "0"
    )


def _die_with(parent: int) -> None:
    """The kernel kills this process when its parent dies (Linux ``prctl``); if the parent
    is already gone, exit now."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(0)


def _serve(conn: Any, other_end: Any, parent: int) -> None:
    """The worker: import the plotting module and prepare the figures' axes
    (:func:`~mmctrl.reports.plotting.prepare`, until the results come) while the parent
    simulates, wait for the results, send back the PNG bytes (``("ok", images)``) or
    ``("error", None)``; never writes a file or prints."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by the fork's caller
    _die_with(parent)
    other_end.close()  # the parent's end: the pipe closes when the parent dies
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):  # hold none of the parent's terminal or pipes
        os.dup2(devnull, fd)
    try:
        from . import plotting  # matplotlib, while the parent simulates

        plotting.prepare(until=conn.poll)  # until the results come: never delays them
        results = conn.recv()
    except BaseException:  # the parent closed the pipe (or is gone): nothing to draw
        os._exit(0)
    try:
        reply: tuple[str, Any] = ("ok", _render_in_two(plotting, results))
    except BaseException:  # a bug in a figure: the parent draws again and raises it
        reply = ("error", None)
    with contextlib.suppress(BaseException):
        conn.send(reply)
    os._exit(0)


def _render_in_two(plotting: Any, results: Mapping[str, Any]) -> dict[str, bytes]:
    """Every figure of ``results``, drawn by this worker and a helper forked from it
    (matplotlib imported, the figures prepared and the results in memory already: it
    costs a fork), so that two free cores draw them in about half the time; by file name,
    in the order of :func:`~mmctrl.reports.plotting.figure_files`. Raises if either fails.

    The two share a queue (a pipe holding the figures' numbers, largest first,
    :func:`~mmctrl.reports.plotting.largest_first`): each takes the next figure when it is
    done with one, so neither waits for the other however the figures' times fall."""
    import pickle

    files = plotting.figure_files(results)
    number = {file: k for k, file in enumerate(files)}
    queue_read, queue_write = os.pipe()
    order = plotting.largest_first(files)
    os.write(queue_write, b"".join(number[file].to_bytes(2, "big") for file in order))
    os.close(queue_write)  # an empty queue reads as the end

    def mine() -> dict[str, bytes]:
        """Draw figures from the queue until it is empty."""
        images: dict[str, bytes] = {}
        while len(item := os.read(queue_read, 2)) == 2:  # a pipe's read of 2 is atomic
            images.update(plotting.render_figures(results, [files[int.from_bytes(item, "big")]]))
        return images

    read, write = os.pipe()
    me = os.getpid()
    gc.freeze()  # as for the worker: the helper's collections skip the inherited objects
    helper = os.fork()
    if helper == 0:  # the helper: its figures, pickled into the pipe
        status = 1
        try:
            os.close(read)
            _die_with(me)
            data = pickle.dumps(mine())
            with os.fdopen(write, "wb") as out:
                out.write(data)
            status = 0
        finally:
            os._exit(status)
    os.close(write)
    try:
        images = mine()
        with os.fdopen(read, "rb") as pipe:
            data = pipe.read()
    except BaseException:  # not reading its pipe: the helper could wait on it for ever
        os.kill(helper, signal.SIGKILL)
        raise
    finally:
        os.close(queue_read)
        _, status = os.waitpid(helper, 0)
    if status != 0:
        raise RuntimeError("the figures' helper failed")
    images.update(pickle.loads(data))
    return {file: images[file] for file in files if file in images}


class FigureDrawer:
    """The figures of one command: a worker forked now that draws them later
    (:func:`worker_possible`), else drawn in this process by :meth:`write`.

    ``enabled``: whether the command draws figures at all (False: no worker, and
    :meth:`write` writes nothing). Use it as a context manager: leaving the block kills and
    reaps the worker, however the block ends.
    """

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._results: Mapping[str, Any] | None = None
        self._process: Any = None
        self._conn: Any = None
        self._sender: threading.Thread | None = None
        if enabled and worker_possible():
            self._start()

    def _start(self) -> None:
        import multiprocessing

        context = multiprocessing.get_context("fork")
        ours, theirs = context.Pipe()
        for stream in (sys.stdout, sys.stderr):  # the child must not write them again
            with contextlib.suppress(Exception):
                stream.flush()
        process = context.Process(
            target=_serve, args=(theirs, ours, os.getpid()), name="mmctrl-figures", daemon=True
        )
        gc.freeze()  # the worker's collections skip (and so never copy) this process's objects
        # a Ctrl-C between the fork and the worker's ignoring it would print a traceback
        # from the worker: SIGINT waits (here, and in the worker until it ignores it)
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            process.start()
        except OSError:  # no fork (out of processes or memory): draw here
            ours.close()
            theirs.close()
            return
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
            gc.unfreeze()
        theirs.close()
        self._process, self._conn = process, ours

    @property
    def worker_pid(self) -> int | None:
        """The worker's process id (None: the figures are drawn in this process)."""
        return None if self._process is None else self._process.pid

    def submit(self, results: Mapping[str, Any]) -> None:
        """Hand the runs' results (name -> :class:`~mmctrl.studies.experiment.RunResult`)
        to the worker, which starts drawing; returns at once (a thread feeds the pipe)."""
        self._results = results
        if self._conn is None:
            return
        conn = self._conn

        def send() -> None:
            with contextlib.suppress(OSError, ValueError):  # the worker is gone: write() draws
                conn.send(dict(results))

        self._sender = threading.Thread(target=send, name="mmctrl-figures-send", daemon=True)
        self._sender.start()

    def _images(self) -> dict[str, bytes] | None:
        """The worker's PNG bytes, waiting for them; None if it failed or died."""
        if self._conn is None:
            return None
        if self._sender is not None:
            self._sender.join()
        try:
            status, images = self._conn.recv()
        except (EOFError, OSError):
            return None
        return images if status == "ok" else None

    def write(self, out: str | os.PathLike[str]) -> dict[str, Path]:
        """Write the figures of the results given to :meth:`submit` as ``out/<name>.png``
        (the files :func:`~mmctrl.reports.plotting.all_figures` writes); file name -> path.
        Nothing without results or when not ``enabled``.

        ``out``: the output folder."""
        if not self.enabled or not self._results:
            return {}
        images = self._images()
        self.close()
        out = Path(out)
        if images is None:  # no worker, or it failed: draw here (a bug raises here)
            from .plotting import all_figures

            return all_figures(self._results, out)
        return {file: atomic_write_bytes(out / file, data) for file, data in images.items()}

    def close(self) -> None:
        """Kill and reap the worker (if any); the figures not yet written are not drawn."""
        process, conn, sender = self._process, self._conn, self._sender
        self._process = self._conn = self._sender = None
        if process is not None:
            with contextlib.suppress(Exception):
                process.kill()
            process.join()
            with contextlib.suppress(Exception):
                process.close()
        if sender is not None:  # its write fails at once once the worker is gone
            sender.join(5.0)
        if conn is not None:
            conn.close()

    def __enter__(self) -> FigureDrawer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
