"""The saturation-aware laws on robots and paths nobody tuned for (issue 24's must-shows).

The robots and scenarios are written by the test (:mod:`untuned_robots`): a dual
3-link-arm platform with 200 N m / 10 rad/s arm joints and 15 N m wheels in its URDF on a
figure-eight with two payload steps, and a Fetch-like robot with Fetch's masses and URDF
limits (8.85 N m wheels, 0.32 / 0.68 N m head) from rest onto a 0.4 m/s circle with a
1.5 kg payload at 3 s, on both plants. Every run uses its URDF's limits (the scenario
default ``limits = "urdf"``). The full runs are marked slow (several controllers each); the
NN windup check runs 1 s of one controller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from untuned_robots import fetch_like_scenario, fetch_like_urdf, tri_arm_scenario, tri_arm_urdf

from mmctrl import load_scenario, run_controller, run_scenario


@pytest.mark.slow
def test_hsmnn_on_the_dual_three_link_platform(tmp_path: Path) -> None:
    """HSMNN within 0.05 m at the end and below BSC's position SSE; the literal paper's law
    asks the 15 N m wheels for many times their limit (the aware law saturates itself)."""
    sc = load_scenario(tri_arm_scenario(tmp_path, tri_arm_urdf(tmp_path)))
    res = run_scenario(sc, ["hsmnn", "bsc"])
    hsmnn, bsc = res["hsmnn"].metrics, res["bsc"].metrics
    assert hsmnn["status"] == bsc["status"] == "ok"
    assert hsmnn["final_position_error"] < 0.05
    assert hsmnn["sse_position"] < bsc["sse_position"]
    assert hsmnn["peak_tau_cmd"] <= 200.0  # what it commands is what its joints can give
    # the literal paper's law: no saturation-aware adaptation, the command unshaped
    literal = sc.with_value("controllers.hsmnn.anti_windup", False)
    paper = run_scenario(literal.with_value("command_filter", False), ["hsmnn"])
    assert paper["hsmnn"].metrics["peak_tau_cmd"] > 200.0


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["reduced", "mujoco"])
def test_every_controller_on_a_fetch_like_robot(tmp_path: Path, engine: str) -> None:
    """Every built-in controller finishes; HSMNN within 0.1 m and below CTC's final error;
    every controller ends within 0.5 m and within its joints' ranges (by 0.05). (BSC did
    not with one arm gain for every joint, K_b = 20: 0.66 m off on MuJoCo, the torso 0.1 m
    below its range, the wrist roll saturated 99.8 % of the time.)"""
    pytest.importorskip("mujoco") if engine == "mujoco" else None
    sc = load_scenario(fetch_like_scenario(tmp_path, fetch_like_urdf(tmp_path), engine))
    res = run_scenario(sc)
    assert set(res) == {"ctc", "bsc", "nn", "smnn", "hsmnn"}
    final = {name: r.metrics["final_position_error"] for name, r in res.items()}
    assert all(r.status == "ok" for r in res.values()), {n: r.status for n, r in res.items()}
    assert final["hsmnn"] < 0.1 and final["hsmnn"] < final["ctc"], final
    for name, r in res.items():
        assert final[name] < 0.5, final
        assert r.metrics["range_violation"] <= 0.05, (name, r.metrics)


def test_nn_weights_stay_bounded_on_the_fetch_like_robots_light_joints(tmp_path: Path) -> None:
    """NN's first second on the Fetch-like robot (reduced plant): the output weights stay
    well inside their ball and the first layer bounded, few ticks saturated. Before the
    per-coordinate learning rate (``adapt_step``) one tick's weight step overshot the
    light head and wrist joints (``Mbar_ii`` 1e-3 kg m^2), they oscillated tick to tick,
    the clipped torque wound the auxiliary state up and through it the weights: ``|W|`` at
    its ball (1130), ``|V|`` 1e18, every actuator saturated 83-99 % of the time; before
    the robust gain's cap (``robust_step``) the light joints chattered tick to tick."""

    sc = load_scenario(fetch_like_scenario(tmp_path, fetch_like_urdf(tmp_path), "reduced"))
    r = run_controller(sc.with_value("duration", 1.0), "nn")
    assert r.status == "ok"
    signals = r.log.signals
    assert np.max(signals["W_norm"]) < 100.0 and np.max(signals["V_norm"]) < 100.0
    effort = np.asarray(r.log.meta["effort_limits"])
    clipped = np.abs(np.abs(np.asarray(r.log.commanded)) - effort) < 1e-9
    assert np.mean(clipped) < 0.1, np.mean(clipped, axis=0)
    # no coordinate's error flips sign tick to tick (the robust gain K_Z (|Z| + Z_M) above
    # a light joint's stable step did so on 60-75 % of the ticks: shoulder pan and rolls)
    flips = np.mean(np.diff(np.sign(np.asarray(signals["e_s"])), axis=0) != 0, axis=0)
    assert np.max(flips) < 0.2, flips
