"""Tuning throughput: the same tuning with 1 worker and with 2, in one session.

``--trials`` (8) trials of ``--controller`` (ctc) on ``--scenario`` (case-b) at
``--duration`` (2 s), each the mean of ``--train`` (2) training samples (the base mass
varied), run by :func:`mmctrl.studies.tune.run_tune` once per worker count into a temporary folder
(figures off). One worker evaluates in this process; more start that many worker
processes (a fresh Python each, importing mmctrl and loading the cached kernels), so the
start-up is included in the wall time. Reported per worker count: wall seconds, trials per
minute and their ratio to the first count's, and the same in steady state (the trials after
the first batch, over the time they took; ``startup_s`` is the time to the first batch:
the shipped gains' runs, worker start-up and the first trials)::

    python benchmarks/tune_throughput.py            # a table
    python benchmarks/tune_throughput.py --json     # one JSON object
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))

from _timing import machine_info  # noqa: E402

from mmctrl.studies.scenario import load_scenario  # noqa: E402
from mmctrl.studies.tune import run_tune  # noqa: E402

VARY = {"uncertainty.0.link_mass.base_link": "uniform(0, 40)"}


def measure(
    case: str, controller: str, trials: int, train: int, duration: float, workers: int
) -> dict[str, Any]:
    """One tuning with ``workers``: wall time and trials per minute (start-up included)."""
    scenario = load_scenario(case).with_value("duration", duration)
    told: list[float] = []
    with tempfile.TemporaryDirectory(prefix="mmctrl-tune-bench-") as out:
        start = time.perf_counter()
        result = run_tune(
            scenario,
            [controller],
            trials,
            "sse_position",
            out=out,
            vary=VARY,
            train=train,
            workers=workers,
            figures=False,
            progress=lambda name, trial, best: told.append(time.perf_counter()),
        )
        wall = time.perf_counter() - start
    return {
        "workers": workers,
        "trials": result.summary["controllers"][controller]["trials"],
        "wall_s": wall,
        "trials_per_minute": 60.0 * trials / wall,
        # the trials after the first batch, over the time they took (start-up excluded)
        "startup_s": told[workers - 1] - start,
        "steady_trials_per_minute": 60.0 * (trials - workers) / (told[-1] - told[workers - 1])
        if trials > workers
        else None,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="case-b")
    parser.add_argument("--controller", default="ctc")
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--train", type=int, default=2)
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.trials <= max(args.workers):
        parser.error("--trials must be more than the largest --workers (steady state)")
    # warm-up: compile (or load) the kernels once, outside the timings
    measure(args.scenario, args.controller, 1, 1, min(args.duration, 0.05), 1)
    results = [
        measure(args.scenario, args.controller, args.trials, args.train, args.duration, w)
        for w in args.workers
    ]
    for row in results:
        row["ratio"] = row["trials_per_minute"] / results[0]["trials_per_minute"]
        row["steady_ratio"] = (
            row["steady_trials_per_minute"] / results[0]["steady_trials_per_minute"]
        )
    data = {
        "scenario": args.scenario,
        "controller": args.controller,
        "train": args.train,
        "duration": args.duration,
        "machine": machine_info(),
        "results": results,
    }
    if args.json:
        print(json.dumps(data))
    else:
        for row in results:
            print(
                f"{row['workers']} worker(s): {row['trials']} trials in {row['wall_s']:.1f} s, "
                f"{row['trials_per_minute']:.1f} trials/min, ratio {row['ratio']:.2f}; "
                f"start-up {row['startup_s']:.1f} s, steady {row['steady_trials_per_minute']:.1f} "
                f"trials/min, ratio {row['steady_ratio']:.2f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
