"""A run's numbers do not depend on the BLAS kernel OpenBLAS picks for the CPU.

numpy's ``dot`` (and so ``np.linalg.norm`` of a vector) runs OpenBLAS's kernel for the CPU
it finds, and kernels sum in different orders: a metric computed that way moved in its
last digit between machines (Case B's CTC final position error, 0.12795289227319806 on one
kernel, 0.1279528922731981 on another). The same scenario is run here under the kernel
OpenBLAS chooses and under ``Prescott`` (its baseline SSE3 kernel, which every x86-64 CPU
runs); every metric must be equal. The chosen kernel's run is this process's shared one
(``cases.shipped_runs``), unless ``OPENBLAS_CORETYPE`` already picks a kernel here; the
``Prescott`` one needs a process of its own (OpenBLAS picks its kernel when it loads).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest
from cases import shipped_runs

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = """
import json, sys
import mmctrl
results = mmctrl.run_scenario(mmctrl.load_scenario("case-b"), ["ctc", "smnn"])
json.dump({n: r.metrics for n, r in results.items()}, sys.stdout)
"""


def metrics_under(coretype: str | None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("OPENBLAS_CORETYPE", None)
    if coretype:
        env["OPENBLAS_CORETYPE"] = coretype
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.slow
@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 kernels")
def test_case_b_metrics_are_the_same_under_every_openblas_kernel():
    if "OPENBLAS_CORETYPE" in os.environ:
        chosen = metrics_under(None)
    else:  # as the child reports them: through JSON
        here = shipped_runs("case-b", ["ctc", "smnn"])
        chosen = json.loads(json.dumps({n: r.metrics for n, r in here.items()}))
    baseline = metrics_under("Prescott")
    assert chosen == baseline
