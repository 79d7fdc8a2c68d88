"""The QP controller's tick against the CTC tick, in the same process, on TIAGo.

TIAGo dual (17 reduced coordinates, its URDF limits) in closed loop on the reduced plant
at 1 kHz, once per controller and scenario (``tiago-dual-realistic``: joint-space
references; ``tiago-ee``: two end-effector tasks), ``--duration`` seconds each:

* the tick: the process CPU time of the controller's packed tick, the one the simulator
  calls (the compiled tick: the kinematic law, Pinocchio's terms, the QP built in the
  tick's buffer with the torques eliminated, the last tick's active set checked against
  the KKT conditions, proxsuite when that check fails), the median over the run's ticks
  but the first; beside it the same through ``compute`` (its checks, the reference
  sample turned into a row, the signals' dictionary, in another run); for the QP also
  the share of ticks that called proxsuite, the median tick with and without it, the
  median of proxsuite's ``update`` + ``solve`` per call (``QP._solve_level``: the solver
  itself and the copies of its inputs) and its mean iterations on those ticks;
* the closed loop: wall seconds of the whole ``simulate`` (plant, actuators, sensors,
  log; the simulator's packed ticks), microseconds per control step, and the ratio QP /
  CTC.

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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _timing import machine_info  # noqa: E402

from mmctrl.sim.simulate import simulate  # noqa: E402
from mmctrl.studies import assembly  # noqa: E402
from mmctrl.studies.scenario import load_scenario  # noqa: E402

TARGET_US = 60.0  # issue 25: the QP tick on a TIAGo-size robot
SCENARIOS = ("tiago-dual-realistic", "tiago-ee")
NAMES = ("ctc", "qp")


def _timed(fn: Callable[..., Any], into: list[float]) -> Callable[..., Any]:
    """``fn`` that appends its CPU time [s] (``time.process_time``: less moved by other
    processes on a shared machine than wall time) to ``into`` at every call."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        out = fn(*args, **kwargs)
        into.append(time.process_time() - t0)
        return out

    return wrapper


def _parts(scenario_name: str, name: str, duration: float) -> Any:
    scenario = (
        load_scenario(scenario_name)
        .with_value("duration", duration)
        .with_value(f"controllers.{name}", {})
    )
    return scenario, assembly.assemble(scenario, name)


def _simulate(scenario: Any, parts: Any) -> tuple[float, Any]:
    built = parts.built
    t0 = time.perf_counter()
    log = simulate(
        parts.plant,
        parts.controller,
        built.reference,
        built.coords0,
        built.eta0,
        duration=scenario.duration,
        dt=scenario.dt,
        actuators=parts.actuators,
        sensors=parts.sensors,
    )
    return time.perf_counter() - t0, log


def compute_ticks(scenario_name: str, name: str, duration: float) -> float:
    """The median CPU time [us] of ``compute`` (the simulator calling it every tick)."""
    scenario, parts = _parts(scenario_name, name, duration)
    ctrl = parts.controller
    times: list[float] = []
    ctrl.packed = lambda: None  # type: ignore[method-assign]  # compute() every tick
    ctrl.compute = _timed(ctrl.compute, times)  # type: ignore[method-assign]
    _simulate(scenario, parts)
    return 1e6 * statistics.median(times[1:])


def ticks(scenario_name: str, name: str, duration: float) -> dict[str, float]:
    """Per-tick CPU times [us] of controller ``name``'s packed tick (the simulator's)."""
    scenario, parts = _parts(scenario_name, name, duration)
    ctrl = parts.controller
    times: list[float] = []
    out: dict[str, float] = {}
    solves: list[float] = []
    called: set[int] = set()  # the ticks that called proxsuite
    if name == "qp":  # proxsuite's update + solve (and the copies of its inputs)
        ctrl._solve_level = _timed(ctrl._solve_level, solves)  # type: ignore[method-assign]
        solve_tick = ctrl._solve_tick

        def counted() -> Any:
            called.add(len(times))
            return solve_tick()

        ctrl._solve_tick = counted  # type: ignore[method-assign]
    ctrl._packed_tick = _timed(ctrl._packed_tick, times)  # type: ignore[method-assign]
    _, log = _simulate(scenario, parts)
    out["tick_us"] = 1e6 * statistics.median(times[1:])
    out["compute_us"] = compute_ticks(scenario_name, name, duration)
    out["ticks"] = float(len(times))
    if name == "qp":
        iterations = np.asarray(log.signals["qp_iterations"])
        solved = sorted(k for k in called if k > 0)
        with_solver = [times[k] for k in solved]
        without = [times[k] for k in range(1, len(times)) if k not in called]
        out["solver_share"] = len(with_solver) / max(len(times) - 1, 1)
        out["tick_without_solver_us"] = 1e6 * statistics.median(without) if without else 0.0
        out["tick_with_solver_us"] = 1e6 * statistics.median(with_solver) if with_solver else 0.0
        out["tick_mean_us"] = 1e6 * statistics.fmean(times[1:])
        out["proxsuite_us"] = 1e6 * statistics.median(solves) if solves else 0.0
        out["proxsuite_iterations"] = float(np.mean(iterations[solved])) if solved else 0.0
        out["relaxed_ticks"] = float(ctrl.relaxed_ticks)
    return out


def closed_loop(scenario_name: str, name: str, duration: float) -> dict[str, float]:
    """The whole closed loop of ``name`` as the simulator runs it: wall [s], us per step."""
    scenario, parts = _parts(scenario_name, name, duration)
    wall, _ = _simulate(scenario, parts)
    steps = round(scenario.duration / scenario.dt)
    return {"wall_s": wall, "us_per_step": 1e6 * wall / max(steps, 1)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=0.5, help="closed-loop horizon [s]")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    for scen in SCENARIOS:  # warm-up: numba's kernels loaded, proxsuite imported
        for name in NAMES:
            closed_loop(scen, name, 0.01)
    results: dict[str, dict[str, Any]] = {}
    for scen in SCENARIOS:
        row: dict[str, Any] = {}
        for name in NAMES:
            row[name] = {
                **ticks(scen, name, args.duration),
                **closed_loop(scen, name, args.duration),
            }
        qp, ctc = row["qp"], row["ctc"]
        row["tick_ratio"] = qp["tick_us"] / ctc["tick_us"]
        row["closed_loop_ratio"] = qp["wall_s"] / ctc["wall_s"]
        results[scen] = row
    summary = {
        "machine": machine_info(),
        "robot": "tiago_dual (17 reduced coordinates)",
        "duration_s": args.duration,
        "results": results,
        "target_us": TARGET_US,
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"TIAGo, {args.duration:g} s closed loops at 1 kHz on the reduced plant")
    for scen, row in results.items():
        qp, ctc = row["qp"], row["ctc"]
        print(f"{scen}:")
        print(f"  ctc tick                  {ctc['tick_us']:8.1f} us   (compute: "
              f"{ctc['compute_us']:.1f} us)")  # fmt: skip
        print(f"  qp tick                   {qp['tick_us']:8.1f} us   (target {TARGET_US:g} us; "
              f"mean {qp['tick_mean_us']:.1f} us; compute: {qp['compute_us']:.1f} us)")  # fmt: skip
        print(f"    ticks without proxsuite {qp['tick_without_solver_us']:8.1f} us   "
              f"({100 * (1 - qp['solver_share']):.0f} % of ticks)")  # fmt: skip
        print(f"    ticks with proxsuite    {qp['tick_with_solver_us']:8.1f} us   "
              f"({100 * qp['solver_share']:.0f} %)")  # fmt: skip
        print(f"    proxsuite update+solve  {qp['proxsuite_us']:8.1f} us   (per call, "
              f"{qp['proxsuite_iterations']:.1f} iterations per solver tick)")  # fmt: skip
        print(f"  tick ratio qp / ctc       {row['tick_ratio']:8.1f}")
        print(f"  closed loop: ctc {ctc['us_per_step']:.1f} us/step, qp {qp['us_per_step']:.1f} "
              f"us/step, ratio {row['closed_loop_ratio']:.1f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
