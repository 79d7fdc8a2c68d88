"""Every metric of the shipped scenarios, pinned to the values the code gave before the
kernel refactor (issue 13): a refactor of the fast path must leave them bit for bit.
tiago-dual-circle was re-pinned when its actuators got the URDF's limits by default
(issue 14); case-a and case-b say ``limits = "none"`` and kept theirs.

The values were printed with ``repr`` from ``run_scenario`` on the unmodified code (the
default path: compiled when numba imports). HSMNN's adaptation amplifies a last-bit
difference, so anything short of equality means the arithmetic changed.
"""

from __future__ import annotations

import pytest

from mmctrl import load_scenario, run_scenario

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
            0.12795289227319806,
            "ok",
        ),
        "nn": (1.3879683857436118, 12.003887985401693, 63.25378714076354, 0.01564157610751, "ok"),
        "smnn": (
            2.000463938466533,
            5.067596928483957,
            62.49043784655638,
            3.504285350649794e-07,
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
            2.9546753843248514,
            93.28522052932743,
            4394.50887962017,
            0.3431726410443394,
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
        "ctc": (23.983606181774064, 0.18235045513528444, 96.23989591365229),
        "hsmnn": (48.20749979217275, 0.2925260972869429, 158.0483628934465),
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(PINNED))
def test_every_metric_is_pinned(scenario: str) -> None:
    expected = PINNED[scenario]
    results = run_scenario(load_scenario(scenario))
    assert sorted(results) == sorted(expected)
    for name, values in expected.items():
        got = tuple(results[name].metrics[k] for k in KEYS)
        assert got == values, f"{scenario}/{name}: {dict(zip(KEYS, got))}"
        readings = tuple(results[name].metrics[k] for k in READING_KEYS)
        assert readings == PINNED_READINGS[scenario][name], f"{scenario}/{name}: {readings}"
        m = results[name].metrics
        assert m["sse_total"] == m["sse_position"] + m["sse_velocity"]
        if scenario == "case-b":  # no arms: the platform-only reading is the overall one
            assert m["sse_position_base"] == m["sse_position"]
        else:  # the arm joints add a non-negative integral
            assert m["sse_position_base"] < m["sse_position"]
