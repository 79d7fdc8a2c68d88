"""Compile every kernel the commands reach, once per install (``mmctrl warmup``).

numba compiles a kernel at its first call, so without a warm-up each new feature of a
scenario (a controller, the MuJoCo plant, actuators, sensors) costs its first run 5 to 20 s
of compilation. Each entry point has one signature whatever the scenario (the same
buffers, dtypes and layouts for every robot and feature), so compiling each once covers
every scenario: :func:`warmup` runs a few control periods of every controller on both
plants with actuators (limits, latency) and sensors (latency, encoders) in the loop, and
calls the reduced model's kernels (:class:`~mmctrl.model.dynamics.ReducedDynamics`). The
kernels are cached on disk (:mod:`mmctrl.kernels.family`), so later processes load them.

``make setup`` and ``make demo`` run it; it is quick when everything is already cached.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import CONTROLLERS
from ..controllers.qp import QP
from ..kernels.family import default_path, prune_caches
from .assembly import assemble
from .experiment import run_scenario
from .scenario import PLANT_ENGINES, Scenario, load_scenario

__all__ = ["WARMUP_PERIODS", "WARMUP_SCENARIO", "Warmed", "warmup", "warmup_scenarios"]

#: the scenario the warm-up runs (the smallest robot: the kernels are the same for all)
WARMUP_SCENARIO = "case-b"
#: control periods per warm-up run
WARMUP_PERIODS = 3


@dataclass(frozen=True)
class Warmed:
    """What :func:`warmup` did: ``compiled`` signatures compiled now (0 when all were
    cached), ``runs`` closed loops run, ``seconds`` of wall time, the ``path`` the
    kernels run on (``"interpreted"``: nothing to compile), and ``pruned``: the caches of
    earlier kernel sources removed (:func:`~mmctrl.kernels.family.prune_caches`)."""

    compiled: int
    runs: int
    seconds: float
    path: str
    pruned: int = 0


def warmup_scenarios() -> list[Scenario]:
    """The scenarios :func:`warmup` runs: :data:`WARMUP_SCENARIO` on each plant, with
    every controller, actuators (URDF limits, one period of latency) and sensors (wheel
    encoders, one period of latency), :data:`WARMUP_PERIODS` control periods long."""
    base = load_scenario(WARMUP_SCENARIO)
    base = base.with_value("duration", WARMUP_PERIODS * base.dt)
    for name in CONTROLLERS:
        if name not in base.controller_names:
            base = base.with_value(f"controllers.{name}", {})
    features = {
        "plant.actuators.limits": "urdf",
        "plant.actuators.latency": 1,
        "plant.sensors.latency": 1,
        "plant.sensors.encoder_counts.wheels": 4096,
    }
    for key, value in features.items():
        base = base.with_value(key, value)
    return [base.with_value("plant.engine", engine) for engine in PLANT_ENGINES]


@contextlib.contextmanager
def _counting(counter: list[int]) -> Iterator[None]:
    """Count numba's compilations meanwhile into ``counter[0]``."""
    from numba.core import event

    class Count(event.Listener):
        def on_start(self, ev: Any) -> None:
            counter[0] += 1

        def on_end(self, ev: Any) -> None:
            pass

    with event.install_listener("numba:compile", Count()):
        yield


def _reduced_model(scenario: Scenario) -> None:
    """Call each kernel of the reduced model (:class:`ReducedDynamics` on the compiled path)
    once, as ``mmctrl inspect`` and the numpy paths of the controllers do."""
    parts = assemble(scenario, "ctc")
    dyn, built = parts.nominal, parts.built
    q = built.robot.configuration(built.coords0)
    eta = np.zeros(dyn.n)
    dyn.terms(q, eta)
    dyn.coriolis(q, eta)
    dyn.velocity(eta)
    zeros = np.zeros(dyn.n)
    dyn.forward(q, eta, zeros, zeros, zeros)


def _qp_kernels(scenario: Scenario) -> None:
    """The QP tick's kernels its warm-up runs may not reach (end-effector terms, the polish
    after a solver call): :meth:`~mmctrl.controllers.qp.QP.warm_kernels`."""
    ctrl = assemble(scenario, "qp").controller
    assert isinstance(ctrl, QP)
    ctrl.warm_kernels()


def warmup() -> Warmed:
    """Compile (or load from the cache) every kernel the commands reach; see the module."""
    start = time.perf_counter()
    path = default_path()
    if path != "compiled":
        return Warmed(0, 0, time.perf_counter() - start, path)
    counter = [0]
    scenarios = warmup_scenarios()
    with _counting(counter):
        for scenario in scenarios:
            run_scenario(scenario, list(CONTROLLERS))
        _reduced_model(scenarios[0])
        _qp_kernels(scenarios[0])
    runs = len(scenarios) * len(CONTROLLERS)
    pruned = len(prune_caches())
    return Warmed(counter[0], runs, time.perf_counter() - start, path, pruned)
