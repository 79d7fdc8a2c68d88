from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .._ranges import FPS, PORT, POSITIVE, SECONDS, one_line
from ..controllers import controller_name
from ..errors import MmctrlError
from ..outputs import json_text
from ..signals.log import MAX_LOG_BYTES
from ..studies.scenario import PLANT_ENGINES
from .common import (
    EXIT_CODES,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    add_override_options,
    add_package_dir_option,
    add_scenario_argument,
    run_inputs,
    scenario_from_args,
    split_names,
    writable_target,
)

__all__ = [
    "add_replay_parser",
    "add_run_parsers",
    "compare_command",
    "replay_command",
    "run_command",
]


def add_run_parsers(sub: Any) -> None:
    """Add ``mmctrl run`` and ``compare`` to the subparsers ``sub``."""
    p = sub.add_parser("run", help="run one or all controllers of a scenario", epilog=EXIT_CODES)
    _add_scenario_options(p)
    p.add_argument("--controller", help="run only this controller")
    p.add_argument(
        "--live", action="store_true", help="stream the motion to meshcat (127.0.0.1) while it runs"
    )
    p.add_argument(
        "--realtime",
        type=SECONDS.argtype(),
        default=1.0,
        help="with --live: pace at this multiple of real time (0 = as fast as possible)",
    )
    p.add_argument(
        "--port",
        type=PORT.argtype(),
        default=7000,
        help="with --live: first web port to try (0: any free port)",
    )
    p.add_argument(
        "--wait-for-browser",
        type=SECONDS.argtype(),
        default=0.0,
        metavar="SECONDS",
        help="with --live: wait up to this long for a browser to connect before running",
    )
    p.set_defaults(func=run_command)

    p = sub.add_parser(
        "compare", help="run controllers side by side and write a report", epilog=EXIT_CODES
    )
    _add_scenario_options(p)
    p.add_argument("--controllers", metavar="A,B,...", help="controllers to compare")
    p.add_argument(
        "--plants",
        metavar="A,B",
        help="the comparison on each of these plants (reduced, mujoco) into <out>/<plant>/, "
        "and <out>/plants.md, plants.html: the plants side by side",
    )
    studies = p.add_mutually_exclusive_group()
    studies.add_argument(
        "--studies",
        action="store_true",
        help="also run the scenario's [[report.study]] studies (one parameter over a few "
        "values, a full run each) and put them in the report",
    )
    studies.add_argument(
        "--no-studies",
        action="store_true",
        help="do not run the studies (the default; the report says they were not run)",
    )
    p.add_argument(
        "--gains",
        metavar="BEST.toml",
        help="also run the controllers with these gains ([controllers.NAME] tables, e.g. "
        "mmctrl tune's best.toml) and judge the claims under default and tuned gains",
    )
    p.set_defaults(func=compare_command)


def add_replay_parser(sub: Any) -> None:
    """Add ``mmctrl replay`` to the subparsers ``sub``."""
    p = sub.add_parser(
        "replay", help="write a meshcat HTML replay of saved logs", epilog=EXIT_CODES
    )
    p.add_argument(
        "logs", nargs="+", help="simulation logs (.npz) written by mmctrl run, of one scenario"
    )
    p.add_argument("-o", "--output", required=True, help="the HTML file to write")
    p.add_argument("--fps", type=FPS.argtype(), default=30.0, help="replay frame rate [1/s]")
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite the output even if mmctrl did not write it or it is one of the logs",
    )
    add_package_dir_option(p)
    p.add_argument(
        "--max-log-mb",
        type=POSITIVE.argtype(),
        default=MAX_LOG_BYTES / 2**20,
        metavar="MB",
        help=f"refuse a log that unpacks to more than this (default {MAX_LOG_BYTES >> 20})",
    )
    p.set_defaults(func=replay_command)


def _add_scenario_options(p: argparse.ArgumentParser) -> None:
    add_scenario_argument(p)
    p.add_argument("--out", help="output folder (default results/<scenario>)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_override_options(p, "override a scenario value, e.g. controllers.hsmnn.k_v=5")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--replay", metavar="FILE.html", help="also write a meshcat HTML replay")
    p.add_argument(
        "--fps",
        type=FPS.argtype(),
        help="replay and live frame rate [1/s], > 0, at most the control rate 1/dt "
        "(default 30, or 1/dt if lower)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite output files mmctrl did not write, or inputs of the run",
    )


def _preflight_outputs(args: argparse.Namespace, out: Path) -> None:
    """The output checks of run and compare, before the scenario runs."""
    writable_target(out, "--out", folder=True)
    if args.replay:
        writable_target(Path(args.replay), "--replay", folder=False)


def _progress_factory(enabled: bool) -> Any:
    from .progress import progress_factory

    return progress_factory(enabled)


def _metric(value: Any, width: int, spec: str) -> str:
    from ..reports.report import MISSING

    return f"{MISSING:>{width}}" if value is None else f"{value:{width}{spec}}"


def _status(m: dict[str, Any]) -> str:
    from ..sim.metrics import status_text

    if m["status"] in ("diverged", "tipped") and m.get("t_end") is not None:
        return f"{m['status']} at t = {m['t_end']:.6g} s: {m.get('cause') or ''}".rstrip(": ")
    return status_text(m)


def _print_summary(data: dict[str, Any]) -> None:
    from ..reports.report import saturation_cell

    for name, m in data["controllers"].items():
        print(
            f"{name:>6}: SSE position {_metric(m['sse_position'], 10, '.4g')}  SSE velocity "
            f"{_metric(m['sse_velocity'], 10, '.4g')}  effort {_metric(m['effort'], 10, '.4g')}"
            f"  final |p_e| {_metric(m['final_position_error'], 9, '.3g')}  peak tau_cmd "
            f"{_metric(m.get('peak_tau_cmd'), 9, '.4g')}  peak tau "
            f"{_metric(m.get('peak_tau'), 9, '.4g')}  saturation {saturation_cell(m)}  "
            f"{_status(m)}"
        )


def _run_and_write(args: argparse.Namespace, names: list[str] | None, report: bool) -> int:
    from ..limits import check_fps
    from ..outputs import OutputFolder, record_written
    from ..studies.assembly import build
    from ..studies.experiment import RunInterrupted, run_scenario, summary, write_results
    from .progress import compile_notice

    scenario = scenario_from_args(args)
    # the frame rate is checked before anything runs: a given --fps beyond the control
    # rate is refused, the default (30) is lowered to it
    given = args.fps is not None
    args.fps = check_fps(args.fps if given else 30.0, scenario.dt, refuse=given)
    progress = _progress_factory(not args.json and not args.quiet)
    out = Path(args.out) if args.out else Path("results") / scenario.name
    _preflight_outputs(args, out)
    if report and getattr(args, "studies", False):
        from ..studies.parameter import parse_studies

        parse_studies(scenario)  # a study value the scenario refuses: before any run
    replay_path = Path(args.replay) if args.replay else None
    planned_names = names or list(scenario.controller_names)
    for name in planned_names:
        scenario.controller_params(name)  # unknown names: refused before --out is created
    tuned_scenario, tuned_names = _tuned_variant(args, scenario, planned_names)
    inputs = run_inputs(scenario, getattr(args, "gains", None))
    from ..reports.figure_worker import FigureDrawer

    # the figures' worker is forked now: it imports matplotlib while the runs simulate
    drawer = FigureDrawer(enabled=not args.no_figures)
    with drawer, OutputFolder(out, force=args.force, inputs=inputs) as folder:
        # refuse before simulating: every file this command will write
        planned = [f"{n}.{ext}" for n in planned_names for ext in ("npz", "csv")]
        planned.append("metrics.json")
        if not args.no_figures:
            from ..reports.figure_list import CAPTIONS, ee_figure_name

            planned += [f"{key}.png" for key in CAPTIONS]
            # one figure per end-effector task: a user's file of that name is refused too
            tasks = scenario.table.get("reference", {}).get("ee", {})
            planned += [ee_figure_name(str(name)) for name in tasks]
        if report:
            planned += ["report.md", "report.html"]
        folder.plan(planned)
        if replay_path is not None:
            folder.plan_file(replay_path)
        interrupted: list[str] = []
        built = None
        try:
            with compile_notice(enabled=not args.quiet):
                if getattr(args, "live", False):
                    results = _run_live(args, scenario, names, progress)
                else:
                    # visual meshes are loaded (and checked, before the runs) only when
                    # something draws
                    built = build(scenario, visuals=True) if replay_path is not None else None
                    results = run_scenario(scenario, names, progress=progress, built=built)
        except RunInterrupted as exc:
            results, interrupted = exc.results, exc.interrupted
        folder.begin()  # from here on no previous report, replay or metrics is left
        if not interrupted:  # drawn while the logs, replay and studies are written
            drawer.submit(results)
        written = write_results(scenario, results, out, figures=False, interrupted=interrupted)
        for path in written.values():
            folder.wrote(path)

        def write_figures() -> None:
            if not drawer.enabled:
                return
            figures = drawer.write(out)
            for path in figures.values():
                folder.wrote(path)
            written.update(figures)

        if not report:
            write_figures()
        data = summary(scenario, results, interrupted)
        if interrupted:
            folder.finish()
            if args.json:
                print(json_text(data, indent=None), end="")
            else:
                _print_summary(data)
            done = ", ".join(results) or "none"
            print(
                f"mmctrl: interrupted: wrote the results of {done} to {out} "
                f"({', '.join(interrupted)}: interrupted; no figures, replay or report)",
                file=sys.stderr,
            )
            return EXIT_INTERRUPTED
        replay = None
        if replay_path is not None:
            from ..viz.runs import replay_results

            # a log's robot_spec cannot raise the URDF size limits: a scenario that does
            # hands its own robot to the replay
            # the replay draws the robot this run loaded (a log's robot_spec could not
            # raise the URDF size limits, and needs no second loading)
            robot = built.robot if built is not None else None
            replay = replay_results(results, replay_path, fps=args.fps, robot=robot)
            folder.wrote(replay)
            if folder.name(replay) is None:
                record_written([replay])
        claims = None
        if report:
            from ..reports.claims import check_claims, claim_verdict
            from ..reports.report import write_report

            rel_replay = None
            if replay is not None:
                rel_replay = Path(os.path.relpath(replay, out))
            notes = scenario.table.get("report", {}).get("notes", [])
            studies: list[Any] = []
            if getattr(args, "studies", False):
                from ..studies.parameter import parse_studies, run_studies

                planned_studies = parse_studies(scenario)
                if planned_studies and not args.quiet and not args.json:
                    count = sum(len(s.values) for s in planned_studies)
                    print(
                        f"running {count} study variants ({len(planned_studies)} studies)",
                        file=sys.stderr,
                    )
                try:
                    studies = run_studies(
                        scenario, planned_studies, workers=min(2, os.cpu_count() or 1)
                    )
                except KeyboardInterrupt:
                    write_figures()
                    folder.finish()
                    print(
                        f"mmctrl: interrupted during the studies: the runs' results are in "
                        f"{out}, the report was not written",
                        file=sys.stderr,
                    )
                    return EXIT_INTERRUPTED
            tuned = None
            if tuned_scenario is not None:  # compare --gains: the tuned gains beside
                tuned = {**results, **run_scenario(tuned_scenario, tuned_names)}
            write_figures()
            figures = {k: v for k, v in written.items() if k.endswith(".png")}
            md, html_path = write_report(
                scenario,
                results,
                out,
                figures,
                replay=rel_replay,
                notes=notes,
                studies=studies,
                tuned=tuned,
            )
            folder.wrote(md)
            folder.wrote(html_path)
            written["report.html"] = html_path
            from ..reports.claims import claims_matrix

            stated = scenario.table.get("report", {}).get("claims", [])
            claims = [{**c, "verdict": claim_verdict(c)} for c in check_claims(stated, results)]
            readings = claims_matrix(
                stated, {"default": results, **({"tuned": tuned} if tuned is not None else {})}
            )
            if tuned is not None:
                from ..reports.report import tuned_runs

                data["tuned"] = summary(tuned_scenario, tuned_runs(results, tuned))["controllers"]
        folder.finish()
    if claims is not None:
        data["claims"] = claims
        data["claims_readings"] = readings
    if args.json:
        print(json_text(data, indent=None), end="")
    else:
        _print_summary(data)
        if data.get("tuned"):
            print(f"with the gains of {args.gains}:")
            _print_summary({"controllers": data["tuned"]})
        print(f"wrote {len(written)} files to {out}")
        if report:
            print(f"report: {written['report.html']}")
        if replay is not None:
            print(f"replay: {replay}")
    diverged = [name for name, r in results.items() if r.status in ("diverged", "tipped")]
    if diverged:
        how = " or ".join(sorted({results[name].status for name in diverged}))
        print(
            f"mmctrl: {', '.join(diverged)} {how}: metrics not comparable (exit code "
            f"{EXIT_DIVERGED})",
            file=sys.stderr,
        )
        return EXIT_DIVERGED
    return 0


def _tuned_variant(
    args: argparse.Namespace, scenario: Any, names: Sequence[str]
) -> tuple[Any, list[str]]:
    """``compare --gains FILE``: the scenario with the file's gains and the compared
    controllers they change (checked before anything runs); ``(None, [])`` without it."""
    path = getattr(args, "gains", None)
    if path is None:
        return None, []
    from ..studies.tune import apply_gains, load_gains

    gains = load_gains(path)
    unknown = sorted(set(gains) - set(names))
    if unknown:
        raise MmctrlError(
            f"--gains {path}: controllers.{unknown[0]}: not a compared controller "
            f"({', '.join(names)})"
        )
    return apply_gains(scenario, gains, origin=f"--gains {path}"), list(gains)


def _run_live(
    args: argparse.Namespace, scenario: Any, names: list[str] | None, progress: Any
) -> Any:
    """Run while streaming the motion to a meshcat server on 127.0.0.1 (closed on exit).

    No browser within ``--wait-for-browser`` seconds is an error (one line, exit 2).
    """
    import math

    import numpy as np

    if not (math.isfinite(args.wait_for_browser) and 0 <= args.wait_for_browser <= 3600):
        raise MmctrlError(f"--wait-for-browser {args.wait_for_browser}: expected 0 to 3600 s")
    if not (math.isfinite(args.realtime) and args.realtime >= 0):
        raise MmctrlError(f"--realtime {args.realtime}: expected a finite number >= 0")
    if not 0 <= args.port <= 65535:
        raise MmctrlError(f"--port {args.port}: expected 0 to 65535")

    from ..studies.assembly import build
    from ..studies.experiment import run_scenario
    from ..viz.live import LiveViewer, LiveViewerError

    built = build(scenario, visuals=True)
    robot = built.robot
    every = max(1, int(round(1.0 / (args.fps * scenario.dt))))
    realtime = None if args.realtime <= 0 else args.realtime
    ts = np.arange(0.0, scenario.duration, 0.05)
    path = np.array([built.reference.base.sample(t).pose[:2] for t in ts])

    def observer(k: int, log: Any) -> None:
        if k % every == 0:
            q = robot.configuration(log.coords[k])
            viewer.update(float(log.t[k]), q, log.ref_pose[k, :2], float(log.ref_pose[k, 2]))

    try:
        with LiveViewer(
            robot.model,
            robot.visual_model,
            asset_roots=robot.asset_folders(),
            web_port=args.port,
            realtime_factor=realtime,
            quiet=True,
        ) as viewer:
            url = viewer.url
            print(f"live view: {url} (serving on 127.0.0.1 only)", file=sys.stderr, flush=True)
            viewer.set_reference_path(path)
            if args.wait_for_browser:
                viewer.wait_for_browser(timeout=args.wait_for_browser)
            return run_scenario(scenario, names, progress=progress, observer=observer, built=built)
    except LiveViewerError as exc:  # no browser in time, port taken, server gone
        raise MmctrlError(f"--live: {one_line(exc)}") from None


def run_command(args: argparse.Namespace) -> int:
    """``mmctrl run``: run one or all controllers of a scenario and write the results.

    ``args``: the parsed command line.
    """
    names = [controller_name(args.controller)] if args.controller else None
    return _run_and_write(args, names, report=False)


def compare_command(args: argparse.Namespace) -> int:
    """``mmctrl compare``: run controllers side by side and write a report (``--plants``: on each
    plant).

    ``args``: the parsed command line."""
    if args.plants is None:
        return _run_and_write(args, split_names(args.controllers), report=True)
    return _compare_plants(args)


def _compare_plants(args: argparse.Namespace) -> int:
    """``compare --plants A,B``: the comparison on each plant into ``<out>/<plant>/`` (its
    own report, logs and figures), then ``plants.md`` and ``plants.html`` in ``<out>``: the
    controllers on every plant side by side and the claims per plant."""
    from ..outputs import OutputFolder, read_regular
    from ..reports.plants_report import write_plants_report

    plants = split_names(args.plants, "--plants") or []
    for plant in plants:
        if plant not in PLANT_ENGINES:
            raise MmctrlError(
                f"--plants: unknown plant {plant!r}; plants: {', '.join(PLANT_ENGINES)}"
            )
    if len(set(plants)) != len(plants):
        raise MmctrlError(f"--plants {args.plants}: a plant is named twice")
    if args.plant is not None:
        raise MmctrlError("--plant and --plants: give one of them")
    if args.replay:
        raise MmctrlError("--replay with --plants: replay one plant's logs (mmctrl replay)")
    scenario = scenario_from_args(args)
    for plant in plants:  # bad settings of a plant: before anything runs
        scenario.with_value("plant.engine", plant, origin=f"--plants {args.plants}")
    out = Path(args.out) if args.out else Path("results") / scenario.name
    _preflight_outputs(args, out)
    codes, runs = [], {}
    inputs = run_inputs(scenario, getattr(args, "gains", None))
    from ..reports.figure_worker import FigureDrawer

    # the figures' worker is forked now: it imports matplotlib while the runs simulate
    drawer = FigureDrawer(enabled=not args.no_figures)
    with drawer, OutputFolder(out, force=args.force, inputs=inputs) as folder:
        folder.plan(["plants.md", "plants.html"])  # refused before any plant runs
        for plant in plants:
            folder.subfolder(plant)  # each plant's own --out: not a link
        for plant in plants:
            sub = argparse.Namespace(**{**vars(args), "plant": plant, "out": str(out / plant)})
            code = _run_and_write(sub, split_names(args.controllers), report=True)
            if code == EXIT_INTERRUPTED:
                return code
            codes.append(code)
            raw = read_regular(out / plant / "metrics.json", follow=False) or b"{}"
            runs[plant] = json.loads(raw)["controllers"]
        folder.begin()
        for path in write_plants_report(scenario, runs, out):
            folder.wrote(path)
        folder.finish()
    if not args.json:
        print(f"plants side by side: {out / 'plants.html'}")
    return max(codes, default=0)


def replay_command(args: argparse.Namespace) -> int:
    """``mmctrl replay``: a meshcat HTML replay of saved logs.

    ``args``: the parsed command line.
    """
    from ..limits import check_fps
    from ..outputs import check_target, record_written
    from ..viz.runs import replay_logs

    for log in args.logs:
        if not Path(log).is_file():
            problem = "does not exist"
            if Path(log).is_dir():
                problem = "is a folder"
            elif Path(log).exists():
                problem = "is not a regular file (a FIFO, socket or device)"
            raise MmctrlError(f"replay: {log}: {problem}; give a log (.npz) written by mmctrl")
    writable_target(Path(args.output), "-o", folder=False)
    check_fps(args.fps)
    logs = [Path(p) for p in args.logs]
    check_target(Path(args.output), inputs=logs, force=args.force)
    path = replay_logs(
        logs,
        Path(args.output),
        fps=args.fps,
        package_dirs=args.package_dir,
        max_bytes=args.max_log_mb * 2**20,
    )
    record_written([path])
    print(f"replay: {path}")
    return 0
