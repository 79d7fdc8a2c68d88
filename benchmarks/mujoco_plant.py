"""Cost of one 1 ms control step on the MuJoCo plant beside the reduced plant.

For each robot (dual-arm, tiago_dual), from a moving start (v = 0.3 m/s, omega = 0.2 rad/s,
gravity held at the joints, the wheels driven), the median over timeit loops of one control
step of ``--dt`` with the torque held:

* **reduced**: :class:`mmctrl.plants.reduced.TruePlant`'s in-place RK4 step (the simulator's inner
  step: ``crba`` + ``nonLinearEffects`` + the kernels, four stages), on its fast path;
* **mujoco**: :meth:`mmctrl.plants.mujoco.MujocoPlant.advance` then ``state()`` (what the
  simulator will call per tick), RK4 at h = 1 ms by default;
* **mj_step**: MuJoCo's bare ``mj_step`` (no mmctrl code), for the binding's share;
* **validity**: what ``advance`` does after MuJoCo's step: the state read into mmctrl's
  coordinates and the validity signals (MuJoCo's kinematics, collision and velocities of
  the new state, then one kernel call, :mod:`mmctrl.kernels.mujoco`); ``validity()``
  itself only returns them.

The ratio ``mujoco / reduced`` is measured in the same process, both loops interleaved.

``--closed-loop`` measures instead the whole closed loop through the simulator
(:func:`mmctrl.sim.simulate.simulate`: controller, plant, logging, and on MuJoCo the validity
signals of every tick) for Case A (dual arm, HSMNN) and tiago-dual-circle (CTC), started on
the reference with no uncertainty (from the scenarios' own starts both tip over on MuJoCo
within 0.1 s), ``--duration`` seconds on each plant, alternating: wall microseconds per
control step and the real-time factor (simulated over wall seconds), the best of
``--repeat`` runs; also the process's CPU microseconds per step (best of the runs), whose
ratio is the steadier figure on a machine shared with other work.

    python benchmarks/mujoco_plant.py           # table
    python benchmarks/mujoco_plant.py --json    # one JSON object
    python benchmarks/mujoco_plant.py --closed-loop --duration 2
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))

from _timing import machine_info, median_time  # noqa: E402

from mmctrl.errors import RobotWarning  # noqa: E402
from mmctrl.model.dynamics import ReducedDynamics  # noqa: E402
from mmctrl.model.robot import load_robot  # noqa: E402
from mmctrl.plants.mujoco import MujocoPlant, MujocoSettings  # noqa: E402
from mmctrl.plants.reduced import TruePlant  # noqa: E402
from mmctrl.studies import assembly  # noqa: E402


def measure(name: str, dt: float, number: int, repeat: int) -> dict[str, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotWarning)
        robot = load_robot(name, visuals=False)
    dyn = ReducedDynamics(robot)
    coords = robot.neutral_coordinates()
    eta = np.zeros(robot.n)
    eta[:2] = (0.3, 0.2)
    gravity = dyn.terms(robot.configuration(coords), np.zeros(robot.n)).Gbar
    tau = np.linalg.solve(dyn.Bbar, gravity)
    tau[:2] += (0.3 * robot.radius, 0.1 * robot.radius)

    reduced = TruePlant(robot)
    stepper = reduced.shared_stepper()
    assert stepper is not None
    stepper.load(coords, eta)

    def reduced_step() -> None:
        stepper.advance(tau, dt)

    plant = MujocoPlant(robot, settings=MujocoSettings())
    plant.reset(coords, eta)

    def mujoco_step() -> None:
        plant.advance(tau, dt)
        plant.state()

    import mujoco

    steps = int(round(dt / plant.model.opt.timestep))

    def bare_step() -> None:
        mujoco.mj_step(plant.model, plant.data, steps)

    reduced_step(), mujoco_step()  # warm-up (numba kernels load)
    out: dict[str, float] = {"reduced_us": 0.0, "mujoco_us": 0.0}
    rounds = 3
    for _ in range(rounds):  # interleaved, so both see the same machine load
        out["reduced_us"] += median_time(reduced_step, number=number, repeat=repeat) / rounds
        out["mujoco_us"] += median_time(mujoco_step, number=number, repeat=repeat) / rounds
    out["mj_step_us"] = median_time(bare_step, number=number, repeat=repeat)
    out["validity_us"] = median_time(plant._update, number=number // 4 or 1, repeat=repeat)
    for key in list(out):
        out[key] *= 1e6
    out["ratio"] = out["mujoco_us"] / out["reduced_us"]
    out["nv_mujoco"] = float(plant.model.nv)
    return out


#: the closed-loop cases: scenario -> controller
CLOSED_LOOP = {"case-a": "hsmnn", "tiago-dual-circle": "ctc"}


def closed_loop(
    scenario_name: str, controller: str, duration: float, repeat: int
) -> dict[str, Any]:
    """Both plants' closed loop (see the module docstring): per plant ``us_per_step``,
    ``realtime_factor`` and the run's ``status``."""
    import time

    from mmctrl import load_scenario
    from mmctrl.sim.simulate import simulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotWarning)
        scenario = load_scenario(scenario_name).with_value("duration", duration)
        scenario = scenario.with_value("uncertainty", [])
        built = assembly.build(scenario)
    robot, reference = built.robot, built.reference
    start = reference.sample(0.0)
    coords = robot.coordinates(tuple(start.base.pose), dict(zip(robot.arm_joints, start.q_d)))
    eta = np.concatenate([[start.base.v, start.base.omega], start.dq_d])
    out: dict[str, Any] = {}
    best: dict[str, float] = {}
    for _ in range(repeat):
        for engine in ("reduced", "mujoco"):
            plant = assembly.make_plant(scenario.with_value("plant.engine", engine), built)
            ctrl = assembly.make_controller(scenario, controller, ReducedDynamics(robot))
            t0, c0 = time.perf_counter(), time.process_time()
            log = simulate(plant, ctrl, reference, coords, eta, duration=duration, dt=scenario.dt)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            steps = len(log.t) - 1
            best[engine + "_cpu"] = min(best.get(engine + "_cpu", float("inf")), cpu)
            if wall < best.get(engine, float("inf")):
                best[engine] = wall
                out[engine] = {
                    "us_per_step": wall / steps * 1e6,
                    "realtime_factor": steps * scenario.dt / wall,
                    "status": log.status,
                    "max_slip": float(np.max(log.signals["slip_right"]))
                    if "slip_right" in log.signals
                    else None,
                }
    for engine in ("reduced", "mujoco"):
        out[engine]["cpu_us_per_step"] = best[engine + "_cpu"] / steps * 1e6
    out["ratio"] = out["mujoco"]["us_per_step"] / out["reduced"]["us_per_step"]
    out["cpu_ratio"] = out["mujoco"]["cpu_us_per_step"] / out["reduced"]["cpu_us_per_step"]
    out["controller"] = controller
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["dual-arm", "tiago_dual"])
    parser.add_argument("--dt", type=float, default=1e-3, help="control period [s]")
    parser.add_argument("--number", type=int, default=300, help="steps per timeit loop")
    parser.add_argument("--repeat", type=int, default=7, help="timeit loops")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--closed-loop", action="store_true", help="the closed loops instead")
    parser.add_argument("--duration", type=float, default=2.0, help="closed loop: seconds")
    args = parser.parse_args(argv)
    if args.closed_loop:
        loops = {
            name: closed_loop(name, ctrl, args.duration, min(args.repeat, 3))
            for name, ctrl in CLOSED_LOOP.items()
        }
        if args.json:
            print(json.dumps({"machine": machine_info(), "closed_loop": loops}, indent=1))
            return 0
        print(f"closed loop from the reference, {args.duration:g} s (best of runs)")
        print(
            f"{'case':<18} {'ctrl':<6} {'reduced us':>10} {'RTF':>6} {'mujoco us':>10} "
            f"{'RTF':>6} {'ratio':>6}   {'cpu us: reduced':>15} {'mujoco':>7} {'ratio':>6}"
        )
        for name, row in loops.items():
            red, mj = row["reduced"], row["mujoco"]
            print(
                f"{name:<18} {row['controller']:<6} {red['us_per_step']:10.1f} "
                f"{red['realtime_factor']:6.2f} {mj['us_per_step']:10.1f} "
                f"{mj['realtime_factor']:6.2f} {row['ratio']:6.2f}   "
                f"{red['cpu_us_per_step']:15.1f} {mj['cpu_us_per_step']:7.1f} "
                f"{row['cpu_ratio']:6.2f}  ({mj['status']})"
            )
        return 0
    results: dict[str, Any] = {
        name: measure(name, args.dt, args.number, args.repeat) for name in args.robots
    }
    if args.json:
        print(json.dumps({"machine": machine_info(), "results": results}, indent=1))
        return 0
    print(f"one control step of {args.dt * 1e3:g} ms (median of timeit loops, µs)")
    print(f"{'robot':<12} {'reduced':>9} {'mujoco':>9} {'ratio':>7} {'mj_step':>9} {'validity':>9}")
    for name, row in results.items():
        print(
            f"{name:<12} {row['reduced_us']:9.1f} {row['mujoco_us']:9.1f} {row['ratio']:7.2f} "
            f"{row['mj_step_us']:9.1f} {row['validity_us']:9.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
