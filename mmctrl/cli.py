"""The ``mmctrl`` command line.

Every error mmctrl raises on bad input ends the program with a one-line message on
stderr and exit code 2 (no traceback); so does a bad command line (argparse's usage text
is left to ``--help``). Numbers are checked as they are parsed, scenarios as they are
loaded and output paths before anything runs. Anything else that escapes is a bug: one
line, ``internal error: ... please report``, exit code 1.

Exit codes:

* 0: done;
* 1: a bug in mmctrl (``internal error: ...``; ``MMCTRL_DEBUG=1`` shows the traceback);
* 2: bad input, or an output mmctrl will not write (a one-line message on stderr, no
  traceback): an error mmctrl raises, another command writing to the same ``--out``
  folder, a file there mmctrl did not write or an input of the command (``--force``
  overwrites it);
* 3: ``run`` or ``compare`` finished and wrote its results, but a run diverged: its
  scored metrics are ``null`` in JSON and "—" in tables, and the claims involving it
  read ``not comparable (...)``;
* 4: ``sweep`` finished and wrote its table, summary and report, but some runs were
  refused (a drawn value invalid for its key, e.g. a ``normal()`` tail giving a negative
  gain) or failed (status ``error`` in ``runs.csv``); the summary counts them
  (``invalid_draws``, ``failed``) and the last lines printed say so;
* 130: interrupted (Ctrl-C); ``run`` and ``compare`` first write the results of the
  controllers that had finished and list the others as ``interrupted`` in ``metrics.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from ._ranges import ANY, COUNT, DURATION, FPS, LENGTH, PORT, POSITIVE, SECONDS, SEED, one_line
from .controllers import controller_name
from .errors import MmctrlError
from .log import MAX_LOG_BYTES
from .scenario import PLANT_ENGINES

__all__ = ["EXIT_DIVERGED", "EXIT_INTERRUPTED", "EXIT_REFUSED", "build_parser", "main"]

EXIT_DIVERGED = 3
#: ``sweep``: results written, but some runs were refused (an invalid draw) or failed
EXIT_REFUSED = 4
EXIT_INTERRUPTED = 130
EXIT_CODES = (
    "exit codes: 0 done; 1 a bug in mmctrl ('internal error', please report; "
    "MMCTRL_DEBUG=1 shows the traceback); 2 bad input or an output mmctrl will not "
    "overwrite (one line on stderr); 3 (run, compare) results written but a run diverged "
    "(or tipped over on the MuJoCo plant); 4 (sweep) results written but some runs were "
    "refused or failed; 130 interrupted "
    "(run, compare: the finished controllers' results are written)."
)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``mmctrl run: error: ...``) and exit code 2.

    Negative numbers in any spelling (``-1e308``, ``-inf``) are values, not options, so
    ``--duration -inf`` is refused by the range check rather than as a missing value.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
        )

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parse_assignments(items: Sequence[str], what: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise MmctrlError(f"{what} {item!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = ANY.check(float(value))
        except ValueError:
            raise MmctrlError(f"{what} {item!r}: {ANY.problem(value.strip())}") from None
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
        help="lock a joint, or every joint a glob pattern matches ('caster_*=0'), at a "
        "value [rad or m] (repeatable)",
    )
    p.add_argument(
        "--no-auto-lock-casters",
        action="store_true",
        help="do not lock the detected passive casters (a vertical swivel and a caster "
        "wheel on the base); naming a caster joint in --lock, --arm or --wheels also "
        "overrides it",
    )
    p.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="NAME=J1,J2,...",
        help="an arm and its joints in chain order (repeatable; default: detected)",
    )
    p.add_argument(
        "--repair-inertia",
        action="store_true",
        help="replace physically invalid link inertias by the nearest valid ones (each "
        "repair printed) instead of refusing the URDF ([robot] repair_inertia in a scenario)",
    )
    p.add_argument("--radius", type=LENGTH.argtype(), help="override the wheel radius [m]")
    p.add_argument("--half-track", type=LENGTH.argtype(), help="override the half axle width [m]")


def _inspect(args: argparse.Namespace) -> int:
    from .actuators import unlimited_joints
    from .dynamics import ReducedDynamics, invariant_checks
    from .robot import inertia_repair_lines, inertia_repair_records, limit_lines, load_robot

    robot = load_robot(
        args.robot,
        wheels=_parse_wheels(args.wheels),
        arms=_parse_arms(args.arm),
        lock=_parse_assignments(args.lock, "--lock"),
        radius=args.radius,
        half_track=args.half_track,
        package_dirs=args.package_dir,
        visuals=False,
        auto_lock_casters=not args.no_auto_lock_casters,
        repair_inertia=True if args.repair_inertia else None,
        max_joints=args.max_joints,
        max_depth=args.max_depth,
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
    if args.json:
        print(json.dumps(info, indent=2))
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
        from .robot import name_list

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
    return 0


def _scenario(args: argparse.Namespace) -> Any:
    from .scenario import apply_overrides, load_scenario

    scenario = load_scenario(args.scenario).with_package_dirs(args.package_dir)
    scenario = apply_overrides(scenario, args.set, args.duration)
    if getattr(args, "plant", None) is not None:  # the override plant.engine=...
        scenario = scenario.with_value("plant.engine", args.plant, origin=f"--plant {args.plant}")
    return scenario


def _writable_target(path: Path, what: str, *, folder: bool) -> None:
    """Refuse, before anything runs, an output ``path`` that cannot be written.

    ``folder``: ``path`` is a folder to create or reuse (``--out``), else a file to write
    (``--replay``, ``-o``). The nearest existing ancestor must be a writable folder
    (probed with a temporary entry, removed at once).
    """
    if path.is_dir() and not folder:
        raise MmctrlError(f"{what} {path}: is a folder; give a file name")
    if path.exists() and not path.is_dir() and folder:
        raise MmctrlError(f"{what} {path}: exists and is not a folder")
    ancestor = path if folder else path.parent
    ancestor = Path(os.path.abspath(ancestor))
    while not ancestor.exists() and not ancestor.is_symlink() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise MmctrlError(f"{what} {path}: {ancestor} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".mmctrl-probe-", dir=ancestor))
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise MmctrlError(f"{what} {path}: cannot write in {ancestor} ({reason})") from None


#: a Dask scheduler's address: [scheme://]HOST:PORT (HOST may be a bracketed IPv6 address)
_SCHEDULER = re.compile(r"^(?:[a-z]+://)?(?:\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):\d{1,5}$")


def _preflight_sweep(args: argparse.Namespace) -> None:
    """The checks of sweep before it plans anything: its folder and scheduler address."""
    _writable_target(Path(args.out), "--out", folder=True)
    if getattr(args, "scheduler", None) is not None and not _SCHEDULER.match(args.scheduler):
        raise MmctrlError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT")


def _preflight_outputs(args: argparse.Namespace, out: Path) -> None:
    """The output checks of run and compare, before the scenario runs."""
    _writable_target(out, "--out", folder=True)
    if args.replay:
        _writable_target(Path(args.replay), "--replay", folder=False)


def _progress_factory(enabled: bool) -> Any:
    from .progress import progress_factory

    return progress_factory(enabled)


def _split_names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [controller_name(n.strip()) for n in text.split(",") if n.strip()]
    if not names:
        raise MmctrlError("--controllers: expected a comma-separated list of names")
    return names


def _inputs(scenario: Any) -> list[Path]:
    """The files a run reads (never overwritten without --force)."""
    paths = [Path(scenario.source)]
    with contextlib.suppress(MmctrlError, KeyError, TypeError, ValueError):
        paths.append(Path(str(scenario.robot_spec()["source"])))
    return [p for p in paths if p.is_file()]


def _metric(value: Any, width: int, spec: str) -> str:
    from .report import MISSING

    return f"{MISSING:>{width}}" if value is None else f"{value:{width}{spec}}"


def _status(m: dict[str, Any]) -> str:
    if m["status"] in ("diverged", "tipped") and m.get("t_end") is not None:
        return f"{m['status']} at t = {m['t_end']:.6g} s: {m.get('cause') or ''}".rstrip(": ")
    return str(m["status"])


def _print_summary(data: dict[str, Any]) -> None:
    from .report import saturation_cell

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
    from .experiment import RunInterrupted, run_scenario, summary, write_results
    from .limits import check_fps
    from .outputs import OutputFolder, record_written
    from .progress import compile_notice

    scenario = _scenario(args)
    # the frame rate is checked before anything runs: a given --fps beyond the control
    # rate is refused, the default (30) is lowered to it
    given = args.fps is not None
    args.fps = check_fps(args.fps if given else 30.0, scenario.dt, refuse=given)
    progress = _progress_factory(not args.json and not args.quiet)
    out = Path(args.out) if args.out else Path("results") / scenario.name
    _preflight_outputs(args, out)
    if report and not getattr(args, "no_studies", True):
        from .studies import parse_studies

        parse_studies(scenario)  # a study value the scenario refuses: before any run
    replay_path = Path(args.replay) if args.replay else None
    planned_names = names or list(scenario.controller_names)
    for name in planned_names:
        scenario.controller_params(name)  # unknown names: refused before --out is created
    tuned_scenario, tuned_names = _tuned_variant(args, scenario, planned_names)
    with OutputFolder(out, force=args.force, inputs=_inputs(scenario)) as folder:
        # refuse before simulating: every file this command will write
        planned = [f"{n}.{ext}" for n in planned_names for ext in ("npz", "csv")]
        planned.append("metrics.json")
        if not args.no_figures:
            from .plotting import FIGURES

            planned += [f"{key}.png" for key in FIGURES]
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
                    built = scenario.build(visuals=True) if replay_path is not None else None
                    results = run_scenario(scenario, names, progress=progress, built=built)
        except RunInterrupted as exc:
            results, interrupted = exc.results, exc.interrupted
        folder.begin()  # from here on no previous report, replay or metrics is left
        written = write_results(
            scenario,
            results,
            out,
            figures=not args.no_figures and not interrupted,
            interrupted=interrupted,
        )
        for path in written.values():
            folder.wrote(path)
        data = summary(scenario, results, interrupted)
        if interrupted:
            folder.finish()
            if args.json:
                print(json.dumps(data))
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
            from .viz.runs import replay_results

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
            from .report import check_claims, claim_verdict, write_report

            figures = {k: v for k, v in written.items() if k.endswith(".png")}
            rel_replay = None
            if replay is not None:
                rel_replay = Path(os.path.relpath(replay, out))
            notes = scenario.table.get("report", {}).get("notes", [])
            studies: list[Any] = []
            if not getattr(args, "no_studies", True):
                from .studies import parse_studies, run_studies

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
            from .claims import claims_matrix

            stated = scenario.table.get("report", {}).get("claims", [])
            claims = [{**c, "verdict": claim_verdict(c)} for c in check_claims(stated, results)]
            readings = claims_matrix(
                stated, {"default": results, **({"tuned": tuned} if tuned is not None else {})}
            )
            if tuned is not None:
                from .report import tuned_runs

                data["tuned"] = summary(tuned_scenario, tuned_runs(results, tuned))["controllers"]
        folder.finish()
    if claims is not None:
        data["claims"] = claims
        data["claims_readings"] = readings
    if args.json:
        print(json.dumps(data))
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
    from .tune import apply_gains, load_gains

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

    from .experiment import run_scenario
    from .viz.live import LiveViewer, LiveViewerError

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


def _run(args: argparse.Namespace) -> int:
    names = [controller_name(args.controller)] if args.controller else None
    return _run_and_write(args, names, report=False)


def _compare(args: argparse.Namespace) -> int:
    if args.plants is None:
        return _run_and_write(args, _split_names(args.controllers), report=True)
    return _compare_plants(args)


def _compare_plants(args: argparse.Namespace) -> int:
    """``compare --plants A,B``: the comparison on each plant into ``<out>/<plant>/`` (its
    own report, logs and figures), then ``plants.md`` and ``plants.html`` in ``<out>``: the
    controllers on every plant side by side and the claims per plant."""
    from .outputs import OutputFolder
    from .plants_report import write_plants_report

    plants = _split_names(args.plants) or []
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
    scenario = _scenario(args)
    for plant in plants:  # bad settings of a plant: before anything runs
        scenario.with_value("plant.engine", plant, origin=f"--plants {args.plants}")
    out = Path(args.out) if args.out else Path("results") / scenario.name
    _preflight_outputs(args, out)
    codes, runs = [], {}
    for plant in plants:
        sub = argparse.Namespace(**{**vars(args), "plant": plant, "out": str(out / plant)})
        code = _run_and_write(sub, _split_names(args.controllers), report=True)
        if code == EXIT_INTERRUPTED:
            return code
        codes.append(code)
        runs[plant] = json.loads((out / plant / "metrics.json").read_text())["controllers"]
    with OutputFolder(out, force=args.force, inputs=_inputs(scenario)) as folder:
        folder.plan(["plants.md", "plants.html"])
        folder.begin()
        for path in write_plants_report(scenario, runs, out):
            folder.wrote(path)
        folder.finish()
    if not args.json:
        print(f"plants side by side: {out / 'plants.html'}")
    return max(codes, default=0)


def _first_line(text: Any) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def _list(args: argparse.Namespace) -> int:
    from .controllers import CONTROLLERS
    from .robot import BUNDLED_ROBOTS
    from .robots_erd import wheeled_example_robot_names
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
    erd, four_wheel = wheeled_example_robot_names()
    if erd:
        print(f"robots (example-robot-data, wheeled): {', '.join(erd)}")
    if four_wheel:
        print(
            "robots (example-robot-data, several driving axles; need --wheels RIGHT,LEFT and "
            f"--lock on the other wheels): {', '.join(four_wheel)}"
        )
    return 0


def _replay(args: argparse.Namespace) -> int:
    from .limits import check_fps
    from .outputs import check_target, record_written
    from .viz.runs import replay_logs

    for log in args.logs:
        if not Path(log).is_file():
            problem = "is a folder" if Path(log).is_dir() else "does not exist"
            raise MmctrlError(f"replay: {log}: {problem}; give a log (.npz) written by mmctrl")
    _writable_target(Path(args.output), "-o", folder=False)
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


def _add_override_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--duration`` and ``--set`` (both read by :func:`_scenario`, the one place they are
    parsed: :func:`mmctrl.scenario.apply_overrides`)."""
    p.add_argument(
        "--duration", type=DURATION.argtype(), help="override the scenario's duration [s]"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"{what} (repeatable)",
    )
    p.add_argument(
        "--plant",
        choices=PLANT_ENGINES,
        help="the true plant: reduced (the default: the reduced model) or mujoco (MuJoCo "
        "contact physics); the same as --set plant.engine=...",
    )


def _add_scenario_argument(p: argparse.ArgumentParser, optional: bool = False) -> None:
    """The positional ``scenario`` (``optional``: may be left out, for ``tune --study``) and
    ``--package-dir`` (read by :func:`_scenario`)."""
    p.add_argument(
        "scenario",
        nargs="?" if optional else None,
        help="scenario TOML file or built-in name (case-a, case-b, ...)",
    )
    _add_package_dir_option(p)


def _add_study_parser(
    sub: Any, name: str, help: str, description: str, optional: bool = False
) -> argparse.ArgumentParser:
    """Add ``mmctrl NAME`` (sweep, tune: many runs of a scenario) with its scenario argument
    (``optional``: a built-in study may stand in for it)."""
    p: argparse.ArgumentParser = sub.add_parser(
        name, epilog=EXIT_CODES, help=help, description=description
    )
    _add_scenario_argument(p, optional)
    return p


def _add_size_option(
    p: argparse.ArgumentParser, flag: str, help: str, required: bool = True
) -> None:
    """The count ``flag N`` of sweep and tune (``--samples``, ``--trials``; ``required``
    unless a built-in study gives it): a larger N on an existing ``--out`` extends that
    study."""
    p.add_argument(flag, type=COUNT.argtype(), required=required, metavar="N", help=help)


def _add_vary_option(p: argparse.ArgumentParser, help: str, **kw: Any) -> None:
    """``--vary KEY=DIST`` (repeatable; :func:`_vary_args` reads it); ``kw``: more of
    ``add_argument`` (``required`` or ``default``)."""
    p.add_argument("--vary", action="append", metavar="KEY=DIST", help=help, **kw)


def _add_workers_option(p: Any, help: str, **kw: Any) -> None:
    """``--workers K`` (local processes) on ``p``, a parser or a group of one."""
    p.add_argument("--workers", type=COUNT.argtype(), metavar="K", help=help, **kw)


def _add_summary_options(p: argparse.ArgumentParser, quiet_help: str) -> None:
    """``--quiet`` and ``--json`` (the summary as one JSON object) of sweep and tune."""
    p.add_argument("--quiet", action="store_true", help=quiet_help)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def _add_scenario_options(p: argparse.ArgumentParser) -> None:
    _add_scenario_argument(p)
    p.add_argument("--out", help="output folder (default results/<scenario>)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_override_options(p, "override a scenario value, e.g. controllers.hsmnn.k_v=5")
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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mmctrl",
        description="Model-based control of wheeled mobile manipulators.",
        epilog=EXIT_CODES,
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"mmctrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "inspect", help="load a robot and print its reduced model", epilog=EXIT_CODES
    )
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
    p.add_argument(
        "--max-joints",
        type=int,
        metavar="N",
        help="accept a URDF with up to N joints (default 256; memory grows with N^3)",
    )
    p.add_argument(
        "--max-depth",
        type=int,
        metavar="N",
        help="accept a kinematic tree up to N joints deep (default 256, at most 1000)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_inspect)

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
    p.set_defaults(func=_run)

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
    p.add_argument(
        "--no-studies", action="store_true", help="skip the scenario's [[report.study]] runs"
    )
    p.add_argument(
        "--gains",
        metavar="BEST.toml",
        help="also run the controllers with these gains ([controllers.NAME] tables, e.g. "
        "mmctrl tune's best.toml) and judge the claims under default and tuned gains",
    )
    p.set_defaults(func=_compare)

    p = sub.add_parser("list", help="list built-in scenarios, controllers and robots")
    p.set_defaults(func=_list)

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
    _add_package_dir_option(p)
    p.add_argument(
        "--max-log-mb",
        type=POSITIVE.argtype(),
        default=MAX_LOG_BYTES / 2**20,
        metavar="MB",
        help=f"refuse a log that unpacks to more than this (default {MAX_LOG_BYTES >> 20})",
    )
    p.set_defaults(func=_replay)

    _add_sweep_parser(sub)
    _add_tune_parser(sub)
    return parser


def _add_sweep_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``mmctrl sweep`` to the subparsers (:mod:`mmctrl.sweep` runs it)."""
    p = _add_study_parser(
        sub,
        "sweep",
        help="Monte Carlo sweep: random variants of a scenario, every controller on each",
        description=(
            "Run SAMPLES random variants of a scenario (values drawn for each --vary KEY) "
            "with every controller, on local worker processes or a Dask cluster; write a "
            "tidy table (runs.csv), summary.json, report.md and figures to --out. Running "
            "the same command again resumes an interrupted sweep."
        ),
    )
    _add_size_option(  # maximum: the sweep's budget
        p,
        "--samples",
        "number of samples, at most 1000000 (a larger N on an existing --out extends that sweep)",
    )
    _add_vary_option(
        p,
        "a scenario value and its distribution: uniform(a,b), normal(mu,sigma) or "
        "choice(a,b,...), e.g. controllers.hsmnn.k_v=uniform(2,20) (repeatable)",
        required=True,
    )
    p.add_argument("--controllers", metavar="A,B,...", help="controllers (default: all)")
    engine = p.add_mutually_exclusive_group()
    _add_workers_option(engine, "local worker processes (default: all cores)")
    engine.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask distributed scheduler"
    )
    p.add_argument("--seed", type=SEED.argtype(), default=0, help="seed of the samples (default 0)")
    _add_override_options(p, "fix a scenario value for every sample, e.g. dt=0.002")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--overwrite", action="store_true", help="discard a different sweep found in --out"
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--parquet", action="store_true", help="also write runs.parquet (needs pyarrow)")
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="on a resume, run again the rows with status error (a worker that died, ...)",
    )
    _add_summary_options(
        p,
        "no progress bar and no summary: one line at the end, only if some runs were "
        "refused or failed",
    )
    p.set_defaults(func=_sweep)
    return p


def _vary_args(items: Sequence[str]) -> dict[str, Any]:
    """The ``--vary KEY=DIST`` arguments of sweep and tune, each key once."""
    from .sweep import parse_vary

    vary: dict[str, Any] = {}
    for item in items:
        key, dist = parse_vary(item)
        if key in vary:
            raise MmctrlError(f"--vary {key}: given twice")
        vary[key] = dist
    return vary


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import run_sweep
    from .sweep.report import problem_line, summary_lines

    scenario = _scenario(args)
    vary = _vary_args(args.vary)
    result = run_sweep(
        scenario,
        vary,
        args.samples,
        _split_names(args.controllers),
        workers=args.workers,
        scheduler=args.scheduler,
        out=args.out,
        seed=args.seed,
        progress=not args.quiet,
        overwrite=args.overwrite,
        figures=not args.no_figures,
        parquet=args.parquet,
        retry_errors=args.retry_errors,
    )
    summary = result.summary
    problems = problem_line(summary)
    code = EXIT_REFUSED if problems else 0
    report = result.files["report.html"]
    if args.json:
        print(json.dumps(summary))
    elif not args.quiet:
        for line in summary_lines(summary):  # the last one names the refused runs, if any
            print(line)
        resumed = f" ({result.resumed} resumed)" if result.resumed else ""
        figures = sum(name.endswith(".png") for name in result.files)
        parquet = ", runs.parquet" if "runs.parquet" in result.files else ""
        print(
            f"wrote {len(result.rows)} rows{resumed} to {result.table_path}, with summary.json"
            f"{parquet}, report.md, report.html and {figures} figures"
        )
        print(f"report: {report}")
    if problems:  # one line, even with --quiet
        print(f"mmctrl sweep: exit code {code}: {problems}; report: {report}", file=sys.stderr)
    return code


def _add_tune_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``mmctrl tune`` to the subparsers (:mod:`mmctrl.tune` runs it)."""
    p = _add_study_parser(
        sub,
        "tune",
        help="tune controllers' gains with Optuna on training samples of a scenario",
        description=(
            "Search each controller's tunable gains (docs/tuning.md) with a seeded TPE sampler "
            "to minimise --objective, averaged over --train samples of the scenario drawn "
            "with --vary (the same samples for every controller). The study is stored in "
            "--out (study.db), so the same command again resumes a killed tuning, and a "
            "larger --trials extends it. Writes best.toml (the best gains, for a scenario "
            "or --set), summary.json, report.md and report.html. Trials run on local worker "
            "processes (--workers) or on a Dask cluster (--scheduler)."
        ),
        optional=True,
    )
    p.add_argument(
        "--study",
        choices=["paper-fair"],
        help="run a built-in study instead of SCENARIO: paper-fair tunes Case A's and Case "
        "B's controllers with the same budget (--trials, default 50; --train 8; --test 32) "
        "and compares them on held-out samples (docs/tuning.md)",
    )
    p.add_argument("--controllers", metavar="A,B,...", help="controllers to tune")
    _add_size_option(
        p,
        "--trials",
        "completed trials per controller (a larger N on an existing --out extends it)",
        required=False,
    )
    p.add_argument(
        "--objective",
        metavar="EXPR",
        help="to minimise: metrics (sse_position, sse_velocity, effort, final_position_error, "
        "sse_velocity_ref, sse_position_base, sse_total), numbers, + - * / and parentheses, "
        "e.g. 'sse_position + 0.001 * effort'; a run that diverged or failed counts 1e9 "
        "(default: sse_position + sse_velocity, the paper-fair study's)",
    )
    _add_vary_option(
        p, "randomise the training samples as mmctrl sweep --vary does (repeatable)", default=[]
    )
    p.add_argument(
        "--train",
        type=COUNT.argtype(),
        metavar="K",
        help="training samples drawn with --vary (default 1; without --vary the scenario "
        "itself is the one sample)",
    )
    p.add_argument(
        "--seed", type=SEED.argtype(), default=0, help="seed of samples and sampler (default 0)"
    )
    p.add_argument(
        "--test",
        type=SEED.argtype(),
        metavar="M",
        help="then run the tuned and the shipped gains on M fresh samples of --vary (drawn "
        "with --seed + 1) and compare them pair by pair (default 0: none)",
    )
    _add_override_options(p, "fix a scenario value, e.g. dt=0.002")
    _add_workers_option(
        p,
        "trials evaluated at a time, on K local processes (default 1: in this process; "
        "the best gains are reproducible for the same --seed and --workers; with "
        "--scheduler: trials at a time on the cluster, each trial's --train runs in parallel)",
        default=1,
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run the training and held-out runs on this Dask distributed scheduler (the "
        "cluster of mmctrl sweep --scheduler); a run whose worker dies is submitted once "
        "more, then scored as a failed run",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (the study too)")
    p.add_argument("--no-figures", action="store_true", help="skip the tuning-curve figure")
    _add_summary_options(p, "no progress lines")
    p.set_defaults(func=_tune)
    return p


def _fair(args: argparse.Namespace) -> int:
    """``mmctrl tune --study paper-fair``: the built-in fair study (:mod:`mmctrl.fair`)."""
    from .fair import PLANTS, run_fair_study

    given = [f for f in ("scenario", "controllers", "objective", "vary", "set") if getattr(args, f)]
    if given:
        raise MmctrlError(
            f"--study {args.study}: takes no {given[0]} (the study defines its scenarios, "
            "controllers, objective and randomisation)"
        )

    def progress(name: str, trial: int, best: float) -> None:
        if not (args.quiet or args.json):
            print(f"{name}: trial {trial} done, best objective {best:.6g}", file=sys.stderr)

    summary = run_fair_study(
        args.out,
        trials=args.trials or 50,
        train=args.train or 8,
        test=32 if args.test is None else args.test,
        duration=args.duration,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        plants=PLANTS if args.plant is None else (args.plant,),
        progress=progress,
        figures=not args.no_figures,
    )
    if args.json:
        print(json.dumps(summary))
    elif not args.quiet:
        for plant, cases in summary["plants"].items():
            for case, c in cases.items():
                for t in c["tuned_vs_default"].values():
                    print(f"{plant}/{case}: {t['comparison']['verdict']}")
        print(f"report: {Path(args.out) / 'report.html'}")
    return 0


def _tune(args: argparse.Namespace) -> int:
    from .tune import TuneError, parse_objective, run_tune

    if args.scheduler is not None and not _SCHEDULER.match(args.scheduler):
        raise MmctrlError(f"--scheduler {args.scheduler!r}: expected tcp://HOST:PORT")
    if args.study is not None:
        return _fair(args)
    if args.objective is None:  # the fair study's objective (the metric sse_total)
        from .fair import OBJECTIVE

        args.objective = OBJECTIVE
    for flag in ("scenario", "controllers", "trials"):
        if getattr(args, flag) is None:
            what = "SCENARIO" if flag == "scenario" else f"--{flag}"
            raise TuneError(f"tune: {what} is required (or --study paper-fair)")
    objective = parse_objective(args.objective)
    names = _split_names(args.controllers) or []
    from .controllers import CONTROLLERS

    for name in names:
        if name not in CONTROLLERS:
            raise TuneError(
                f"--controllers: unknown controller {name!r}; known: {', '.join(CONTROLLERS)}"
            )
    scenario = _scenario(args)
    vary = _vary_args(args.vary)

    def progress(name: str, trial: int, best: float) -> None:
        if not (args.quiet or args.json):
            print(f"{name}: trial {trial} done, best objective {best:.6g}", file=sys.stderr)

    result = run_tune(
        scenario,
        names,
        args.trials,
        objective,
        out=args.out,
        vary=vary,
        train=args.train or 1,
        seed=args.seed,
        workers=args.workers,
        progress=progress,
        figures=not args.no_figures,
        test=args.test or 0,
        scheduler=args.scheduler,
    )
    summary = result.summary
    if args.json:
        print(json.dumps(summary))
    elif not args.quiet:
        for name, c in summary["controllers"].items():
            gains = ", ".join(f"{k} = {v:.6g}" for k, v in c["best_params"].items())
            print(
                f"{name}: best {c['best_objective']:.6g} (default gains "
                f"{c['default_objective']:.6g}) after {c['trials']} trials: {gains}"
            )
        for c in summary.get("heldout", {}).get("controllers", {}).values():
            print(f"held out: {c['comparison']['verdict']}")
        print(f"best gains: {result.files['best.toml']}; report: {result.files['report.html']}")
    return 0


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """mmctrl's own warnings as one line on stderr; others as Python prints them."""
    from .errors import RobotWarning
    from .resources import AssetWarning

    if issubclass(category, (RobotWarning, AssetWarning)):
        print(f"mmctrl: warning: {message}", file=sys.stderr)
    else:
        _PYTHON_SHOWWARNING(message, category, filename, lineno, file, line)


_PYTHON_SHOWWARNING = warnings.showwarning


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; 0 on success, 2 on bad input, 1 on a bug (one line on stderr).

    ``argv``: the arguments after ``mmctrl`` (default ``sys.argv[1:]``). Exit codes: see
    the module docstring.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    held: list[warnings.WarningMessage] = []
    with warnings.catch_warnings():

        def hold(message: Any, category: Any, *rest: Any, **kw: Any) -> None:
            # numerical RuntimeWarnings (overflow, invalid value) wait for the outcome:
            # an error replaces them, a success shows them at the end
            if issubclass(category, RuntimeWarning):
                held.append(warnings.WarningMessage(message, category, *rest, **kw))
            else:
                _show_warning(message, category, *rest, **kw)

        warnings.showwarning = hold
        try:
            if args.command in ("sweep", "tune"):
                _preflight_sweep(args)
            code = int(args.func(args))
        except MmctrlError as exc:
            print(f"mmctrl: error: {one_line(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("mmctrl: interrupted", file=sys.stderr)
            return 130
        except Exception as exc:  # a bug: one line, not a traceback (MMCTRL_DEBUG=1: both)
            if os.environ.get("MMCTRL_DEBUG"):
                raise
            what = f"{type(exc).__name__}: {one_line(exc)}"
            print(f"mmctrl: internal error: {what} (please report)", file=sys.stderr)
            return 1
    for w in dict.fromkeys((str(w.message), w.category) for w in held):
        print(f"mmctrl: warning: {w[1].__name__}: {w[0]}", file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
