"""``mmctrl inspect`` and the loader's clear errors on bad robot descriptions (the command
in this process, ``mmctrl_cli``; tests/test_bad_files.py runs it as a real command too)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import MmctrlCli, edit_urdf

from mmctrl.cli import main
from mmctrl.errors import RobotDescriptionError
from mmctrl.model.robot import bundled_urdf, load_robot


def test_inspect_json_keys_and_checks(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "dual-arm", "--json", "--joint", "right_arm_joint1=0.5"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["nq"] == 12 and info["nv"] == 9 and info["reduced_dim"] == 6
    assert info["wheels"] == {
        "right": "wheel_right_joint",
        "left": "wheel_left_joint",
        "radius": 0.15,
        "half_track": 0.75,
        "radius_from": "the wheels' cylinder or sphere geometry",
    }
    assert len(info["arm_joints"]) == 4
    Mbar = np.array(info["Mbar"])
    assert Mbar.shape == (6, 6) and np.allclose(Mbar, Mbar.T)
    assert np.array(info["Bbar"]).shape == (6, 6) and len(info["Gbar"]) == 6
    checks = info["checks"]
    assert checks["AS_max_abs"] < 1e-14 and checks["Mbar_spd"] is True
    assert checks["passivity_max_abs"] < 1e-6
    # the --joint value is applied: gravity on the right shoulder changes
    i = info["arm_joints"].index("right_arm_joint1")
    assert info["Gbar"][2 + i] == pytest.approx(-9.81 * 5 * (0.25 + 0.75) * np.cos(0.5), rel=1e-6)


def test_inspect_human_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", "diff-drive-base"]) == 0
    out = capsys.readouterr().out
    assert "reduced_dim=2" in out and "r=0.05 m" in out and "b=0.5 m" in out


def _bad_mass(root) -> None:  # type: ignore[no-untyped-def]
    root.find("link[@name='right_arm_link1']/inertial/mass").set("value", "-5")


def _bad_inertia(root) -> None:  # type: ignore[no-untyped-def]
    root.find("link[@name='right_arm_link1']/inertial/inertia").set("ixx", "-1")


def _not_coaxial(root) -> None:  # type: ignore[no-untyped-def]
    root.find("joint[@name='wheel_left_joint']/origin").set("xyz", "0.1 0.75 0")


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_bad_mass, "right_arm_link1"),
        (_bad_inertia, "right_arm_link1"),
        (_not_coaxial, "coaxial"),
    ],
)
def test_bad_robot_files_exit_2_with_one_line(  # type: ignore[no-untyped-def]
    tmp_path: Path, edit, message: str, mmctrl_cli: MmctrlCli
) -> None:
    path = edit_urdf(bundled_urdf("dual-arm"), tmp_path / "bad.urdf", edit)
    result = mmctrl_cli("inspect", str(path))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.stderr


def test_missing_file_malformed_xml_and_unknown_wheel(
    tmp_path: Path, mmctrl_cli: MmctrlCli
) -> None:
    result = mmctrl_cli("inspect", str(tmp_path / "nope.urdf"))
    assert result.returncode == 2 and "nope.urdf" in result.stderr
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>")
    result = mmctrl_cli("inspect", str(broken))
    assert result.returncode == 2 and "broken.urdf" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = mmctrl_cli("inspect", "dual-arm", "--wheels", "wheel_right_joint,castor")
    assert result.returncode == 2
    assert "castor" in result.stderr and "wheel_left_joint" in result.stderr


def test_wheel_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(RobotDescriptionError, match="must lie right of the left wheel"):
        load_robot("dual-arm", wheels=("wheel_left_joint", "wheel_right_joint"))
    with pytest.raises(RobotDescriptionError, match="continuous joint attached to the base"):
        load_robot("dual-arm", wheels=("right_arm_joint1", "wheel_left_joint"))
    with pytest.raises(RobotDescriptionError, match="no such joint"):
        load_robot("dual-arm", lock={"elbow": 0.0})
    with pytest.raises(RobotDescriptionError, match="radius must be"):
        load_robot("dual-arm", radius=-1.0)


def test_inspect_with_named_arms_and_locks(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "inspect",
            "dual-arm",
            "--json",
            "--arm",
            "a=right_arm_joint1,right_arm_joint2",
            "--lock",
            "left_arm_joint1=0.2",
            "--lock",
            "left_arm_joint2=0",
        ]
    )
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["arms"] == {"a": ["right_arm_joint1", "right_arm_joint2"]}
    assert info["reduced_dim"] == 4 and info["locked"] == {
        "left_arm_joint1": 0.2,
        "left_arm_joint2": 0.0,
    }
    assert main(["inspect", "dual-arm", "--arm", "a="]) == 2
