"""Open-loop plant benchmark: how far the simulator is from the bare Pinocchio cost.

For each robot (dual-arm, diff-drive-base) and each path of the plant (compiled: numba kernels;
interpreted: the same functions run by CPython; numpy: the numpy and SciPy
formulas, the specification), a passive simulation (zero torque, from a non-zero velocity) of
``--duration`` seconds at ``--dt`` with classical RK4, through :func:`mmctrl.run_simulation`
with the ``OpenLoop`` controller. Reported: wall seconds, microseconds per control step,
dynamics evaluations (4 per RK4 step), the bare Pinocchio cost per evaluation measured in
the same process (``crba`` + ``nonLinearEffects`` at the initial state, median of timeit
loops before and after the run) and the ratio ``wall / (bare * evaluations)``.

    python benchmarks/open_loop.py            # table
    python benchmarks/open_loop.py --json     # one JSON object
    python benchmarks/open_loop.py --calls    # also the per-call costs of the plant's methods

``ratio cpu`` is the same ratio in process CPU time (less sensitive to other processes);
``ref us`` is what the reference costs per control tick (the simulator builds
``Reference.table`` on the whole grid once; its cost divided by the ticks) and ``w/o ref``
the ratio without it (the reference is not part of the plant).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))

from _timing import (  # noqa: E402
    bare_pinocchio_cost,
    machine_info,
    median_time,
    overhead_ratio,
    stopwatch,
)

from mmctrl.model.dynamics import ReducedDynamics  # noqa: E402
from mmctrl.model.robot import Robot, load_robot  # noqa: E402
from mmctrl.plants.reduced import TruePlant  # noqa: E402
from mmctrl.signals.reference import ArmSinusoids, Circle, Reference  # noqa: E402
from mmctrl.sim.simulate import OpenLoop, rk4_step, simulate  # noqa: E402

ROBOTS = ("dual-arm", "diff-drive-base")
PATHS = ("compiled", "interpreted", "numpy")


def make_plant(robot: Robot, path: str) -> TruePlant:
    plant = TruePlant(robot, path=path)
    assert plant.path == path
    return plant


def initial_state(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """A generic pose and a non-zero reduced velocity (all coordinates move)."""
    joints = {name: 0.4 - 0.3 * i for i, name in enumerate(robot.arm_joints)}
    coords = robot.coordinates((0.3, -0.2, 0.2), joints)
    eta = np.array([1.0, 0.8, *(1.0 - 0.7 * i for i in range(len(robot.arm_joints)))])
    return coords, eta


def still_reference(robot: Robot) -> Reference:
    return Reference(Circle((0.0, 0.0), 1.0, 1.0), ArmSinusoids.zeros(len(robot.arm_joints)))


def run_case(
    robot: Robot, path: str, *, duration: float, dt: float, substeps: int, repeat: int
) -> dict[str, Any]:
    """``repeat`` timed open-loop runs, the bare cost measured before and after each."""
    plant = make_plant(robot, path)
    controller = OpenLoop(ReducedDynamics(robot))
    reference = still_reference(robot)
    coords0, eta0 = initial_state(robot)
    timings: dict[str, float] = {}
    with stopwatch(timings, "warmup"):  # numba import and kernel (cache) loading, first calls
        simulate(plant, controller, reference, coords0, eta0, duration=10 * dt, dt=dt)
    q0 = robot.configuration(coords0)
    v0 = plant.dynamics.S @ eta0
    logs = []

    def run() -> int:
        log = simulate(
            plant, controller, reference, coords0, eta0, duration=duration, dt=dt, substeps=substeps
        )
        logs.append(log)
        return 4 * substeps * (len(log) - 1)

    def bare() -> tuple[float, float]:
        return (
            bare_pinocchio_cost(plant.model, q0, v0),
            bare_pinocchio_cost(plant.model, q0, v0, timer=time.process_time),
        )

    stats = overhead_ratio(run, bare, repeat=repeat)
    log = logs[-1]
    steps = len(log) - 1
    # what the reference costs per control tick (mmctrl.signals.reference, not the plant): the
    # table the simulator builds once per run, per row
    grid = log.t
    ref_cost = median_time(lambda: reference.table(grid), number=3, repeat=5) / grid.size
    energy = [plant.energy(log.coords[k], log.eta[k]) for k in (0, steps)]
    evaluations = stats["evaluations"]
    return {
        "robot": robot.name,
        "path": path,
        "compiled_in_use": plant.dynamics.path == "compiled",
        "duration_s": duration,
        "dt_s": dt,
        "substeps": substeps,
        "control_steps": steps,
        "us_per_control_step": 1e6 * stats["wall_s"] / steps,
        "us_per_evaluation": 1e6 * stats["wall_s"] / evaluations,
        "bare_us_per_evaluation": 1e6 * stats["bare_s_per_evaluation"],
        "warmup_s": timings["warmup"],
        "reference_us_per_step": 1e6 * ref_cost,
        "ratio_without_reference": (stats["wall_s"] - (steps + 1) * ref_cost)
        / (stats["bare_s_per_evaluation"] * evaluations),
        "relative_energy_drift": abs(energy[1] - energy[0]) / abs(energy[0]),
        **stats,
    }


def call_costs(robot: Robot, path: str) -> dict[str, float]:
    """Microseconds per call of the plant's and the reduced model's methods (median)."""
    fast = path == "compiled"
    plant = make_plant(robot, path)
    dyn = plant.dynamics
    coords, eta = initial_state(robot)
    tau = np.linspace(-1.0, 1.0, robot.n)
    q = robot.configuration(coords)
    plant.derivatives(coords, eta, tau)  # first call: kernels loaded
    number = 300 if fast else 100
    calls = {
        "configuration": lambda: robot.configuration(coords),
        "mass": lambda: dyn.mass(q),
        "bias": lambda: dyn.bias(q, eta),
        "mass_and_bias": lambda: dyn.mass_and_bias(q, eta),
        "terms": lambda: dyn.terms(q, eta),
        "acceleration": lambda: plant.acceleration(q, eta, tau),
        "derivatives": lambda: plant.derivatives(coords, eta, tau),
        "rk4_step": lambda: rk4_step(plant, coords, eta, tau, 1e-3),
    }
    out = {name: 1e6 * median_time(fn, number=number, repeat=9) for name, fn in calls.items()}
    out["bare_crba_plus_nle"] = 1e6 * bare_pinocchio_cost(plant.model, q, dyn.S @ eta)
    return out


def _table(results: list[dict[str, Any]]) -> str:
    head = (
        f"{'robot':<16} {'path':<5} {'wall [s]':>9} {'us/step':>9} {'evals':>8} "
        f"{'bare us/eval':>13} {'ratio':>7} {'ratio cpu':>10} {'ref us':>7} {'w/o ref':>8}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(
            f"{r['robot']:<16} {r['path']:<5} {r['wall_s']:>9.3f} {r['us_per_control_step']:>9.1f} "
            f"{r['evaluations']:>8d} {r['bare_us_per_evaluation']:>13.2f} {r['ratio']:>7.2f} "
            f"{r['ratio_cpu']:>10.2f} {r['reference_us_per_step']:>7.2f} "
            f"{r['ratio_without_reference']:>8.2f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds [20]")
    parser.add_argument("--dt", type=float, default=1e-3, help="control period [1e-3 s]")
    parser.add_argument("--substeps", type=int, default=1, help="RK4 steps per period [1]")
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument("--paths", nargs="+", default=list(PATHS), choices=PATHS)
    parser.add_argument(
        "--repeat", type=int, default=3, help="timed runs per case, medians reported [3]"
    )
    parser.add_argument(
        "--pure-repeat", type=int, default=1, help="timed runs per pure-path case [1]"
    )
    parser.add_argument("--calls", action="store_true", help="also time single method calls")
    args = parser.parse_args(argv)

    robots = {name: load_robot(name, visuals=False) for name in args.robots}
    results = [
        run_case(
            robots[name],
            path,
            duration=args.duration,
            dt=args.dt,
            substeps=args.substeps,
            repeat=args.repeat if path == "compiled" else args.pure_repeat,  # interpreted, numpy
        )
        for name in args.robots
        for path in args.paths
    ]
    report: dict[str, Any] = {"machine": machine_info(), "results": results}
    if args.calls:
        report["calls_us"] = {
            f"{name}/{path}": call_costs(robots[name], path)
            for name in args.robots
            for path in args.paths
        }
    by_key = {(r["robot"], r["path"]): r for r in results}
    report["speedup_compiled_vs_interpreted"] = {
        name: by_key[(name, "interpreted")]["wall_s"] / by_key[(name, "compiled")]["wall_s"]
        for name in args.robots
        if (name, "interpreted") in by_key and (name, "compiled") in by_key
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    m = report["machine"]
    print(
        f"{m['cpu']}, {m['cores']} cores, load {m['load_average_1min']}, numpy {m['numpy']}, "
        f"pin {m['pinocchio']}, numba {m['numba']}, OPENBLAS_CORETYPE={m['OPENBLAS_CORETYPE']}"
    )
    print(
        f"open loop, {args.duration:g} s at dt = {args.dt:g} s, RK4 x {args.substeps}; medians of "
        f"{args.repeat} (compiled) / {args.pure_repeat} (interpreted, numpy) runs\n"
    )
    print(_table(results))
    for name, speedup in report["speedup_compiled_vs_interpreted"].items():
        print(f"{name}: compiled path {speedup:.1f}x faster than the interpreted path")
    if args.calls:
        names = list(next(iter(report["calls_us"].values())))
        print("\nper-call costs [us]")
        print(f"{'':<28}" + "".join(f"{n[:13]:>14}" for n in names))
        for key, row in report["calls_us"].items():
            print(f"{key:<28}" + "".join(f"{row[n]:>14.2f}" for n in names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
