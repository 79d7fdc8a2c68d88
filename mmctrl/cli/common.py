from __future__ import annotations

import argparse
import contextlib
import os
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from .._ranges import ANY, COUNT, DURATION, LENGTH
from ..controllers import controller_name
from ..errors import MmctrlError, shown
from ..studies.scenario import PLANT_ENGINES

__all__ = [
    "EXIT_CODES",
    "EXIT_DIVERGED",
    "EXIT_INTERRUPTED",
    "EXIT_REFUSED",
    "Parser",
    "SCHEDULER",
    "add_force_option",
    "add_override_options",
    "add_package_dir_option",
    "add_robot_options",
    "add_scenario_argument",
    "add_size_option",
    "add_study_parser",
    "add_summary_options",
    "add_support_option",
    "add_vary_option",
    "add_workers_option",
    "parse_arms",
    "parse_assignments",
    "parse_wheels",
    "preflight_sweep",
    "run_inputs",
    "scenario_from_args",
    "split_names",
    "support_point",
    "vary_args",
    "writable_target",
]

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


class Parser(argparse.ArgumentParser):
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


def parse_assignments(items: Sequence[str], what: str) -> dict[str, float]:
    """``NAME=VALUE`` arguments (``--lock``, ``--joint``) as name -> finite number.

    ``items``: the ``NAME=VALUE`` arguments; ``what``: the option, for errors (``--lock``).
    """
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


def parse_arms(items: Sequence[str]) -> dict[str, list[str]] | None:
    """The arms of ``--arm`` (``None`` without any).

    ``items``: the ``--arm NAME=J1,J2,...`` arguments.
    """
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


def parse_wheels(text: str | None) -> tuple[str, str] | None:
    """``--wheels RIGHT,LEFT``: the two driving-wheel joint names.

    ``text``: the argument (``None`` without the option).
    """
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise MmctrlError(f"--wheels {text!r}: expected RIGHT,LEFT (two joint names)")
    return parts[0], parts[1]


def add_package_dir_option(p: argparse.ArgumentParser) -> None:
    """``--package-dir DIR`` (repeatable): folders of ``package://`` meshes.

    ``p``: the parser.
    """
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help="a folder of package:// meshes, trusted for the robot's files (repeatable; "
        "ROS_PACKAGE_PATH is searched too)",
    )


def add_robot_options(p: argparse.ArgumentParser) -> None:
    """The options that pick and override a robot (``inspect``): ``--package-dir``, ``--wheels``,
    ``--lock``, ``--no-auto-lock-casters``, ``--arm``, ``--radius``, ``--half-track``.

    ``p``: the parser."""
    add_package_dir_option(p)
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


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The scenario of the command line with ``--package-dir``, ``--set``, ``--duration`` and
    ``--plant`` applied.

    ``args``: the parsed command line."""
    from ..studies.scenario import apply_overrides, load_scenario

    scenario = load_scenario(args.scenario).with_package_dirs(args.package_dir)
    scenario = apply_overrides(scenario, args.set, args.duration)
    if getattr(args, "plant", None) is not None:  # the override plant.engine=...
        scenario = scenario.with_value("plant.engine", args.plant, origin=f"--plant {args.plant}")
    if getattr(args, "support", None):  # the override robot.supports=...
        points = [list(point) for point in args.support]
        text = " ".join("--support " + ",".join(f"{v:g}" for v in p) for p in args.support)
        scenario = scenario.with_value("robot.supports", points, origin=text)
    return scenario


def writable_target(path: Path, what: str, *, folder: bool) -> None:
    """Refuse, before anything runs, an output ``path`` that cannot be written.

    ``folder``: ``path`` is a folder to create or reuse (``--out``), else a file to write
    (``--replay``, ``-o``). The nearest existing ancestor must be a writable folder
    (probed with a temporary entry, removed at once).

    ``what``: the option, for errors (``--out``).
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
SCHEDULER = re.compile(r"^(?:[a-z]+://)?(?:\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+):\d{1,5}$")


def preflight_sweep(args: argparse.Namespace) -> None:
    """The checks of sweep before it plans anything: its folder and scheduler address. ``args``:
    the parsed command line."""
    writable_target(Path(args.out), "--out", folder=True)
    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None:
        if not SCHEDULER.match(scheduler):
            raise MmctrlError(f"--scheduler {shown(scheduler)}: expected tcp://HOST:PORT")
        from ..studies.sweep.engines import check_scheduler

        check_scheduler(scheduler)  # bounded: before the study or the sweep's folder


def split_names(text: str | None, what: str = "--controllers") -> list[str] | None:
    """The names of a comma-separated option (``what``: the option, for the message). ``text``: the
    argument (``None`` without the option)."""
    if text is None:
        return None
    names = [controller_name(n.strip()) for n in text.split(",") if n.strip()]
    if not names:
        raise MmctrlError(f"{what}: expected a comma-separated list of names")
    return names


def run_inputs(scenario: Any, *more: Any) -> list[Path]:
    """The files a run reads (never overwritten without --force): the scenario, its robot
    and ``more`` (``--gains``). ``scenario``: the loaded scenario."""
    from ..outputs import input_files

    paths = [scenario.source, *(m for m in more if m is not None)]
    with contextlib.suppress(MmctrlError, KeyError, TypeError, ValueError):
        paths.append(str(scenario.robot_spec()["source"]))
    return input_files(*paths)


def add_override_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--duration`` and ``--set`` (both read by :func:`scenario_from_args`, the one place they
    are parsed: :func:`mmctrl.studies.scenario.apply_overrides`). ``p``: the parser; ``what``: the
    help of ``--set``."""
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
    add_support_option(p)


def add_scenario_argument(p: argparse.ArgumentParser, optional: bool = False) -> None:
    """The positional ``scenario`` (``optional``: may be left out, for ``tune --study``) and
    ``--package-dir`` (read by :func:`scenario_from_args`). ``p``: the parser."""
    p.add_argument(
        "scenario",
        nargs="?" if optional else None,
        help="scenario TOML file or built-in name (case-a, case-b, ...)",
    )
    add_package_dir_option(p)


def add_study_parser(
    sub: Any, name: str, help: str, description: str, optional: bool = False
) -> argparse.ArgumentParser:
    """Add ``mmctrl NAME`` (sweep, tune: many runs of a scenario) with its scenario argument
    (``optional``: a built-in study may stand in for it). ``sub``: the subparsers; ``name``,
    ``help``, ``description``: the command's."""
    p: argparse.ArgumentParser = sub.add_parser(
        name, epilog=EXIT_CODES, help=help, description=description
    )
    add_scenario_argument(p, optional)
    return p


def add_size_option(
    p: argparse.ArgumentParser, flag: str, help: str, required: bool = True
) -> None:
    """The count ``flag N`` of sweep and tune (``--samples``, ``--trials``; ``required``
    unless a built-in study gives it): a larger N on an existing ``--out`` extends that
    study. ``p``: the parser; ``help``: the option's help."""
    p.add_argument(flag, type=COUNT.argtype(), required=required, metavar="N", help=help)


def add_vary_option(p: argparse.ArgumentParser, help: str, **kw: Any) -> None:
    """``--vary KEY=DIST`` (repeatable; :func:`vary_args` reads it); ``kw``: more of
    ``add_argument`` (``required`` or ``default``). ``p``: the parser; ``help``: the option's
    help."""
    p.add_argument("--vary", action="append", metavar="KEY=DIST", help=help, **kw)


def add_workers_option(p: Any, help: str, **kw: Any) -> None:
    """``--workers K`` (local processes) on ``p``, a parser or a group of one. ``help``: the
    option's help; ``kw``: more of ``add_argument`` (``default``)."""
    p.add_argument("--workers", type=COUNT.argtype(), metavar="K", help=help, **kw)


def add_summary_options(p: argparse.ArgumentParser, quiet_help: str) -> None:
    """``--quiet`` and ``--json`` (the summary as one JSON object) of sweep and tune. ``p``: the
    parser; ``quiet_help``: the help of ``--quiet``."""
    p.add_argument("--quiet", action="store_true", help=quiet_help)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def vary_args(items: Sequence[str]) -> dict[str, Any]:
    """The ``--vary KEY=DIST`` arguments of sweep and tune, each key once. ``items``: the
    arguments."""
    from ..studies.sweep import parse_vary

    vary: dict[str, Any] = {}
    for item in items:
        key, dist = parse_vary(item)
        if key in vary:
            raise MmctrlError(f"--vary {key}: given twice")
        vary[key] = dist
    return vary


def add_force_option(p: argparse.ArgumentParser) -> None:
    """``--force`` of sweep and tune: as run's (docs/trust.md). ``p``: the parser."""
    p.add_argument(
        "--force",
        action="store_true",
        help="overwrite files in --out that mmctrl did not write (links and special files "
        "are refused regardless)",
    )


def add_support_option(p: argparse.ArgumentParser) -> None:
    """``--support X,Y`` (repeatable), the base's support points on the MuJoCo plant.

    ``p``: the parser."""
    p.add_argument(
        "--support",
        action="append",
        default=[],
        type=support_point,
        metavar="X,Y[,K]",
        help="a support point of the base on the MuJoCo plant [m, P0's frame], for a URDF "
        "that models none, and its contact stiffness K relative to the default contact's 1 "
        "(repeatable; the same as [robot] supports, which it replaces)",
    )


def support_point(text: str) -> tuple[float, ...]:
    """``--support X,Y[,K]``: two numbers within the range of ``[robot] supports`` and
    optionally the support's stiffness (:data:`mmctrl._ranges.CONTACT_STIFFNESS`).

    ``text``: the argument."""
    from ..studies.scenario import NUMERIC_KEYS

    rng = NUMERIC_KEYS["robot.supports.*"][0]
    parts = text.split(",")
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(
            f"must be X,Y (two numbers in m) or X,Y,K (K its stiffness), got {text!r}"
        )
    ranges = [rng, rng, NUMERIC_KEYS["robot.contact_stiffness.*"][0]]
    return tuple(float(r.argtype()(part.strip())) for r, part in zip(ranges, parts))
