"""The ``mmctrl`` command line.

Every error mmctrl raises on bad input ends the program with a one-line message on
stderr and exit code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MmctrlError
from .log import MAX_LOG_BYTES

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


def _parse_arms(items: Sequence[str]) -> dict[str, list[str]] | None:
    if not items:
        return None
    arms: dict[str, list[str]] = {}
    for item in items:
        name, sep, joints = item.partition("=")
        names = [j.strip() for j in joints.split(",") if j.strip()]
        if not sep or not name.strip() or not names:
            raise MmctrlError(f"--arm {item!r}: expected NAME=JOINT1,JOINT2,...")
        arms[name.strip()] = names
    return arms


def _parse_wheels(text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise MmctrlError(f"--wheels {text!r}: expected RIGHT,LEFT (two joint names)")
    return parts[0], parts[1]


def _add_package_dir_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="a folder of package:// meshes, trusted for the robot's files (repeatable; "
        "ROS_PACKAGE_PATH is searched too)",
    )


def _add_robot_options(p: argparse.ArgumentParser) -> None:
    _add_package_dir_option(p)
    p.add_argument("--wheels", metavar="RIGHT,LEFT", help="driving-wheel joint names")
    p.add_argument(
        "--lock",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="lock a joint at a value [rad or m] (repeatable)",
    )
    p.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="NAME=J1,J2,...",
        help="an arm and its joints in chain order (repeatable; default: detected)",
    )
    p.add_argument("--radius", type=float, help="override the wheel radius [m]")
    p.add_argument("--half-track", type=float, help="override the half axle width [m]")


def _inspect(args: argparse.Namespace) -> int:
    from .dynamics import ReducedDynamics, invariant_checks
    from .robot import load_robot

    robot = load_robot(
        args.robot,
        wheels=_parse_wheels(args.wheels),
        arms=_parse_arms(args.arm),
        lock=_parse_assignments(args.lock, "--lock"),
        radius=args.radius,
        half_track=args.half_track,
        package_dirs=args.package_dir,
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


def _parse_toml_value(text: str) -> Any:
    """A ``--set`` value: a TOML literal (number, string, array, boolean) or bare text."""
    from .scenario import tomllib

    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def _scenario(args: argparse.Namespace) -> Any:
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario).with_package_dirs(args.package_dir)
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise MmctrlError(f"--set {item!r}: expected KEY=VALUE")
        scenario = scenario.with_value(key.strip(), _parse_toml_value(value.strip()))
    if args.duration is not None:
        scenario = scenario.with_value("duration", args.duration)
    return scenario


def _progress_factory(enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    def factory(name: str, steps: int) -> Any:
        bar = tqdm(total=steps, desc=f"{name:>6}", unit="step", leave=False, mininterval=0.5)

        def update(k: int, n: int) -> None:
            if k % 100 == 0 or k == n:
                bar.update(k - bar.n)
                if k == n:
                    bar.close()

        return update

    return factory


def _split_names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise MmctrlError("--controllers: expected a comma-separated list of names")
    return names


def _run_and_write(args: argparse.Namespace, names: list[str] | None, report: bool) -> int:
    from .experiment import run_scenario, summary, write_results

    scenario = _scenario(args)
    progress = _progress_factory(not args.json and not args.quiet)
    built = None
    if getattr(args, "live", False):
        results = _run_live(args, scenario, names, progress)
    else:
        # visual meshes are loaded (and checked, before the runs) only when something draws
        built = scenario.build(visuals=True) if args.replay else None
        results = run_scenario(scenario, names, progress=progress, built=built)
    out = Path(args.out) if args.out else Path("results") / scenario.name
    written = write_results(scenario, results, out, figures=not args.no_figures)
    replay = None
    if args.replay:
        from .viz.runs import replay_results

        robot = built.robot if built is not None else None
        replay = replay_results(results, Path(args.replay), fps=args.fps, robot=robot)
    if report:
        from .report import write_report

        figures = {k: v for k, v in written.items() if k.endswith(".png")}
        rel_replay = None
        if replay is not None:
            rel_replay = Path(os.path.relpath(replay, out))
        notes = scenario.table.get("report", {}).get("notes", [])
        studies: list[Any] = []
        if not getattr(args, "no_studies", True):
            from .studies import parse_studies, run_studies

            planned = parse_studies(scenario)
            if planned and not args.quiet and not args.json:
                count = sum(len(s.values) for s in planned)
                print(f"running {count} study variants ({len(planned)} studies)", file=sys.stderr)
            studies = run_studies(scenario, planned, workers=min(2, os.cpu_count() or 1))
        md, html_path = write_report(
            scenario, results, out, figures, replay=rel_replay, notes=notes, studies=studies
        )
        written["report.html"] = html_path
    data = summary(scenario, results)
    if args.json:
        print(json.dumps(data))
    else:
        for name, m in data["controllers"].items():
            print(
                f"{name:>6}: SSE position {m['sse_position']:10.4g}  SSE velocity "
                f"{m['sse_velocity']:10.4g}  effort {m['effort']:10.4g}  final |p_e| "
                f"{m['final_position_error']:9.3g}  {m['status']}"
            )
        print(f"wrote {len(written)} files to {out}")
        if report:
            print(f"report: {written['report.html']}")
        if replay is not None:
            print(f"replay: {replay}")
    return 0


def _run_live(
    args: argparse.Namespace, scenario: Any, names: list[str] | None, progress: Any
) -> Any:
    """Run while streaming the motion to a meshcat server on 127.0.0.1 (closed on exit)."""
    import numpy as np

    from .experiment import run_scenario
    from .viz.live import LiveViewer

    built = scenario.build(visuals=True)
    robot = built.robot
    every = max(1, int(round(1.0 / (args.fps * scenario.dt))))
    realtime = None if args.realtime <= 0 else args.realtime
    ts = np.arange(0.0, scenario.duration, 0.05)
    path = np.array([built.reference.base.sample(t).pose[:2] for t in ts])

    def observer(k: int, log: Any) -> None:
        if k % every == 0:
            q = robot.configuration(log.coords[k])
            viewer.update(float(log.t[k]), q, log.ref_pose[k, :2], float(log.ref_pose[k, 2]))

    with LiveViewer(
        robot.model, robot.visual_model, web_port=args.port, realtime_factor=realtime, quiet=True
    ) as viewer:
        print(f"live view: {viewer.url} (serving on 127.0.0.1 only)", file=sys.stderr, flush=True)
        viewer.set_reference_path(path)
        if args.wait_for_browser:
            viewer.wait_for_browser(timeout=args.wait_for_browser)
        return run_scenario(scenario, names, progress=progress, observer=observer, built=built)


def _run(args: argparse.Namespace) -> int:
    return _run_and_write(args, [args.controller] if args.controller else None, report=False)


def _compare(args: argparse.Namespace) -> int:
    return _run_and_write(args, _split_names(args.controllers), report=True)


def _first_line(text: Any) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def _list(args: argparse.Namespace) -> int:
    from .controllers import CONTROLLERS
    from .robot import BUNDLED_ROBOTS
    from .robots_erd import example_robot_names
    from .scenario import BUILTIN_SCENARIOS, load_scenario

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
    erd = example_robot_names()
    if erd:
        print(f"robots (example-robot-data): {', '.join(erd)}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from .viz.runs import replay_logs

    path = replay_logs(
        [Path(p) for p in args.logs],
        Path(args.output),
        fps=args.fps,
        package_dirs=args.package_dir,
        max_bytes=args.max_log_mb * 2**20,
    )
    print(f"replay: {path}")
    return 0


def _add_scenario_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario TOML file or built-in name (case-a, case-b, ...)")
    _add_package_dir_option(p)
    p.add_argument("--out", help="output folder (default results/<scenario>)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--duration", type=float, help="override the scenario's duration [s]")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value, e.g. controllers.hsmnn.k_v=5 (repeatable)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--replay", metavar="FILE.html", help="also write a meshcat HTML replay")
    p.add_argument("--fps", type=float, default=30.0, help="replay frame rate [1/s]")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmctrl",
        description="Model-based control of wheeled mobile manipulators.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("inspect", help="load a robot and print its reduced model")
    p.add_argument(
        "robot",
        help="URDF path, bundled name (dual-arm, diff-drive-base) or example-robot-data name",
    )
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

    p = sub.add_parser("run", help="run one or all controllers of a scenario")
    _add_scenario_options(p)
    p.add_argument("--controller", help="run only this controller")
    p.add_argument(
        "--live", action="store_true", help="stream the motion to meshcat (127.0.0.1) while it runs"
    )
    p.add_argument(
        "--realtime",
        type=float,
        default=1.0,
        help="with --live: pace at this multiple of real time (0 = as fast as possible)",
    )
    p.add_argument("--port", type=int, default=7000, help="with --live: first web port to try")
    p.add_argument(
        "--wait-for-browser",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="with --live: wait up to this long for a browser to connect before running",
    )
    p.set_defaults(func=_run)

    p = sub.add_parser("compare", help="run controllers side by side and write a report")
    _add_scenario_options(p)
    p.add_argument("--controllers", metavar="A,B,...", help="controllers to compare")
    p.add_argument(
        "--no-studies", action="store_true", help="skip the scenario's [[report.study]] runs"
    )
    p.set_defaults(func=_compare)

    p = sub.add_parser("list", help="list built-in scenarios, controllers and robots")
    p.set_defaults(func=_list)

    p = sub.add_parser("replay", help="write a meshcat HTML replay of saved logs")
    p.add_argument("logs", nargs="+", help="simulation logs (.npz) written by mmctrl run")
    p.add_argument("-o", "--output", required=True, help="the HTML file to write")
    p.add_argument("--fps", type=float, default=30.0, help="replay frame rate [1/s]")
    _add_package_dir_option(p)
    p.add_argument(
        "--max-log-mb",
        type=float,
        default=MAX_LOG_BYTES / 2**20,
        metavar="MB",
        help=f"refuse a log that unpacks to more than this (default {MAX_LOG_BYTES >> 20})",
    )
    p.set_defaults(func=_replay)

    from .sweep import add_sweep_parser

    add_sweep_parser(sub)
    return parser


def _one_line_warnings() -> None:
    """mmctrl's own warnings (a dropped texture) as one line on stderr."""
    import warnings

    from .resources import AssetWarning

    shown = warnings.showwarning
    if getattr(shown, "__name__", "") == "_mmctrl_show":
        return

    def _mmctrl_show(message: Any, category: Any, *args: Any, **kwargs: Any) -> None:
        if issubclass(category, AssetWarning):
            print(f"mmctrl: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, *args, **kwargs)

    warnings.showwarning = _mmctrl_show


def main(argv: Sequence[str] | None = None) -> int:
    _one_line_warnings()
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
