"""Closed-loop benchmark: each controller against the true plant, as a ratio to bare Pinocchio.

For Case A (dual arm, circle) and Case B (base, line) of the bundled scenarios, every
registered controller (Case A's file lists only HSMNN and BSC; the others run there with
their robot defaults) is simulated for the scenario's horizon (20 s and 10 s at 1 kHz,
classical RK4 plant; ``--duration`` shortens it) through the public API: the scenario's
plant, nominal model and controller, and :func:`mmctrl.run_simulation` (what
:func:`mmctrl.studies.experiment.run_controller` does, minus the metrics). Reported per case and
controller:

* ``wall_s``: wall seconds of the simulation (median of ``--repeat`` runs);
* ``realtime_factor``: simulated seconds per wall second (above 1: faster than real time);
* ``us_per_step``: microseconds per control step (controller, reference, plant, logging);
* ``pinocchio_ratio``: the step cost over the bare Pinocchio cost of the plant's dynamics
  evaluations, ``wall / (bare * 4 * substeps * steps)``: ``bare`` is ``pin.crba`` plus
  ``pin.nonLinearEffects`` on the plant's model from Python, measured in the same process
  right before and after each run (the median of timeit loops; each run uses the mean of
  the two), and a classical RK4 step evaluates the dynamics 4 times. The controller's own
  evaluation of the nominal model (HSMNN: one crba) is not counted as an evaluation: the
  ratio is conservative.

    python benchmarks/closed_loop.py                # table, both cases, all controllers
    python benchmarks/closed_loop.py --json         # {"case-a": {CONTROLLER: {...}}, "case-b": ...}
    python benchmarks/closed_loop.py --cases case-a --controllers hsmnn ctc --repeat 5
    python benchmarks/closed_loop.py --breakdown    # also: where a step goes (one extra run)
    python benchmarks/closed_loop.py --paths compiled interpreted --duration 2

``--paths interpreted`` also times the controllers' interpreted path (``path="interpreted"``:
the same tick functions run by CPython; the plant stays compiled); ``--paths pure`` runs
everything on the reference path (controller and plant, as ``MMCTRL_PURE_PYTHON=1``).
``--features all`` also runs every case with every actuator and sensor model on
(:data:`ALL_FEATURES`: the URDF's effort and velocity limits with the wheels at 80 N m and
25 rad/s, a 5 ms motor lag, an 8,000 N m/s slew limit, 1 period of actuator latency, pose,
arm and eta noise, wheel and arm encoders, 2 periods of sensor latency: case-a-limited's
actuators plus tiago-dual-realistic's kind of sensors), its rows beside the bare ones
(``--features bare all``; the default is ``bare``); ``pinocchio_ratio`` stays the ratio to
the bare Pinocchio cost, so the two rows' ratios differ by what the models cost.
``--breakdown`` adds one instrumented run per case and controller that times the
controller's ticks (the packed tick of the simulator's fused loop) and the reference
table (built once per run, shown per step); the rest is the plant and the loop (logging
the state, checking the torque). ``--floor`` adds, per case, what a step costs without any
controller maths: a controller whose packed tick writes a zero torque into an output
vector the size of HSMNN's, with HSMNN's signals (``floor/signals``) or none
(``floor/none``). ``--paper`` adds, for NN, SMNN and HSMNN, a row of the paper's law
(``anti_windup = false``, ``NAME/paper``) beside the saturation-aware one (the default)
and prints what the saturation-aware law costs per step over it (issue 24 asks at most
10 %; measured from interleaved runs, the least CPU time of each, :func:`aware_over_paper`);
with ``--features all`` the limits make the aware laws saturate.

    python benchmarks/closed_loop.py --paper --controllers nn smnn hsmnn --features bare all

``--command-filter`` prints, per case and controller, what the command filter
(``command_filter = true``, :mod:`mmctrl.controllers.command`) costs per step over the
scenario without it, measured as ``--paper`` is (:func:`filter_over_plain`).

    python benchmarks/closed_loop.py --command-filter --duration 2 --features bare all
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

from _timing import bare_pinocchio_cost, machine_info, overhead_ratio  # noqa: E402

from mmctrl.controllers import CONTROLLERS  # noqa: E402
from mmctrl.controllers.base import Controller, ControlOutput, PackedTick  # noqa: E402
from mmctrl.model.dynamics import ReducedDynamics  # noqa: E402
from mmctrl.plants.reduced import TruePlant  # noqa: E402
from mmctrl.signals.reference import Reference  # noqa: E402
from mmctrl.sim.simulate import simulate  # noqa: E402
from mmctrl.studies import assembly  # noqa: E402
from mmctrl.studies.scenario import Scenario, load_scenario  # noqa: E402

CASES = ("case-a", "case-b")
PATHS = ("compiled", "interpreted", "pure")
FEATURES = ("bare", "all")
#: ``--features all``: the ``[plant]`` tables set on each case (every model on)
ALL_FEATURES: dict[str, Any] = {
    "actuators": {
        "limits": "urdf",
        "effort": {"wheel_*": 80.0},
        "velocity": {"wheel_*": 25.0},
        "rate": 8000.0,
        "lag": 0.005,
        "latency": 1,
    },
    "sensors": {
        "seed": 1,
        "noise": {"pose": [0.002, 0.002, 0.005], "arms": 0.0005, "eta": 0.01},
        "encoder_counts": {"wheels": 131072, "arms": 1048576},
        "latency": 2,
    },
}
FIELDS = ("wall_s", "realtime_factor", "us_per_step", "pinocchio_ratio")
#: the controllers with a saturation-aware law (``anti_windup``) and a paper's one
AWARE = ("nn", "smnn", "hsmnn")


def scenario_for(
    case: str,
    controllers: list[str],
    duration: float | None,
    features: str = "bare",
    paper: bool = False,
) -> Scenario:
    """The bundled scenario with every controller in ``controllers`` (defaults if absent),
    with :data:`ALL_FEATURES` if ``features`` is ``"all"``, and with the paper's laws
    (``anti_windup = false`` on :data:`AWARE`) if ``paper``."""
    scenario = load_scenario(case)
    if features == "all":
        scenario = scenario.with_value("plant", ALL_FEATURES)
    if duration is not None:
        scenario = scenario.with_value("duration", duration)
    for name in controllers:
        if name not in scenario.controller_names:
            scenario = scenario.with_value(f"controllers.{name}", {})
        if paper and name in AWARE:
            scenario = scenario.with_value(f"controllers.{name}.anti_windup", False)
    return scenario


class _Timed(Controller):
    """A controller wrapped to add up the time of its ticks (``--breakdown``).

    The packed tick (the simulator's fused loop) when the controller has one, else
    ``compute``.
    """

    def __init__(self, inner: Controller) -> None:
        super().__init__(inner.nominal)
        self.inner, self.seconds, self.name = inner, 0.0, inner.name

    def reset(self) -> None:
        self.inner.reset()

    def compute(self, t: float, state: Any, ref: Any) -> ControlOutput:
        start = time.perf_counter()
        try:
            return self.inner.compute(t, state, ref)
        finally:
            self.seconds += time.perf_counter() - start

    def packed(self) -> PackedTick | None:
        packed = self.inner.packed()
        if packed is None:
            return None
        inner_tick, clock = packed.tick, time.perf_counter

        def tick(*args: Any) -> None:
            start = clock()
            try:
                inner_tick(*args)
            finally:
                self.seconds += clock() - start

        return PackedTick(tick, packed.size, packed.signals)


class _TimedReference(Reference):
    """A reference whose table build is timed (``--breakdown``)."""

    seconds: float

    def table(self, t: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        try:
            return super().table(t)
        finally:
            object.__setattr__(self, "seconds", time.perf_counter() - start)


class _Constant(Controller):
    """Zero torque on the fused loop, with the output vector (and signals) of another
    controller: the loop's cost without controller maths (``--floor``)."""

    name = "constant"

    def __init__(self, nominal: ReducedDynamics, like: PackedTick | None) -> None:
        super().__init__(nominal)
        n = nominal.robot.n
        self._like = like or PackedTick(lambda *args: None, n, ())

    def reset(self) -> None:
        pass

    def compute(self, t: float, state: Any, ref: Any) -> ControlOutput:
        return ControlOutput(np.zeros(self.robot.n))

    def packed(self) -> PackedTick:
        n = self.robot.n

        def tick(t: float, coords: Any, eta: Any, q: Any, ref: np.ndarray, out: np.ndarray) -> None:
            out[:n] = 0.0

        return PackedTick(tick, self._like.size, self._like.signals)


def make(scenario: Scenario, name: str, path: str, built: Any = None) -> Any:
    """The controller of a row: ``name`` on ``path``, or a floor (``floor``, path the kind);
    ``built``: the scenario's :func:`assembly.build` if made already."""
    built = assembly.build(scenario) if built is None else built
    nominal = ReducedDynamics(built.robot)
    if name == "floor":
        like = (
            assembly.make_controller(scenario, "hsmnn", nominal).packed()
            if path == "signals"
            else None
        )
        return _Constant(nominal, like)
    controller = assembly.make_controller(scenario, name, nominal)
    if path in ("interpreted", "pure"):
        controller = type(controller)(nominal, controller.params, path="interpreted")
    return controller


class Loop:
    """One row's closed loop, assembled once: the scenario's robot, controller ``name`` on
    ``path`` (:func:`make`), the true plant (interpreted for ``pure``; ``joint_ranges`` as
    :class:`TruePlant` takes it), actuators, sensors."""

    def __init__(
        self, scenario: Scenario, name: str, path: str, joint_ranges: str = "urdf"
    ) -> None:
        self.scenario, self.name = scenario, name
        self.built = built = assembly.build(scenario)
        self.controller = make(scenario, name, path, built)
        self.plant = TruePlant(
            built.robot,
            built.events,
            path="interpreted" if path == "pure" else None,
            joint_ranges=joint_ranges,
        )
        self.substeps = int(scenario.table.get("substeps", 1))
        self.actuators = assembly.make_actuators(scenario, built.robot)
        self.sensors = assembly.run_sensors(scenario, built.robot)

    def steps(self, seconds: float, ctrl: Any = None, reference: Any = None) -> int:
        """The control steps of one run of ``seconds`` (of ``ctrl`` and ``reference``, the
        row's own by default); RuntimeError when it does not finish."""
        log = simulate(
            self.plant,
            self.controller if ctrl is None else ctrl,
            self.built.reference if reference is None else reference,
            self.built.coords0,
            self.built.eta0,
            duration=seconds,
            dt=self.scenario.dt,
            substeps=self.substeps,
            actuators=self.actuators,
            sensors=self.sensors,
        )
        if log.status != "ok":
            raise RuntimeError(f"{self.scenario.name}/{self.name}: {log.meta['message']}")
        return len(log) - 1


def run_case(
    scenario: Scenario, name: str, *, path: str, repeat: int, breakdown: bool
) -> dict[str, Any]:
    """``repeat`` timed closed-loop runs of one controller, the bare cost around each."""
    loop = Loop(scenario, name, path)
    built, robot, controller, plant = loop.built, loop.built.robot, loop.controller, loop.plant
    substeps, dt, duration = loop.substeps, scenario.dt, scenario.duration
    loop.steps(10 * dt)  # warm-up: kernels loaded, first calls
    q0 = robot.configuration(built.coords0)
    v0 = plant.dynamics.S @ np.full(robot.n, 0.5)  # a generic velocity (cost does not depend)

    def bare() -> tuple[float, float]:
        return (
            bare_pinocchio_cost(plant.model, q0, v0),
            bare_pinocchio_cost(plant.model, q0, v0, timer=time.process_time),
        )

    steps: list[int] = []

    def run() -> int:
        steps.append(loop.steps(duration))
        return 4 * substeps * steps[-1]

    stats = overhead_ratio(run, bare, repeat=repeat)
    wall = stats["wall_s"]
    result: dict[str, Any] = {
        "wall_s": wall,
        "realtime_factor": steps[-1] * dt / wall,
        "us_per_step": 1e6 * wall / steps[-1],
        "pinocchio_ratio": stats["ratio"],
        "ratio_all": stats["ratio_all"],
        "ratio_cpu": stats["ratio_cpu"],
        "bare_us_per_evaluation": 1e6 * stats["bare_s_per_evaluation"],
        "steps": steps[-1],
        "path": path,
    }
    if breakdown:
        timed_ctrl = _Timed(controller)
        timed_ref = _TimedReference(built.reference.base, built.reference.arms)
        start = time.perf_counter()
        n = loop.steps(duration, timed_ctrl, timed_ref)
        total = time.perf_counter() - start
        result["breakdown_us"] = {
            "controller": 1e6 * timed_ctrl.seconds / (n + 1),
            "reference": 1e6 * timed_ref.seconds / (n + 1),
            "plant_and_loop": 1e6 * (total - timed_ctrl.seconds - timed_ref.seconds) / n,
        }
    return result


def aware_over_paper(
    case: str, name: str, features: str, duration: float | None, repeat: int
) -> tuple[float, float]:
    """CPU seconds per step of ``name``'s saturation-aware law and of its paper's law
    (``anti_windup = false``) on ``case`` with ``features``, ``repeat`` runs of each
    interleaved (aware, paper, aware, ...), the least of each: the ratio of two rows timed
    apart moves with the machine's load, this one much less."""
    return interleaved(
        [scenario_for(case, [name], duration, features, paper) for paper in (False, True)],
        name,
        repeat,
    )


def filter_over_plain(
    case: str, name: str, features: str, duration: float | None, repeat: int
) -> tuple[float, float]:
    """CPU seconds per step of ``name`` with the command filter (``command_filter = true``,
    mmctrl.controllers.command) and without it (the scenarios' own ``false``) on ``case``
    with ``features``: interleaved runs, the least of each (:func:`interleaved`)."""
    plain = scenario_for(case, [name], duration, features)
    return interleaved([plain.with_value("command_filter", True), plain], name, repeat)


def interleaved(scenarios: list[Scenario], name: str, repeat: int) -> tuple[float, float]:
    """CPU seconds per step of controller ``name`` on each of the two ``scenarios``,
    ``repeat`` runs of each interleaved (first, second, first, ...), the least of each."""
    loops = [Loop(s, name, "compiled", joint_ranges=s.joint_ranges) for s in scenarios]

    def per_step(loop: Loop) -> float:
        start = time.process_time()
        steps = loop.steps(loop.scenario.duration)
        return (time.process_time() - start) / steps

    for loop in loops:
        per_step(loop)  # warm-up
    times: list[list[float]] = [[], []]
    for _ in range(repeat):
        for k, loop in enumerate(loops):
            times[k].append(per_step(loop))
    return min(times[0]), min(times[1])


Key = tuple[str, str, str, str]  # case, controller, path, features


def _table(results: dict[Key, dict[str, Any]], breakdown: bool) -> str:
    head = (
        f"{'case':<7} {'controller':<10} {'path':<9} {'features':<8} {'wall [s]':>9} "
        f"{'RT factor':>9} "
        f"{'us/step':>8} {'ratio':>6} {'(range)':>11} {'ratio cpu':>9} {'bare us':>8}"
    )
    if breakdown:
        head += f" {'ctrl us':>8} {'ref us':>7} {'rest us':>8}"
    lines = [head, "-" * len(head)]
    for (case, name, path, features), r in results.items():
        ratios = r["ratio_all"]
        line = (
            f"{case:<7} {name:<10} {path:<9} {features:<8} {r['wall_s']:>9.3f} "
            f"{r['realtime_factor']:>9.2f} "
            f"{r['us_per_step']:>8.1f} {r['pinocchio_ratio']:>6.2f} "
            f"{min(ratios):>5.2f}-{max(ratios):<5.2f} {r['ratio_cpu']:>9.2f} "
            f"{r['bare_us_per_evaluation']:>8.2f}"
        )
        if breakdown:
            b = r["breakdown_us"]
            line += f" {b['controller']:>8.1f} {b['reference']:>7.1f} {b['plant_and_loop']:>8.1f}"
        lines.append(line)
    return "\n".join(lines)


def _print_pairs(args: Any, pair: Any, names: list[str], repeat: int) -> None:
    """One line per case, feature set and controller of ``names``: ``pair``'s (first,
    second) CPU seconds per step (:func:`aware_over_paper`, :func:`filter_over_plain`)."""
    for case in args.cases:
        for features in args.features:
            for name in names:
                first, second = pair(case, name, features, args.duration, repeat)
                print(
                    f"  {case} {features} {name}: {1e6 * first:.1f} us against "
                    f"{1e6 * second:.1f}, ratio {first / second:.3f}"
                )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    parser.add_argument(
        "--controllers", nargs="+", default=list(CONTROLLERS), choices=list(CONTROLLERS)
    )
    parser.add_argument("--paths", nargs="+", default=["compiled"], choices=PATHS)
    parser.add_argument(
        "--duration", type=float, default=None, help="simulated seconds [the scenario's]"
    )
    parser.add_argument("--repeat", type=int, default=3, help="timed runs, medians [3]")
    parser.add_argument("--breakdown", action="store_true", help="time the ticks and the table too")
    parser.add_argument("--floor", action="store_true", help="add the no-controller floor rows")
    parser.add_argument(
        "--paper",
        action="store_true",
        help="add the paper's laws (anti_windup = false) of nn, smnn, hsmnn and their cost ratio",
    )
    parser.add_argument(
        "--command-filter",
        action="store_true",
        help="print what the command filter (command_filter = true) costs per step over none",
    )
    parser.add_argument(
        "--features",
        nargs="+",
        default=["bare"],
        choices=FEATURES,
        help="bare: the scenarios as shipped; all: every actuator and sensor model on [bare]",
    )
    args = parser.parse_args(argv)

    rows = [(name, path) for name in args.controllers for path in args.paths]
    if args.paper:
        rows += [(f"{n}/paper", p) for n in args.controllers if n in AWARE for p in args.paths]
    if args.floor:
        rows += [("floor", "signals"), ("floor", "none")]
    results: dict[Key, dict[str, Any]] = {}
    for case in args.cases:
        for name, path in rows:
            for features in args.features:
                law, paper = name.split("/")[0], name.endswith("/paper")
                scenario = scenario_for(case, args.controllers, args.duration, features, paper)
                results[(case, name, path, features)] = run_case(
                    scenario, law, path=path, repeat=args.repeat, breakdown=args.breakdown
                )
    if args.json:
        report: dict[str, Any] = {}
        for (case, name, path, features), r in results.items():
            key = name if path == "compiled" else f"{name}/{path}"
            key += "" if features == "bare" else f"/{features}"
            report.setdefault(case, {})[key] = {k: r[k] for k in FIELDS}
        print(json.dumps(report, indent=2))
        return 0
    m = machine_info()
    print(
        f"{m['cpu']}, {m['cores']} cores, load {m['load_average_1min']}, numpy {m['numpy']}, "
        f"pin {m['pinocchio']}, numba {m['numba']}, python {m['python']}"
    )
    durations = {case: scenario_for(case, [], args.duration).duration for case in args.cases}
    print(
        "closed loop, "
        + ", ".join(f"{case} {d:g} s" for case, d in durations.items())
        + f" at 1 kHz, RK4 plant; medians of {args.repeat} runs; ratio = wall / (bare x 4 "
        "x steps)\n"
    )
    print(_table(results, args.breakdown))
    repeat = max(args.repeat, 5)
    how = f"(interleaved runs, the least CPU time per step of {repeat} each"
    if args.paper:
        print(
            f"\nsaturation-aware law per step over the paper's {how}; issue 24 asks at most 1.10):"
        )
        _print_pairs(args, aware_over_paper, [n for n in args.controllers if n in AWARE], repeat)
    if args.command_filter:
        print(f"\ncommand filter on per step over off {how}):")
        _print_pairs(args, filter_over_plain, args.controllers, repeat)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
