"""Default gains in torque units resolved per coordinate (issue 24): from the nominal
inertia and capped by the effort limits (BSC's K4 and K_b, NN's K4), NN's robust gain K_Z
one number capped by the effort limits, printed by ``mmctrl inspect --gains``; without
limits they are the inertia-scaled defaults (K_Z: 0.1) exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mmctrl.cli import main
from mmctrl.controllers import BSCParams, NNParams, torque_unit_gains
from mmctrl.controllers.nn import ROBUST_GAIN
from mmctrl.controllers.saturation import reachable
from mmctrl.controllers.tracking import FULL_EFFORT_ERROR, neutral_inertia, torque_gains
from mmctrl.model.dynamics import ReducedDynamics
from mmctrl.model.robot import Robot


@pytest.fixture(scope="module")
def nominal(dual_arm: Robot) -> ReducedDynamics:
    return ReducedDynamics(dual_arm)


#: small actuators for the dual-arm robot (wheels, then the arm joints, tau order) [N m]
SMALL = [20.0, 20.0, 30.0, 2.0, 30.0, 2.0]


def test_without_limits_the_gains_are_the_inertia_scaled_ones(nominal: ReducedDynamics) -> None:
    inertia = neutral_inertia(nominal)
    np.testing.assert_array_equal(torque_gains(nominal, 20.0, None), 20.0 * inertia)
    bsc = BSCParams().resolved(nominal)
    assert bsc.K_b == tuple(20.0 * inertia[2:])  # what K_b was before the effort cap
    nn = NNParams().resolved(nominal)
    assert tuple(20.0 * inertia) == nn.K4
    assert (ROBUST_GAIN,) * nominal.n == nn.K_Z  # the robust gain is not inertia-scaled


def test_effort_limits_cap_each_coordinate(nominal: ReducedDynamics) -> None:
    inertia = neutral_inertia(nominal)
    g = reachable(nominal.Bbar, np.array(SMALL))  # the generalized forces the actuators give
    bsc = BSCParams(effort_limit=SMALL).resolved(nominal)
    want = np.minimum(20.0 * inertia, g / FULL_EFFORT_ERROR)
    np.testing.assert_allclose(bsc.K4, want[:2], rtol=1e-15)
    np.testing.assert_allclose(bsc.K_b, want[2:], rtol=1e-15)
    assert bsc.K4[0] < 20.0 * inertia[0]  # the wheels' 20 N m cap the base's gain
    assert bsc.K_b[1] == pytest.approx(2.0)  # the 2 N m elbow: 2 N m at 1 rad/s
    nn = NNParams(effort_limit=SMALL).resolved(nominal)
    np.testing.assert_allclose(nn.K_Z, np.minimum(ROBUST_GAIN, g / 10.0), rtol=1e-15)
    tiny = [*SMALL[:3], 0.5, *SMALL[4:]]  # a 0.5 N m elbow: 0.05 at Z_M = 10, 1 rad/s
    capped = NNParams(effort_limit=tiny).resolved(nominal).K_Z
    assert capped[3] == pytest.approx(0.05) and capped[2] == ROBUST_GAIN
    # an explicit gain is kept as given
    assert BSCParams(effort_limit=SMALL, K_b=20.0).resolved(nominal).K_b == 20.0


@pytest.mark.needs_numba
def test_nn_with_per_coordinate_robust_gains_runs_the_same_on_every_path() -> None:
    """50 ms of Case A under small actuators: compiled == interpreted bit for bit, the
    numpy formulas to 1e-9."""
    from cases import case_a

    case = case_a(duration=0.05)
    K_Z = (0.1, 0.05, 0.02, 0.01, 0.2, 0.004)  # one per coordinate, each its own
    logs = {
        p: case.run("nn", path=p, effort_limit=SMALL, K_Z=K_Z) for p in ("compiled", "interpreted")
    }
    np.testing.assert_array_equal(logs["compiled"].tau, logs["interpreted"].tau)
    spec = case.run("nn", path="numpy", effort_limit=SMALL, K_Z=K_Z)
    np.testing.assert_allclose(logs["compiled"].tau, spec.tau, rtol=1e-9, atol=1e-9)
    assert case.controller("nn", effort_limit=SMALL, K_Z=K_Z).K_Z.tolist() == list(K_Z)


def test_inspect_prints_the_resolved_gains(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "dual-arm", "--gains", "--json"]) == 0
    gains = json.loads(capsys.readouterr().out)["gains"]
    assert set(gains) == {"ctc", "bsc", "nn", "smnn", "hsmnn", "qp"}
    assert gains["qp"]["Mbar_ii K4"] == gains["ctc"]["Mbar_ii K4"]  # the same default K4
    assert set(gains["bsc"]["K_b"]) == {
        "left_arm_joint1",
        "left_arm_joint2",
        "right_arm_joint1",
        "right_arm_joint2",
    }
    assert gains["bsc"]["K_b"]["left_arm_joint2"] < gains["bsc"]["K_b"]["left_arm_joint1"]
    assert main(["inspect", "dual-arm", "--gains"]) == 0
    text = capsys.readouterr().out
    assert "bsc K_b: left_arm_joint1 66.67, left_arm_joint2 8.333" in text


def test_the_table_names_every_coordinate(nominal: ReducedDynamics) -> None:
    table = torque_unit_gains(nominal, SMALL)
    eta = nominal.robot.eta_names
    assert [k for k, _ in table["nn"]["K_Z"]] == list(eta)
    assert [k for k, _ in table["bsc"]["K4"]] == ["v", "omega"]
