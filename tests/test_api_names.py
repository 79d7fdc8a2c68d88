"""The package's public names: modules are modules, results document their fields."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

import mmctrl
from mmctrl.signals.log import SimulationLog, thinning_note


def test_metrics_and_simulate_are_the_modules():
    import mmctrl.sim.metrics as metrics_module
    import mmctrl.sim.simulate as simulate_module

    assert isinstance(mmctrl.metrics, types.ModuleType) and mmctrl.metrics is metrics_module
    assert isinstance(mmctrl.simulate, types.ModuleType) and mmctrl.simulate is simulate_module
    assert callable(mmctrl.metrics.position_error) and callable(mmctrl.simulate.rk4_step)
    assert mmctrl.compute_metrics is metrics_module.metrics
    assert mmctrl.run_simulation is simulate_module.simulate
    assert {"compute_metrics", "run_simulation"} <= set(mmctrl.__all__)


def test_calling_the_modules_still_works_with_a_deprecation_warning():
    log = _tiny_log()
    with pytest.warns(DeprecationWarning, match="mmctrl.compute_metrics"):
        old = mmctrl.metrics(log)
    assert old == mmctrl.compute_metrics(log)


@pytest.mark.parametrize("cls", [mmctrl.RunResult, SimulationLog])
def test_result_docstrings_list_every_field(cls):
    doc = cls.__doc__ or ""
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in doc]
    assert not missing, f"{cls.__name__} docstring omits {missing}"


def _tiny_log(rows: int = 21, dt: float = 0.001) -> SimulationLog:
    t = np.arange(rows) * dt
    z = np.zeros((rows, 2))
    return SimulationLog(
        t=t,
        coords=np.zeros((rows, 3)),
        eta=z,
        tau=z.copy(),
        ref_pose=np.zeros((rows, 3)),
        ref_velocity=z.copy(),
        q_d=np.zeros((rows, 0)),
        dq_d=np.zeros((rows, 0)),
        signals={},
        meta={"dt": dt, "coordinate_names": ["x", "y", "theta"], "eta_names": ["v", "omega"]},
    )


def test_thinned_csv_says_so_in_its_first_line(tmp_path):
    log = _tiny_log()
    lines = log.to_csv(tmp_path / "thin.csv", every=10).read_text().splitlines()
    assert lines[0] == f"# {thinning_note(log, 10)}"
    assert "100 Hz" in lines[0] and lines[1].startswith("t,")
    assert len(lines) == 2 + 3  # ticks 0, 10, 20
    full = log.to_csv(tmp_path / "full.csv").read_text().splitlines()
    assert full[0].startswith("t,") and len(full) == 1 + 21
    data = np.loadtxt(tmp_path / "thin.csv", delimiter=",", skiprows=2)
    assert data.shape[0] == 3
