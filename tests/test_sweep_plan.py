"""The sweep's draws are its record: pinned to values recorded from the single-module sweep
(spec version 2, before it became a package), so sweeps started then still resume."""

from __future__ import annotations

import hashlib
import json

from mmctrl.studies.scenario import load_scenario
from mmctrl.studies.sweep import iter_samples, plan_samples

VARY = {
    "uncertainty.0.link_mass.base_link": "uniform(0,40)",
    "controllers.hsmnn.k_v": "normal(8, 2)",
    "initial.pose.2": "normal(26.56, 2)",
    "controllers.ctc.kinematic": "choice(kanayama, tsai)",
}
#: samples 0, 1, 2 and both sides of the 4096-sample chunk boundary, seed 11
RECORDED = {
    0: (35.61861212105411, 9.135182292940323, 27.87089215973853, "tsai"),
    1: (33.59454924912232, 6.356805472036479, 25.285424081137876, "kanayama"),
    2: (26.672301260440598, 9.176663060351576, 23.458781872969446, "kanayama"),
    4095: (36.71795116995802, 8.71405056301165, 23.72852411183846, "kanayama"),
    4096: (24.49406438963304, 11.613905444101341, 23.752635399961534, "tsai"),
    4999: (11.317422173258409, 9.698220275665738, 24.12258253951138, "tsai"),
}
#: the SHA-256 of the JSON of all 5000 samples
RECORDED_SHA256 = "bff2a08afd2ae04369c293e83537660c000a3694eb59629592afbf33b76f05d3"


def test_the_draws_are_those_recorded_before_the_split() -> None:
    plan = plan_samples(load_scenario("case-b"), VARY, 5000, seed=11)
    for i, values in RECORDED.items():
        assert tuple(plan[i].values()) == values, i
    assert hashlib.sha256(json.dumps(plan).encode()).hexdigest() == RECORDED_SHA256
    lazy = iter_samples(load_scenario("case-b"), VARY, 5000, seed=11)
    assert all(a == b for a, b in zip(lazy, plan, strict=True))


def test_one_key_seed_zero_as_recorded() -> None:
    plan = plan_samples(load_scenario("case-b"), {"initial.pose.2": "uniform(-1,1)"}, 3)
    assert [s["initial.pose.2"] for s in plan] == [
        0.8858751057657588,
        -0.3673256952290038,
        0.44468517729965074,
    ]
