"""Joint ranges on both plants (issue 24): an arm joint pushed into its URDF bound stays
within a small overshoot of it (the reduced plant's stiff, damped stop; MuJoCo's own
limit), leaves it with ``joint_ranges = "none"``, and the reduced plant's compiled and
interpreted stops agree bit for bit (and with the numpy formulas)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmctrl.cli import main
from mmctrl.errors import ParameterError
from mmctrl.kernels.plant import STOP_BANDWIDTH, stop_gains
from mmctrl.model.robot import Robot
from mmctrl.plants.reduced import TruePlant

#: the joint pushed (dual-arm: range [-3.1416, 3.1416] rad) and the torque [N m] that pushes
#: it, from rest 0.14 rad inside its upper bound
JOINT, PUSH, START = "left_arm_joint1", 50.0, 3.0
#: the stated overshoot [rad] of a joint driven into its stop at PUSH (it reaches the stop
#: at about 4 rad/s): the reduced plant's critically damped stop at the 1 ms step stops it
#: within v / (e omega_n) = 3 mrad (omega_n = 500 rad/s; measured 1.6 mrad), MuJoCo's
#: limit, as stiff as its contacts, within 1.6 mrad too
OVERSHOOT = {"reduced": 0.005, "mujoco": 0.005}


def _push(plant: object, robot: Robot, steps: int = 600) -> tuple[float, np.ndarray]:
    """The joint's worst excursion beyond its upper bound [rad] over ``steps`` periods of
    1 ms with :data:`PUSH` on it, and the states' log."""
    _, lower, upper = robot.joint_ranges()[JOINT]
    index = robot.joint_coordinate_index(JOINT)
    a = 2 + robot.arm_joints.index(JOINT)
    plant.configure(substeps=1)  # type: ignore[attr-defined]
    plant.reset(robot.coordinates(joints={JOINT: START}))  # type: ignore[attr-defined]
    tau = np.zeros(robot.n)
    tau[a] = PUSH
    worst, states = -np.inf, []
    for _ in range(steps):
        plant.advance(tau, 1e-3)  # type: ignore[attr-defined]
        coords, eta = plant.state()  # type: ignore[attr-defined]
        worst = max(worst, float(coords[index]) - upper)
        states.append(np.concatenate([coords, eta]))
    return worst, np.array(states)


@pytest.mark.parametrize("path", ["compiled", "interpreted", "numpy"])
def test_reduced_plant_keeps_a_pushed_joint_at_its_stop(dual_arm: Robot, path: str) -> None:
    if path == "compiled":
        pytest.importorskip("numba")
    worst, states = _push(TruePlant(dual_arm, path=path), dual_arm)
    assert 0.0 < worst < OVERSHOOT["reduced"], worst  # it reached the stop and stayed at it
    free, _ = _push(TruePlant(dual_arm, joint_ranges="none", path=path), dual_arm)
    assert free > 1.0, free  # without the stop the same push carries it far beyond


@pytest.mark.needs_numba
def test_stops_compiled_equal_interpreted_and_match_numpy(dual_arm: Robot) -> None:
    runs = {p: _push(TruePlant(dual_arm, path=p), dual_arm)[1] for p in ("compiled", "interpreted")}
    np.testing.assert_array_equal(runs["compiled"], runs["interpreted"])
    spec = _push(TruePlant(dual_arm, path="numpy"), dual_arm)[1]
    np.testing.assert_allclose(runs["compiled"], spec, rtol=0, atol=1e-9)


def test_stop_gains_put_the_contact_mode_at_the_stated_bandwidth() -> None:
    k, c = stop_gains(2.0, 1e-3)
    omega = np.sqrt(k / 2.0)
    assert omega * 1e-3 == pytest.approx(STOP_BANDWIDTH)
    assert c / (2.0 * np.sqrt(k * 2.0)) == pytest.approx(1.0)  # critically damped


def test_an_unknown_joint_ranges_is_refused(dual_arm: Robot) -> None:
    with pytest.raises(ParameterError, match="joint_ranges must be one of urdf, none"):
        TruePlant(dual_arm, joint_ranges="soft")


def test_mujoco_keeps_a_pushed_joint_at_its_limit(dual_arm: Robot) -> None:
    pytest.importorskip("mujoco")
    from mmctrl.plants.mujoco import MujocoPlant, MujocoSettings

    worst, _ = _push(MujocoPlant(dual_arm), dual_arm, steps=400)
    assert 0.0 < worst < OVERSHOOT["mujoco"], worst
    unlimited = MujocoPlant(dual_arm, settings=MujocoSettings(joint_limits=False))
    free, _ = _push(unlimited, dual_arm, steps=400)
    assert free > 0.5, free


@pytest.mark.parametrize(
    "items, message",
    [
        (["plant.joint_ranges='soft'"], "plant.joint_ranges='soft': must be one of urdf, none"),
        (
            ["plant.mujoco.joint_limits=false"],
            'false contradicts plant.joint_ranges = "urdf" (the default)',
        ),
    ],
)
def test_bad_joint_ranges_exit_2_with_one_line(
    items: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["run", "tiago-dual-circle", "--out", str(out)]
    for item in items:
        args += ["--set", item]
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()
