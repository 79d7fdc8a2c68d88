"""Every metric of the shipped scenarios, pinned: a refactor of the fast path must leave
them bit for bit.

First pinned before the kernel refactor (issue 13); tiago-dual-circle re-pinned when its
actuators got the URDF's limits by default (issue 14). Re-pinned under the lock file
(requirements/dev.lock): the final position error is now summed by numpy itself rather than
by BLAS's ``dot`` (whose kernel, and so its last digit, depends on the CPU: case-b's CTC and
SMNN final errors moved by one ulp), and tiago-dual-circle's CTC metrics moved in the 15th
digit with the project's machines (an AVX-512 Xeon before, an AVX2 EPYC now; the package
versions the same), under every OpenBLAS kernel and numpy SIMD level this machine runs.

The values were printed with ``repr`` from ``run_scenario`` (the default path: compiled
when numba imports); the runs checked are the session's shared ones (``cases.shipped_runs``,
the same ``run_scenario`` call, made once for this file, README's tables and the paper's
claims). HSMNN's adaptation amplifies a last-bit difference, so anything short
of equality means the arithmetic changed. Under ``make test-latest`` (``MMCTRL_DRIFT=1``:
dependency versions other than the lock's) the pins become tolerances: ten times each run's
measured one-ulp sensitivity (``tests/drift.py``), at least 1e-9 relative.
"""

from __future__ import annotations

import pytest
from cases import shipped_runs
from drift import ONE_ULP, same

KEYS = ("sse_position", "sse_velocity", "effort", "final_position_error", "status")

PINNED = {
    "case-a": {
        "hsmnn": (
            20.97562755331229,
            12.261546872504393,
            7189.243721436513,
            0.0001844038412718337,
            "ok",
        ),
        "bsc": (53.81318602885679, 758.9893640702775, 5700.206764338697, 0.5224890520603576, "ok"),
    },
    "case-b": {
        "ctc": (
            5.247232487759962,
            21.02672225432523,
            60.213135513395464,
            0.1279528922731981,
            "ok",
        ),
        "nn": (1.3879683857436118, 12.003887985401693, 63.25378714076354, 0.01564157610751, "ok"),
        "smnn": (
            2.000463938466533,
            5.067596928483957,
            62.49043784655638,
            3.5042853506497947e-07,
            "ok",
        ),
        "hsmnn": (
            2.194275881318263,
            3.2968189883035066,
            62.087030013352916,
            3.9442261961601595e-08,
            "ok",
        ),
    },
    # under the default limits = "urdf" since issue 14 (wheels 6 N m, torso 2000 N,
    # arms 3-43 N m): CTC's SSE triples and HSMNN's adaptation winds up against the
    # saturated wheels (it ends 12.8 m off); tiago-dual-circle with limits = "none" gives
    # the values pinned before (1.0473859909874494, ... and 0.3057270747571932, ...)
    "tiago-dual-circle": {
        "ctc": (
            2.9546753843248483,
            93.28522052932729,
            4394.508879620171,
            0.3431726410443393,
            "ok",
        ),
        # re-pinned with the saturation-aware law (issue 24; the paper's law,
        # anti_windup = false, gives the values pinned before: 873.1878089830483, ...,
        # 12.80886193038389)
        "hsmnn": (
            4.4244538808646094,
            153.6239090125819,
            4439.818022855301,
            0.0008340633307250397,
            "ok",
        ),
    },
}


#: the alternative SSE readings (issue 16), pinned when they were added (the values above
#: unchanged): the velocity SSE against the reference velocities, the platform-only
#: position SSE, and position + velocity
READING_KEYS = ("sse_velocity_ref", "sse_position_base", "sse_total")

PINNED_READINGS = {
    "case-a": {
        "hsmnn": (108.34548547677495, 19.893535069035913, 33.23717442581668),
        "bsc": (97.96713003027519, 23.00616659488107, 812.8025500991342),
    },
    "case-b": {
        "ctc": (20.01513998725878, 5.247232487759962, 26.27395474208519),
        "nn": (21.311762788433235, 1.3879683857436118, 13.391856371145305),
        "smnn": (21.485904061903142, 2.000463938466533, 7.06806086695049),
        "hsmnn": (20.93656059235836, 2.194275881318263, 5.49109486962177),
    },
    "tiago-dual-circle": {
        # under its URDF limits (the default since the actuator issue), re-pinned with them
        "ctc": (23.983606181774007, 0.18235045513528467, 96.23989591365213),
        "hsmnn": (48.20749979217275, 0.2925260972869429, 158.0483628934465),
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(PINNED))
def test_every_metric_is_pinned(scenario: str) -> None:
    expected = PINNED[scenario]
    results = shipped_runs(scenario)
    assert sorted(results) == sorted(expected)
    for name, values in expected.items():
        got = tuple(results[name].metrics[k] for k in KEYS)
        assert same(got, values, ONE_ULP[scenario][name], True), f"{scenario}/{name}: {got}"
        readings = tuple(results[name].metrics[k] for k in READING_KEYS)
        want = PINNED_READINGS[scenario][name]
        assert same(readings, want, ONE_ULP[scenario][name], False), (scenario, name, readings)
        m = results[name].metrics
        assert m["sse_total"] == m["sse_position"] + m["sse_velocity"]
        if scenario == "case-b":  # no arms: the platform-only reading is the overall one
            assert m["sse_position_base"] == m["sse_position"]
        else:  # the arm joints add a non-negative integral
            assert m["sse_position_base"] < m["sse_position"]
