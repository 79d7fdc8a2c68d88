from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ..errors import MmctrlError, ParameterError
from ..outputs import json_text
from .common import (
    EXIT_CODES,
    add_robot_options,
    add_support_option,
    parse_arms,
    parse_assignments,
    parse_wheels,
)

__all__ = ["add_inspect_parser", "add_list_parser", "inspect_command", "list_command"]


def add_inspect_parser(sub: Any) -> None:
    """Add ``mmctrl inspect`` to the subparsers ``sub``."""
    p = sub.add_parser(
        "inspect", help="load a robot and print its reduced model", epilog=EXIT_CODES
    )
    p.add_argument(
        "robot",
        help="URDF path, bundled name (dual-arm, diff-drive-base) or example-robot-data name",
    )
    add_robot_options(p)
    add_support_option(p)
    p.add_argument(
        "--joint",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="joint value for the evaluated configuration (repeatable)",
    )
    p.add_argument(
        "--max-joints",
        type=int,
        metavar="N",
        help="accept a URDF with up to N joints that move (default 200; memory grows with N^3)",
    )
    p.add_argument(
        "--max-geometries",
        type=int,
        metavar="N",
        help="accept a URDF with up to N <visual> and <collision> elements (default 1000)",
    )
    p.add_argument(
        "--max-depth",
        type=int,
        metavar="N",
        help="accept a kinematic tree up to N joints deep (default 256, at most 1000)",
    )
    p.add_argument(
        "--gains",
        action="store_true",
        help="also print each built-in controller's default gains in torque units, resolved "
        "per coordinate from the nominal inertia and the URDF's effort limits",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=inspect_command)


def add_list_parser(sub: Any) -> None:
    """Add ``mmctrl list`` to the subparsers ``sub``."""
    p = sub.add_parser("list", help="list built-in scenarios, controllers and robots")
    p.set_defaults(func=list_command)


def inspect_command(args: argparse.Namespace) -> int:
    """``mmctrl inspect``: load a robot and print its reduced model (or ``--json``).

    ``args``: the parsed command line.
    """
    from ..model.dynamics import ReducedDynamics, invariant_checks
    from ..model.robot import inertia_repair_lines, inertia_repair_records, limit_lines, load_robot
    from ..plants.actuators import unlimited_joints

    robot = load_robot(
        args.robot,
        wheels=parse_wheels(args.wheels),
        arms=parse_arms(args.arm),
        lock=parse_assignments(args.lock, "--lock"),
        radius=args.radius,
        half_track=args.half_track,
        package_dirs=args.package_dir,
        visuals=False,
        auto_lock_casters=not args.no_auto_lock_casters,
        repair_inertia=True if args.repair_inertia else None,
        max_joints=args.max_joints,
        max_depth=args.max_depth,
        max_geometries=args.max_geometries,
    )
    joints = parse_assignments(args.joint, "--joint")
    coords = robot.coordinates((0.0, 0.0, 0.0), joints)
    dyn = ReducedDynamics(robot)
    q = robot.configuration(coords)
    terms = dyn.terms(q, np.zeros(robot.n))
    rng = np.random.default_rng(0)
    checks = invariant_checks(dyn, q, rng.uniform(-1.0, 1.0, robot.n))
    info: dict[str, Any] = {
        "robot": robot.name,
        "source": str(robot.source),
        "nq": robot.nq,
        "nv": robot.nv,
        "reduced_dim": robot.n,
        "wheels": {
            "right": robot.right_wheel.joint,
            "left": robot.left_wheel.joint,
            "radius": robot.radius,
            "half_track": robot.half_track,
            "radius_from": robot.radius_from,
        },
        "mimics": robot.mimics,
        "arms": {k: list(v) for k, v in robot.arms.items()},
        "arm_joints": list(robot.arm_joints),
        "eta": list(robot.eta_names),
        "tau": list(robot.tau_names),
        "unlimited": {k: list(v) for k, v in unlimited_joints(robot).items()},
        "locked": robot.locked,
        "casters": [list(c) for c in robot.casters],
        "extra_arm_joints": list(robot.extra_joints),
        "inertia_repairs": inertia_repair_records(robot),
        "joint_values": joints,
        "Mbar": terms.Mbar.tolist(),
        "Bbar": terms.Bbar.tolist(),
        "Gbar": terms.Gbar.tolist(),
        "checks": checks,
    }
    rest = _rest_on_mujoco(robot, args.support)
    if rest is not None:
        info["supports"], info["rest_loads"], info["contact_stiffness"] = rest
    gains = _gains(robot, dyn) if args.gains else None
    if gains is not None:
        info["gains"] = {c: {g: dict(v) for g, v in t.items()} for c, t in gains.items()}
    if args.json:
        print(json_text(info), end="")
        return 0
    print(robot.describe())
    print(f"  source: {robot.source}")
    print(f"  eta = ({', '.join(robot.eta_names)})")
    print(f"  tau = ({', '.join(robot.tau_names)})")
    print(f"  wheel radius r = {robot.radius:g} m from {robot.radius_from}")
    missing = {k: v for k, v in info["unlimited"].items() if v}
    if missing:
        print(
            "  no URDF <limit> (unlimited actuator): "
            + "; ".join(f"{k} of {', '.join(v)}" for k, v in missing.items())
        )
    else:
        print("  every actuated joint has a URDF effort and velocity limit")
    print("  limits (URDF):")
    for line in limit_lines(robot):
        print(f"    {line}")
    for joint, leader in robot.mimics.items():
        print(f"  {joint}: a <mimic> joint following {leader}, locked")
    for line in inertia_repair_lines(robot):
        print(f"  {line}")
    if robot.casters:
        from ..model.robot import name_list

        casters = [j for chain in robot.casters for j in chain]
        print(f"  casters: {len(robot.casters)} detected and locked ({name_list(casters)})")
    if robot.locked:
        print(f"  locked: {len(robot.locked)} joints")
    where = "the neutral configuration"
    if joints:
        where = ", ".join(f"{k} = {v:g}" for k, v in joints.items()) + " (other joints at 0)"
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print(f"  Mbar at {where}:\n{terms.Mbar}")
        print(f"  Bbar:\n{terms.Bbar}")
        print(f"  Gbar: {terms.Gbar}")
    print(
        f"  checks: max|A S| = {checks['AS_max_abs']:.2e}, Mbar SPD = {checks['Mbar_spd']}, "
        f"max|N + N^T| = {checks['passivity_max_abs']:.2e}"
    )
    if rest is not None:
        supports, loads, stiffness = rest
        where = ", ".join(f"{k} ({x:g}, {y:g}; r {r:g})" for k, (x, y, r) in supports.items())
        print(f"  supports on the MuJoCo plant (x, y from P0 [m]): {where}")
        if any(v != 1.0 for v in stiffness.values()):
            shown = ", ".join(f"{k} {v:g}" for k, v in stiffness.items())
            print(f"  contact stiffness (relative to the default 1): {shown}")
        total = sum(loads.values())
        shares = ", ".join(
            f"{k} {100 * v / total:.1f} %" for k, v in loads.items() if v or k[0] != "c"
        )
        print(f"  weight at rest on MuJoCo ({total:.4g} N): {shares}")
    if gains is not None:
        print(
            "  default gains in torque units [N s/m, N m s/rad; psi_max N, N m] under the "
            "URDF's effort limits (mmctrl.controllers.torque_unit_gains):"
        )
        for controller, table in gains.items():
            for gain, values in table.items():
                text = ", ".join(f"{k} {v:.4g}" for k, v in values)
                print(f"    {controller} {gain}: {text}")
    return 0


def _gains(robot: Any, dyn: Any) -> dict[str, dict[str, tuple[tuple[str, float], ...]]]:
    """The controllers' resolved torque-unit gains on ``robot`` (its reduced model
    ``dyn``) under its URDF's effort limits."""
    from ..controllers import torque_unit_gains
    from ..plants.actuators import actuator_limits

    return torque_unit_gains(dyn, list(actuator_limits(robot, "urdf").effort))


def _rest_on_mujoco(
    robot: Any, declared: list[tuple[float, ...]]
) -> tuple[dict[str, tuple[float, float, float]], dict[str, float], dict[str, float]] | None:
    """The MuJoCo plant's supports, normal loads [N] at rest (settled; the arms held) and
    contacts' stiffness; None without the mujoco package or when MuJoCo cannot build the
    robot (the reduced model's figures do not need it; a run on MuJoCo says why). A bad
    declared stiffness is the user's error (ParameterError, exit 2)."""
    from ..plants.mujoco import MujocoPlant, mujoco_available

    if not mujoco_available():
        return None
    try:
        plant = MujocoPlant(robot, supports=declared or None)
    except ParameterError:
        raise  # a declared support's stiffness: the user's to fix
    except MmctrlError:
        return None
    return plant.supports(), plant.contact_loads(), dict(plant.stiffness)


def _first_line(text: Any) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def list_command(args: argparse.Namespace) -> int:
    """``mmctrl list``: the built-in scenarios, the controllers and the robots.

    ``args``: the parsed command line.
    """
    from ..controllers import CONTROLLERS
    from ..model.robot import BUNDLED_ROBOTS
    from ..model.robots_erd import wheeled_example_robot_names
    from ..studies.scenario import BUILTIN_SCENARIOS, load_scenario

    print("scenarios:")
    for name in BUILTIN_SCENARIOS:
        sc = load_scenario(name)
        print(f"  {name:<20} {_first_line(sc.table.get('description', ''))}")
    print("controllers:")
    for name, entry in CONTROLLERS.items():
        doc = (entry[0].__doc__ or "").strip().splitlines()
        print(f"  {name:<20} {doc[0] if doc else ''}")
    print("robots (bundled):")
    for name, (filename, _) in BUNDLED_ROBOTS.items():
        print(f"  {name:<20} urdf/{filename}")
    erd, four_wheel = wheeled_example_robot_names()
    if erd:
        print(f"robots (example-robot-data, wheeled): {', '.join(erd)}")
    if four_wheel:
        print(
            "robots (example-robot-data, several driving axles; need --wheels RIGHT,LEFT and "
            f"--lock on the other wheels): {', '.join(four_wheel)}"
        )
    return 0
