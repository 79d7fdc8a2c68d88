"""Drift mode (``make test-latest``, ``MMCTRL_DRIFT=1``): dependency versions other than
the lock's, so the bit-exact pins of the suite are read as tolerances measured here.

``ONE_ULP[scenario][controller]`` is each shipped run's one-ulp sensitivity: the relative
change of (sse_position, sse_velocity, effort, final_position_error) when the scenario's
initial x is nudged by one unit in the last place, the smallest change a different
library or CPU can make (``mmctrl compare S --no-figures --json`` against the same with
``--set initial.pose.0=X'``, X' = ``math.nextafter(X, 10)``; measured under the lock on
2026-12-23, 2-core AMD EPYC; the paper's-law rows of README's limited tables with
``anti_windup = false``). A drift tolerance is ten times it, at least 1e-9 relative.
"""

from __future__ import annotations

import math
import os

#: ``make test-latest``: versions other than the lock's, pins read as tolerances
DRIFT = os.environ.get("MMCTRL_DRIFT") == "1"

#: one-ulp sensitivity per scenario and controller (module docstring)
ONE_ULP = {
    "case-a": {"hsmnn": (2.6e-07, 5.4e-06, 4.4e-06, 1.1e-02), "bsc": (1.3e-16, 0.0, 0.0, 0.0)},
    "case-b": {
        "ctc": (2.0e-15, 1.2e-15, 4.7e-16, 3.9e-15),
        "nn": (4.8e-16, 3.0e-16, 7.9e-16, 1.9e-13),
        "smnn": (3.2e-05, 3.8e-06, 6.4e-06, 2.5e-02),
        "hsmnn": (2.3e-08, 5.6e-08, 1.0e-08, 3.8e-06),
    },
    "case-a-limited": {
        "hsmnn": (1.3e-02, 4.6e-03, 6.9e-03, 7.1e-02),
        "hsmnn (paper's law)": (1.5e-03, 3.9e-04, 7.3e-04, 1.7e-02),
        "bsc": (0.0, 0.0, 0.0, 2.1e-16),
    },
    "tiago-dual-realistic": {
        "ctc": (7.7e-06, 5.7e-06, 2.0e-05, 4.1e-06),
        "nn": (6.0e-03, 1.4e-03, 4.3e-04, 1.5e-02),
        "smnn": (1.5e-02, 1.0e-02, 2.6e-03, 9.5e-01),
        "hsmnn": (1.6e00, 1.4e00, 1.9e-03, 1.4e01),
        "nn (paper's law)": (1.5e-01, 3.2e-02, 2.2e-03, 1.2e-01),
        "smnn (paper's law)": (1.3e-01, 1.2e-01, 1.5e-02, 1.1e-02),
        "hsmnn (paper's law)": (4.9e-02, 8.1e-02, 3.6e-02, 1.5e-01),
    },
    "tiago-dual-circle": {
        "ctc": (1.1e-15, 1.8e-15, 4.1e-16, 4.9e-16),
        "hsmnn": (4.6e-04, 1.6e-03, 9.5e-04, 2.5e-02),
    },
}


def tolerance(sensitivity: tuple[float, ...], index: int | None) -> float:
    """The relative drift tolerance of a value whose run has this one-ulp ``sensitivity``:
    ten times that of its metric (``index``; the largest of the four for ``None``), at
    least 1e-9."""
    worst = max(sensitivity) if index is None else sensitivity[index]
    return max(1e-9, 10.0 * worst)


def same(got: tuple, want: tuple, sensitivity: tuple[float, ...], per_metric: bool) -> bool:
    """``got == want`` under the lock; in drift mode each number within :func:`tolerance`
    (``per_metric``: the i-th value is the i-th metric of ``sensitivity``), any text
    (a status) equal."""
    if not DRIFT:
        return got == want
    for i, (a, b) in enumerate(zip(got, want, strict=True)):
        if isinstance(b, str) or a is None or b is None:
            if a != b:
                return False
        elif not math.isclose(a, b, rel_tol=tolerance(sensitivity, i if per_metric else None)):
            return False
    return True
