"""The ``mmctrl`` command line.

Every error mmctrl raises on bad input ends the program with a one-line message on
stderr and exit code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import MmctrlError

__all__ = ["main"]


def _parse_assignments(items: Sequence[str], what: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise MmctrlError(f"{what} {item!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise MmctrlError(f"{what} {item!r}: {value!r} is not a number") from None
    return out


def _parse_wheels(text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise MmctrlError(f"--wheels {text!r}: expected RIGHT,LEFT (two joint names)")
    return parts[0], parts[1]


def _add_robot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--wheels", metavar="RIGHT,LEFT", help="driving-wheel joint names")
    p.add_argument(
        "--lock",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="lock a joint at a value [rad or m] (repeatable)",
    )
    p.add_argument("--radius", type=float, help="override the wheel radius [m]")
    p.add_argument("--half-track", type=float, help="override the half axle width [m]")


def _inspect(args: argparse.Namespace) -> int:
    from .dynamics import ReducedDynamics, invariant_checks
    from .robot import load_robot

    robot = load_robot(
        args.robot,
        wheels=_parse_wheels(args.wheels),
        lock=_parse_assignments(args.lock, "--lock"),
        radius=args.radius,
        half_track=args.half_track,
        visuals=False,
    )
    joints = _parse_assignments(args.joint, "--joint")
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
        },
        "arms": {k: list(v) for k, v in robot.arms.items()},
        "arm_joints": list(robot.arm_joints),
        "eta": list(robot.eta_names),
        "tau": list(robot.tau_names),
        "locked": robot.locked,
        "joint_values": joints,
        "Mbar": terms.Mbar.tolist(),
        "Bbar": terms.Bbar.tolist(),
        "Gbar": terms.Gbar.tolist(),
        "checks": checks,
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(robot.describe())
    print(f"  source: {robot.source}")
    print(f"  eta = ({', '.join(robot.eta_names)})")
    print(f"  tau = ({', '.join(robot.tau_names)})")
    if robot.locked:
        print(f"  locked: {len(robot.locked)} joints")
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print(f"  Mbar at the neutral configuration:\n{terms.Mbar}")
        print(f"  Bbar:\n{terms.Bbar}")
        print(f"  Gbar: {terms.Gbar}")
    print(
        f"  checks: max|A S| = {checks['AS_max_abs']:.2e}, Mbar SPD = {checks['Mbar_spd']}, "
        f"max|N + N^T| = {checks['passivity_max_abs']:.2e}"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmctrl",
        description="Model-based control of wheeled mobile manipulators.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("inspect", help="load a robot and print its reduced model")
    p.add_argument("robot", help="URDF path, bundled name (dual-arm, diff-drive-base) or "
                   "example-robot-data name")
    _add_robot_options(p)
    p.add_argument(
        "--joint",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="joint value for the evaluated configuration (repeatable)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_inspect)

    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except MmctrlError as exc:
        print(f"mmctrl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mmctrl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
