"""The QP controller's tick against the CTC tick, in the same process, on TIAGo.

TIAGo dual (``tiago-dual-realistic``: 17 reduced coordinates, its URDF limits) in closed
loop on the reduced plant for ``--duration`` seconds at 1 kHz, once per controller. Per
tick: the process CPU time of the controller's ``compute`` (the QP's split into its parts: the
kinematic law, building the QP's matrices (Pinocchio's ``crba``, ``nonLinearEffects``,
Jacobians and centroidal map, numpy), and proxsuite's ``update`` + ``solve``), the median
over the run's ticks but the first; and the closed loop's wall time (the whole
``simulate``: plant, actuators, sensors, log), with the ratio QP / CTC.

    python benchmarks/qp_tick.py                 # table
    python benchmarks/qp_tick.py --json          # one JSON object
    python benchmarks/qp_tick.py --duration 0.1  # quicker
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _timing import machine_info  # noqa: E402

from mmctrl.sim.simulate import simulate  # noqa: E402
from mmctrl.studies import assembly  # noqa: E402
from mmctrl.studies.scenario import load_scenario  # noqa: E402

TARGET_US = 60.0  # issue 25: the QP tick on a TIAGo-size robot


def _timed(fn: Callable[..., Any], into: list[float]) -> Callable[..., Any]:
    """``fn`` that appends its CPU time [s] (``time.process_time``: less moved by other
    processes on a shared machine than wall time) to ``into`` at every call."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        out = fn(*args, **kwargs)
        into.append(time.process_time() - t0)
        return out

    return wrapper


def run(name: str, duration: float) -> dict[str, float]:
    """One closed loop of controller ``name`` on TIAGo: per-tick medians [us], wall [s]."""
    scenario = (
        load_scenario("tiago-dual-realistic")
        .with_value("duration", duration)
        .with_value(f"controllers.{name}", {})
    )
    parts = assembly.assemble(scenario, name)
    ctrl = parts.controller
    ticks: list[float] = []
    if name == "qp":
        problem: list[float] = []
        solve: list[float] = []
        ctrl.problem = _timed(ctrl.problem, problem)  # type: ignore[method-assign]
        ctrl.solve = _timed(ctrl.solve, solve)  # type: ignore[method-assign]
    ctrl.packed = lambda: None  # type: ignore[method-assign]  # compute() every tick
    ctrl.compute = _timed(ctrl.compute, ticks)  # type: ignore[method-assign]
    built = parts.built
    t0 = time.perf_counter()
    simulate(
        parts.plant,
        ctrl,
        built.reference,
        built.coords0,
        built.eta0,
        duration=scenario.duration,
        dt=scenario.dt,
        actuators=parts.actuators,
        sensors=parts.sensors,
    )
    wall = time.perf_counter() - t0
    out = {"tick_us": 1e6 * statistics.median(ticks[1:]), "wall_s": wall, "ticks": len(ticks)}
    if name == "qp":
        out["problem_us"] = 1e6 * statistics.median(problem[1:])
        out["solve_us"] = 1e6 * statistics.median(solve[1:])
        out["relaxed_ticks"] = float(ctrl.relaxed_ticks)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=0.5, help="closed-loop horizon [s]")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    for name in ("ctc", "qp"):  # warm-up: numba's kernels loaded, proxsuite imported
        run(name, 0.01)
    results = {name: run(name, args.duration) for name in ("ctc", "qp")}
    qp, ctc = results["qp"], results["ctc"]
    summary = {
        "machine": machine_info(),
        "robot": "tiago_dual (17 reduced coordinates)",
        "duration_s": args.duration,
        "results": results,
        "tick_ratio": qp["tick_us"] / ctc["tick_us"],
        "closed_loop_ratio": qp["wall_s"] / ctc["wall_s"],
        "target_us": TARGET_US,
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"TIAGo, {args.duration:g} s closed loop at 1 kHz on the reduced plant")
    print(f"  ctc tick (compute)     {ctc['tick_us']:9.1f} us")
    print(f"  qp tick (compute)      {qp['tick_us']:9.1f} us   (target {TARGET_US:g} us)")
    print(f"    building the QP      {qp['problem_us']:9.1f} us")
    print(f"    proxsuite solve      {qp['solve_us']:9.1f} us")
    print(f"  tick ratio qp / ctc    {summary['tick_ratio']:9.1f}")
    print(f"  closed loop: ctc {ctc['wall_s']:.2f} s, qp {qp['wall_s']:.2f} s, ratio "
          f"{summary['closed_loop_ratio']:.1f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
