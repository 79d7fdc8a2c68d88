"""Progress on the terminal: per-run progress bars and the first-run compile notice.

The compiled path's kernels are compiled by numba at their first call and cached on disk
(:mod:`mmctrl.kernels.family`), so the first run in a fresh checkout spends about 20 s compiling
before its first control tick completes. Two things keep that honest:

* :func:`compile_notice` prints :data:`COMPILE_NOTICE` (once per process, on stderr) when
  numba starts compiling a kernel meanwhile: it listens to numba's ``"numba:compile"``
  event (``numba.core.event``), which numba fires only when a signature is missing from
  the cache, never when a kernel is loaded from it (however slowly, on a loaded machine),
  nor on the interpreted path (``MMCTRL_PURE_PYTHON=1``), which compiles nothing.
  ``mmctrl warmup`` (:mod:`mmctrl.studies.warmup`) compiles every kernel the commands
  reach, so that no later command compiles.
* :func:`progress_factory` opens each run's bar only after its first control period has
  been simulated, i.e. after the controller's and the plant's kernels have been compiled
  or loaded, so the bar's rate and ETA never include compile time.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, TextIO

from ..kernels.family import numba_available, pure_python_forced

__all__ = ["COMPILE_EVENT", "COMPILE_NOTICE", "compile_notice", "progress_factory"]

COMPILE_NOTICE = "compiling kernels (first run only, about 20 s; `mmctrl warmup` does all)"

#: numba's event around each compilation (not fired when a kernel is loaded from its cache)
COMPILE_EVENT = "numba:compile"
_printed = threading.Event()


@contextlib.contextmanager
def compile_notice(enabled: bool = True, *, stream: TextIO | None = None) -> Iterator[None]:
    """Print :data:`COMPILE_NOTICE` once per process if numba compiles meanwhile.

    ``enabled``: print at all; ``stream``: where (default stderr). Without numba, or with
    ``MMCTRL_PURE_PYTHON=1`` (the interpreted path compiles nothing), nothing listens.
    """
    if not enabled or _printed.is_set() or pure_python_forced() or not numba_available():
        yield
        return
    from numba.core import event

    class Notice(event.Listener):
        def on_start(self, ev: Any) -> None:
            if not _printed.is_set():
                _printed.set()
                print(COMPILE_NOTICE, file=stream or sys.stderr, flush=True)

        def on_end(self, ev: Any) -> None:
            pass

    with event.install_listener(COMPILE_EVENT, Notice()):
        yield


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
