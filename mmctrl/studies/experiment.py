"""Run scenarios: one controller or several side by side, with metrics and files.

This is the public Python API the CLI uses::

    from mmctrl import load_scenario, run_scenario
    results = run_scenario(load_scenario("case-b"), ["ctc", "hsmnn"])
    results["hsmnn"].metrics["sse_position"]
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import ScenarioError, SimulationDiverged
from ..outputs import atomic_write_text, json_text
from ..signals.log import SimulationLog
from ..sim.metrics import EE_METRICS, QP_METRICS, VALIDITY_METRICS, metrics, not_run, record_ee
from ..sim.simulate import simulate
from .assembly import Built, assemble, build, check_run_size
from .scenario import Scenario

__all__ = [
    "RunInterrupted",
    "RunResult",
    "run_controller",
    "run_scenario",
    "write_results",
]

#: ``progress(controller_name, steps)`` returns a per-tick callback ``(k, steps)``
ProgressFactory = Callable[[str, int], Callable[[int, int], None]]


@dataclasses.dataclass(frozen=True)
class RunResult:
    """One controller's run of a scenario.

    Fields
    ------
    controller:
        the controller's name in the scenario (``"hsmnn"``).
    log:
        the :class:`~mmctrl.signals.log.SimulationLog` of the run (partial if it diverged).
    metrics:
        :func:`mmctrl.sim.metrics.metrics` of the log (docs/model.md section 6):
        ``sse_position`` (the integral of ``|p_e|^2``, metres and radians mixed as in the
        paper), ``sse_velocity`` (the integral of ``|e_s|^2``), ``effort`` [N m s] (the
        integral of ``sum_i |tau_i|``), ``final_position_error`` (``|p_e(t_end)|``),
        ``duration`` [s] (the logged time, shorter than the scenario's if it diverged) and
        ``status`` (``"ok"``, or why the run stopped, e.g. ``"diverged"``); the actuator
        metrics ``peak_tau_cmd``, ``peak_tau`` [N m] and ``saturation`` (per actuator, the
        fraction of the time at its effort limit).

    ``status`` is ``metrics["status"]``.
    """

    controller: str
    log: SimulationLog
    metrics: dict[str, Any]

    @property
    def status(self) -> str:
        return str(self.metrics["status"])


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_scenario`: ``results`` holds the runs that had finished,
    ``interrupted`` the names of the one that was running and of those not started."""

    def __init__(self, results: dict[str, RunResult], interrupted: Sequence[str]) -> None:
        super().__init__(f"interrupted: {', '.join(interrupted)}")
        self.results = results
        self.interrupted = list(interrupted)


def run_controller(
    scenario: Scenario,
    name: str,
    *,
    built: Built | None = None,
    progress: Callable[[int, int], None] | None = None,
    observer: Callable[[int, SimulationLog], None] | None = None,
) -> RunResult:
    """Simulate one controller of ``scenario`` against its true plant.

    A diverged run is not an error here: its partial log is kept and its status is
    ``"diverged"``.

    ``name``: a controller of the scenario's ``[controllers]``; ``built``: the scenario's
    objects if already built (:func:`mmctrl.studies.assembly.build`); ``progress(k, steps)`` is
    called per tick; ``observer(k, log)`` sees every logged tick (a live viewer).
    """
    parts = assemble(scenario, name, built=built)
    built, controller = parts.built, parts.controller
    params = getattr(controller, "params", None)
    meta = {
        "scenario": scenario.name,
        "scenario_source": scenario.source,
        "scenario_overrides": scenario.override_dict(),
        "controller": name,
        "robot_spec": scenario.robot_spec(),
        "plant": scenario.plant_engine,
        # the arm joints' URDF ranges, for the range metrics (mmctrl.sim.metrics.range_metrics)
        "joint_ranges": {k: list(v) for k, v in built.robot.joint_ranges().items()},
        "controller_params": _plain(dataclasses.asdict(params))
        if dataclasses.is_dataclass(params) and not isinstance(params, type)
        else {},
    }
    try:
        log = simulate(
            parts.plant,
            controller,
            built.reference,
            built.coords0,
            built.eta0,
            duration=scenario.duration,
            dt=scenario.dt,
            substeps=int(scenario.table.get("substeps", 1)),
            memory_budget=scenario.memory_budget,
            max_substeps=scenario.max_substeps,
            progress=progress,
            meta=meta,
            observer=observer,
            actuators=parts.actuators,
            sensors=parts.sensors,
        )
    except SimulationDiverged as exc:  # and SimulationTipped
        log = exc.log
    record_ee(log, built.robot, built.ee_tasks)  # nothing without end-effector tasks
    return RunResult(name, log, metrics(log))


def _plain(value: Any) -> Any:
    """JSON-ready copy of parameter values (tuples, arrays and nested dataclasses)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, float):
        return round(value, 10)
    return value


def run_scenario(
    scenario: Scenario,
    controllers: Sequence[str] | None = None,
    *,
    progress: ProgressFactory | None = None,
    observer: Callable[[int, SimulationLog], None] | None = None,
    built: Built | None = None,
) -> dict[str, RunResult]:
    """Run several controllers of a scenario (all of its ``[controllers]`` by default).

    ``observer(k, log)`` sees every logged tick of every run (e.g. a live viewer).
    A Ctrl-C raises :class:`RunInterrupted` (a ``KeyboardInterrupt``) with the finished runs.

    ``controllers``: the names to run; ``progress``: a factory ``(name, steps) -> callback``
    (:func:`mmctrl.cli.progress.progress_factory`); ``built``: the scenario's objects if already
    built.
    """
    names = list(controllers) if controllers else scenario.controller_names
    if not names:
        raise ScenarioError(f"{scenario.source}: no controllers to run")
    for name in names:
        scenario.controller_params(name)  # fail early on unknown names
    built = build(scenario) if built is None else built
    steps = check_run_size(scenario, built.robot, len(names))  # all logs, before any run
    results: dict[str, RunResult] = {}
    try:
        for name in names:
            callback = progress(name, steps) if progress is not None else None
            results[name] = run_controller(
                scenario, name, built=built, progress=callback, observer=observer
            )
    except KeyboardInterrupt:
        raise RunInterrupted(results, [n for n in names if n not in results]) from None
    return results


#: the per-controller keys of :func:`summary` (``metrics.json``, ``--json``)
SUMMARY_KEYS = (
    "sse_position",
    "sse_velocity",
    "effort",
    "final_position_error",
    "status",
    "t_end",
    "cause",
    "peak_tau_cmd",
    "peak_tau",
    "saturation",
    "range_violation",
    "range_joint",
    "at_stop",
)


def summary(
    scenario: Scenario, results: dict[str, RunResult], interrupted: Sequence[str] = ()
) -> dict[str, Any]:
    """The metrics of every run as one JSON-ready object.

    A run that did not finish (status ``diverged`` or ``tipped``, or ``interrupted`` for the
    names in ``interrupted``) has ``null`` scored metrics, its ``t_end`` and its ``cause``. A
    run on the MuJoCo plant adds its validity metrics (``max_slip``, ``liftoff_time``,
    ``max_tilt``), a ``qp`` run its ``qp_relaxed_ticks``.
    """
    controllers = {
        name: {
            k: result.metrics[k]
            for k in (*SUMMARY_KEYS, *VALIDITY_METRICS, *QP_METRICS, "ee", *EE_METRICS)
            if k in result.metrics
        }
        for name, result in results.items()
    }
    for name in interrupted:
        controllers.setdefault(name, {k: not_run().get(k) for k in SUMMARY_KEYS})
    return {
        "scenario": scenario.name,
        "duration": scenario.duration,
        "dt": scenario.dt,
        "overrides": scenario.override_dict(),
        "controllers": controllers,
    }


def write_results(
    scenario: Scenario,
    results: dict[str, RunResult],
    out: str | Path,
    *,
    figures: bool = True,
    csv_every: int = 10,
    interrupted: Sequence[str] = (),
) -> dict[str, Path]:
    """Write logs (``.npz`` and a tidy CSV), ``metrics.json`` and figures to ``out``.

    Each file is written to a temporary name and renamed into place, logs first, then
    ``metrics.json``, then the figures. ``interrupted`` names runs listed in
    ``metrics.json`` as ``interrupted`` (no log).

    ``scenario`` and ``results`` (name -> :class:`RunResult`) are what :func:`run_scenario`
    took and gave; ``figures``: also the PNG figures; ``csv_every``: the CSV keeps every
    ``csv_every``-th tick.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    for name, result in results.items():
        written[f"{name}.npz"] = result.log.save(out / f"{name}.npz")
        written[f"{name}.csv"] = result.log.to_csv(out / f"{name}.csv", every=csv_every)
    path = out / "metrics.json"
    atomic_write_text(path, json_text(summary(scenario, results, interrupted)))
    written["metrics.json"] = path
    if figures and results:
        from ..reports.plotting import all_figures

        written.update(all_figures(results, out))
    return written
