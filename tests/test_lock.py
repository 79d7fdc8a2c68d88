"""The environment ``make test`` builds is exactly the lock file (requirements/dev.lock).

Skipped outside the project's own ``.venv`` (an environment of your own, or ``make
test-latest``'s, which is meant to differ: it prints its differences instead).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements" / "dev.lock"


def drift_module():
    path = ROOT / "requirements" / "drift.py"
    spec = importlib.util.spec_from_file_location("mmctrl_drift", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_lock_parser_reads_pins_and_skips_hashes_and_markers(tmp_path):
    drift = drift_module()
    lock = tmp_path / "x.lock"
    lock.write_text(
        "Foo_Bar==1.2.3 \\\n    --hash=sha256:abc\n    # via x\n"
        'tomli==2.0.1 ; python_version < "3.11" \\\n    --hash=sha256:def\n'
    )
    assert drift.locked(lock) == {"foo-bar": "1.2.3", "tomli": "2.0.1"}


def test_runtime_lock_is_a_subset_of_the_dev_lock_at_the_same_versions():
    drift = drift_module()
    runtime, dev = drift.locked(ROOT / "requirements" / "runtime.lock"), drift.locked(LOCK)
    assert runtime and set(runtime) <= set(dev)
    assert {name: dev[name] for name in runtime} == runtime


@pytest.mark.skipif(
    Path(sys.prefix).resolve() != (ROOT / ".venv").resolve() or os.environ.get("MMCTRL_DRIFT"),
    reason="not the .venv `make test` builds from the lock",
)
def test_the_venv_is_exactly_the_lock():
    rows = drift_module().differences(LOCK)
    assert not rows, "installed packages differ from requirements/dev.lock: " + "; ".join(
        f"{name} locked {want} installed {got}" for name, want, got in rows
    )


def test_drift_mode_reads_pins_as_measured_tolerances(monkeypatch):
    import drift

    sensitivity = (1e-3, 0.0, 0.0, 0.0)
    want = (1.0, 2.0, 3.0, 4.0, "ok")
    nudged = (1.0 + 5e-3, 2.0, 3.0, 4.0, "ok")
    monkeypatch.setattr(drift, "DRIFT", False)
    assert drift.same(want, want, sensitivity, True)
    assert not drift.same((*want[:3], 4.000000000000001, "ok"), want, sensitivity, True)
    monkeypatch.setattr(drift, "DRIFT", True)
    assert drift.same(nudged, want, sensitivity, True)  # within 10 x 1e-3
    assert not drift.same((1.02, *want[1:]), want, sensitivity, True)
    assert not drift.same((2.0, 2.0, 3.0, 4.0 + 1e-8, "ok"), want, sensitivity, True)  # 1e-9 floor
    assert not drift.same((*want[:4], "diverged"), want, sensitivity, True)


def test_every_pinned_run_has_a_measured_sensitivity():
    import drift
    from test_pinned_metrics import PINNED
    from test_readme_results import CASES, README, readme_tables

    for scenario, runs in PINNED.items():
        assert set(runs) <= set(drift.ONE_ULP[scenario])
    for scenario, rows in readme_tables(README.read_text()).items():
        assert scenario in CASES.values() and set(rows) <= set(drift.ONE_ULP[scenario])
