"""Progress on the terminal: per-run progress bars and the first-run compile notice.

The compiled path's kernels are compiled by numba at their first call and cached on disk
(:mod:`mmctrl.kernels.family`), so the first run in a fresh checkout spends about 20 s compiling
before its first control tick completes. Two things keep that honest:

* :func:`compile_notice` watches the calling thread while a run starts and prints
  :data:`COMPILE_NOTICE` (once per process, on stderr) if that thread is seen inside
  numba's compiler. Loading the kernels from a warm cache does not go through the
  compiler, so nothing is printed then; neither is anything printed on the interpreted path
  (``MMCTRL_PURE_PYTHON=1``), which compiles nothing.
* :func:`progress_factory` opens each run's bar only after its first control period has
  been simulated, i.e. after the controller's and the plant's kernels have been compiled
  or loaded, so the bar's rate and ETA never include compile time.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, TextIO

__all__ = ["COMPILE_NOTICE", "compile_notice", "progress_factory"]

COMPILE_NOTICE = "compiling kernels (first run only, about 20 s)"

#: the module every numba compilation runs through (not entered when loading from cache)
_COMPILER = os.path.join("numba", "core", "compiler.py")
_printed = threading.Event()


def _compiling(thread_id: int) -> bool:
    """True if the thread is inside a function of numba's compiler.

    Not its module body: a warm run imports ``numba.core.compiler`` lazily, on the first
    kernel it loads from the cache, and a slow import (a loaded machine) is no compilation.
    """
    frame = sys._current_frames().get(thread_id)
    while frame is not None:
        code = frame.f_code
        if code.co_filename.endswith(_COMPILER) and code.co_name != "<module>":
            return True
        frame = frame.f_back
    return False


@contextlib.contextmanager
def compile_notice(
    enabled: bool = True, *, stream: TextIO | None = None, poll: float = 0.2
) -> Iterator[None]:
    """Print :data:`COMPILE_NOTICE` once if numba compiles in this thread meanwhile.

    ``enabled``: print at all; ``stream``: where (default stderr); ``poll``: how often [s]
    the thread's stack is looked at.
    """
    if not enabled or _printed.is_set():
        yield
        return
    target = threading.get_ident()
    stop = threading.Event()

    def watch() -> None:
        while not stop.wait(poll):
            if _compiling(target):
                if not _printed.is_set():
                    _printed.set()
                    print(COMPILE_NOTICE, file=stream or sys.stderr, flush=True)
                return

    watcher = threading.Thread(target=watch, name="mmctrl-compile-notice", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        stop.set()
        watcher.join()


def progress_factory(
    enabled: bool, *, bar: Callable[..., Any] | None = None
) -> Callable[[str, int], Callable[[int, int], None]] | None:
    """``factory(name, steps)`` giving a per-tick callback that drives a tqdm bar.

    The bar opens at the first callback after tick 0, so neither compiling nor loading the
    kernels counts in its rate or ETA. ``bar`` replaces ``tqdm.tqdm`` (tests).

    ``enabled``: False gives None (no bars).
    """
    if not enabled:
        return None
    make: Callable[..., Any]
    if bar is None:
        from tqdm import tqdm

        make = tqdm
    else:
        make = bar

    def factory(name: str, steps: int) -> Callable[[int, int], None]:
        current: list[Any] = []

        def update(k: int, n: int) -> None:
            if not current:
                if k == 0 and n > 0:
                    return  # the plant's kernels compile at the first step, after tick 0
                current.append(
                    make(
                        total=steps,
                        initial=k,
                        desc=f"{name:>6}",
                        unit="step",
                        leave=False,
                        mininterval=0.5,
                    )
                )
            progress = current[0]
            if k % 100 == 0 or k == n:
                progress.update(k - progress.n)
                if k == n:
                    progress.close()

        return update

    return factory
