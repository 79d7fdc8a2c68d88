"""Timing helpers shared by the benchmarks (open loop now, closed loop later).

The figure of merit is the *overhead ratio*: the wall time of a simulation divided by the
bare Pinocchio cost of its dynamics evaluations, i.e. the time of ``crba`` plus
``nonLinearEffects`` on the same model, measured in the same process, times the number
of evaluations. A ratio of 1 would mean the simulation costs nothing beyond those two
calls. Measuring the bare cost in the same process (right before and after the run)
cancels most of the machine's speed and load from the ratio; wall seconds still move
with both.
"""

from __future__ import annotations

import gc
import os
import platform
import statistics
import sys
import time
import timeit
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pinocchio as pin

__all__ = [
    "bare_pinocchio_cost",
    "machine_info",
    "median_time",
    "overhead_ratio",
    "stopwatch",
]


def median_time(
    fn: Callable[[], object],
    *,
    number: int = 1000,
    repeat: int = 15,
    timer: Callable[[], float] = time.perf_counter,
) -> float:
    """Median over ``repeat`` timeit loops of ``number`` calls of ``fn``: seconds per call.

    ``timer=time.process_time`` counts this process's CPU time instead of wall time (less
    sensitive to other processes taking the cores, not to a busy hyperthread sibling).
    """
    loops = timeit.repeat(fn, number=number, repeat=repeat, timer=timer)
    return statistics.median(loops) / number


def bare_pinocchio_cost(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    *,
    number: int = 2000,
    repeat: int = 15,
    timer: Callable[[], float] = time.perf_counter,
) -> float:
    """Seconds of one ``crba`` plus one ``nonLinearEffects`` at ``(q, v)`` from Python.

    The median of ``repeat`` timeit loops of ``number`` pairs of calls, on a fresh
    ``pin.Data`` (the calls' Python-binding overhead is part of the bare cost).
    """
    data = model.createData()
    q = np.array(q, dtype=float)
    v = np.array(v, dtype=float)
    crba, nle = pin.crba, pin.nonLinearEffects

    def pair() -> None:
        crba(model, data, q)
        nle(model, data, q, v)

    return median_time(pair, number=number, repeat=repeat, timer=timer)


@contextmanager
def stopwatch(out: dict[str, float], key: str = "wall") -> Iterator[None]:
    """``with stopwatch(d): ...`` stores the elapsed wall seconds in ``d[key]`` and this
    process's CPU seconds in ``d[key + "_cpu"]``.

    The garbage collector runs first, so a collection owed by earlier work is not billed
    to the timed block.
    """
    gc.collect()
    start, start_cpu = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        out[key] = time.perf_counter() - start
        out[key + "_cpu"] = time.process_time() - start_cpu


def overhead_ratio(
    run: Callable[[], int],
    bare: Callable[[], tuple[float, float]],
    *,
    repeat: int = 3,
) -> dict[str, Any]:
    """Time ``run`` (returns its number of dynamics evaluations) ``repeat`` times.

    ``bare()`` returns the bare cost per evaluation ``(wall, cpu)`` in seconds; it is
    measured before and after every run, and each run's ratio uses the mean of the two
    measurements around it. Medians over the repetitions are reported (wall and CPU).
    """
    walls, cpus, bares, bares_cpu, ratios, ratios_cpu = [], [], [], [], [], []
    evaluations = 0
    after = bare()
    for _ in range(repeat):
        before = after
        timings: dict[str, float] = {}
        with stopwatch(timings):
            evaluations = run()
        after = bare()
        b, b_cpu = 0.5 * (before[0] + after[0]), 0.5 * (before[1] + after[1])
        walls.append(timings["wall"])
        cpus.append(timings["wall_cpu"])
        bares.append(b)
        bares_cpu.append(b_cpu)
        ratios.append(timings["wall"] / (b * evaluations))
        ratios_cpu.append(timings["wall_cpu"] / (b_cpu * evaluations))
    med = statistics.median
    return {
        "repeat": repeat,
        "evaluations": evaluations,
        "wall_s": med(walls),
        "wall_s_all": walls,
        "cpu_s": med(cpus),
        "bare_s_per_evaluation": med(bares),
        "bare_cpu_s_per_evaluation": med(bares_cpu),
        "ratio": med(ratios),
        "ratio_all": ratios,
        "ratio_cpu": med(ratios_cpu),
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, Any]:
    """Where a figure was measured: CPU, core count, load, library versions, BLAS hints."""
    info: dict[str, Any] = {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "platform": platform.platform(),
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        "MMCTRL_PURE_PYTHON": os.environ.get("MMCTRL_PURE_PYTHON"),
    }
    try:
        info["load_average_1min"] = round(os.getloadavg()[0], 2)
    except OSError:
        info["load_average_1min"] = None
    try:
        import numba

        info["numba"] = numba.__version__
    except ImportError:
        info["numba"] = None
    return info
