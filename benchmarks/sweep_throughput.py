"""Sweep throughput: the same sweep with 1 local worker and with 2, in one session.

A sweep of ``--samples`` (32) random variants of ``--scenario`` (default ``case-a`` at its
own 20 s: the masses added to the platform and to the right arm's second link, and HSMNN's
``k_v``, varied; ``case-b`` varies the base mass and ``k_v``) with ``--controllers`` (case-a:
bsc, hsmnn; case-b: ctc, hsmnn), run by :func:`mmctrl.studies.sweep.run_sweep` once per worker
count into a temporary folder (figures off). Reported per worker count: wall seconds of the
whole sweep (worker start-up included), the start-up (time to the first row), runs per
second and their ratio to the first count's, the same in steady state (the rows after the
first one per worker, over the time they took), and the summed per-run wall time over the
sweep's wall time (the parallelism actually obtained)::

    python benchmarks/sweep_throughput.py                 # table (case-a, 32 samples)
    python benchmarks/sweep_throughput.py --json          # one JSON object
    python benchmarks/sweep_throughput.py --scenario case-b --samples 8 --duration 1
    python benchmarks/sweep_throughput.py --repeat 3     # best of 3 interleaved rounds

On 2 cores expect a ratio of about 1.8 for 2 workers against 1 when nothing else runs on
the machine (the load average is reported). Starting the workers (a fresh Python each,
importing mmctrl, Pinocchio and numba, loading the cached kernels) costs about 0.7 s
whatever their number, so a sweep must be long against that for the ratio to show the
parallel throughput: a Case A run takes about 0.6 s (two controllers, 64 runs: about 40 s
on one worker), a Case B run 0.15 s.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))

from _timing import machine_info  # noqa: E402

from mmctrl.studies.scenario import load_scenario  # noqa: E402
from mmctrl.studies.sweep import run_sweep  # noqa: E402

#: per scenario: what varies, the default controllers
SWEEPS: dict[str, tuple[dict[str, str], str]] = {
    "case-a": (
        {
            "uncertainty.0.link_mass.base_link": "uniform(0, 100)",
            "uncertainty.0.link_mass.right_arm_link2": "uniform(0, 40)",
            "controllers.hsmnn.k_v": "uniform(2, 20)",
        },
        "bsc,hsmnn",
    ),
    "case-b": (
        {
            "uncertainty.0.link_mass.base_link": "uniform(0, 40)",
            "controllers.hsmnn.k_v": "uniform(2, 20)",
        },
        "ctc,hsmnn",
    ),
}


def measure(
    case: str, samples: int, duration: float | None, controllers: list[str], workers: int
) -> dict[str, Any]:
    """One sweep with ``workers`` local processes: wall time, runs/s, parallelism.

    ``startup_s``: from the call to the first row (worker processes, imports, the first
    run); ``steady_runs_per_s``: the rows after the first ``workers`` over the time they
    took to arrive (start-up excluded).
    """
    scenario = load_scenario(case)
    if duration is not None:
        scenario = scenario.with_value("duration", duration)
    arrivals: list[float] = []
    with tempfile.TemporaryDirectory(prefix="mmctrl-sweep-bench-") as out:
        start = time.perf_counter()
        result = run_sweep(
            scenario,
            SWEEPS[case][0],
            samples,
            controllers,
            workers=workers,
            out=out,
            seed=0,
            progress=False,
            figures=False,
            on_row=lambda row: arrivals.append(time.perf_counter()),
        )
        wall = time.perf_counter() - start
    runs = len(result.rows)
    busy = sum(float(r["wall_s"]) for r in result.rows)
    first = min(workers, runs) - 1
    steady = (runs - 1 - first) / (arrivals[-1] - arrivals[first]) if runs - 1 > first else None
    return {
        "workers": workers,
        "runs": runs,
        "wall_s": wall,
        "runs_per_s": runs / wall,
        "startup_s": arrivals[0] - start,
        "steady_runs_per_s": steady,
        "run_wall_s_median": sorted(float(r["wall_s"]) for r in result.rows)[runs // 2],
        "parallelism": busy / wall,
        "statuses": sorted({str(r["status"]) for r in result.rows}),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", choices=sorted(SWEEPS), default="case-a")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument(
        "--duration", type=float, default=None, help="scenario duration [s] [its own]"
    )
    parser.add_argument(
        "--controllers", default=None, help="[case-a: bsc,hsmnn; case-b: ctc,hsmnn]"
    )
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument(
        "--repeat", type=int, default=1, help="rounds (worker counts interleaved); best kept"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    names = args.controllers or SWEEPS[args.scenario][1]
    controllers = [c.strip() for c in names.split(",") if c.strip()]
    measure(args.scenario, 1, 0.05, controllers, 1)  # warm-up: numba compiles its cache if it must
    best: dict[int, dict[str, Any]] = {}
    rounds: list[list[dict[str, Any]]] = []
    for _ in range(max(1, args.repeat)):
        rounds.append([])
        for k in args.workers:
            r = measure(args.scenario, args.samples, args.duration, controllers, k)
            r["load_average_1min_after"] = round(os.getloadavg()[0], 2)
            rounds[-1].append(r)
            if k not in best or r["runs_per_s"] > best[k]["runs_per_s"]:
                best[k] = r
    results = [best[k] for k in args.workers]
    for r in results:
        r["steady_ratio"] = r["steady_runs_per_s"] / results[0]["steady_runs_per_s"]
    for one in rounds:  # the ratio within each round too: the machine's speed drifts
        for r in one:
            r["ratio_in_round"] = r["runs_per_s"] / one[0]["runs_per_s"]
    base = results[0]["runs_per_s"]
    for r in results:
        r["ratio"] = r["runs_per_s"] / base
    data = {
        "machine": machine_info(),
        "sweep": {
            "scenario": args.scenario,
            "samples": args.samples,
            "duration": args.duration or load_scenario(args.scenario).duration,
            "controllers": controllers,
            "vary": SWEEPS[args.scenario][0],
        },
        "results": results,
        "rounds": rounds,
    }
    if args.json:
        print(json.dumps(data))
        return 0
    print(
        f"{args.scenario}, {args.samples} samples x {len(controllers)} controllers, "
        f"{data['sweep']['duration']:g} s "
        f"(load average {data['machine']['load_average_1min']})"
    )
    print(
        f"{'workers':>7} {'runs':>5} {'wall [s]':>9} {'start [s]':>9} {'runs/s':>7} "
        f"{'ratio':>6} {'steady/s':>8} {'ratio':>6} {'parallel':>8}"
    )
    for r in results:
        print(
            f"{r['workers']:>7} {r['runs']:>5} {r['wall_s']:>9.2f} {r['startup_s']:>9.2f} "
            f"{r['runs_per_s']:>7.3f} {r['ratio']:>6.2f} {r['steady_runs_per_s']:>8.3f} "
            f"{r['steady_ratio']:>6.2f} {r['parallelism']:>8.2f}"
        )
    if len(rounds) > 1:
        for i, one in enumerate(rounds):
            ratios = ", ".join(f"{r['workers']}: {r['ratio_in_round']:.2f}" for r in one)
            print(f"round {i + 1} ratios: {ratios}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
