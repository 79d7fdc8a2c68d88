from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .._ranges import COUNT, SEED
from ..errors import MmctrlError, shown
from ..outputs import json_text
from . import common as opts
from .common import SCHEDULER, scenario_from_args, split_names, vary_args

__all__ = ["add_tune_parser", "tune_command"]


def add_tune_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``mmctrl tune`` to the subparsers (:mod:`mmctrl.studies.tune` runs it).

    ``sub``: the subparsers."""
    p = opts.add_study_parser(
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
    opts.add_size_option(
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
        "e.g. 'sse_position + 0.001 * effort'; a trial with a run that diverged, tipped or "
        "failed ranks after every trial whose runs all finished (default: sse_position + "
        "sse_velocity, the paper-fair study's)",
    )
    opts.add_vary_option(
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
    opts.add_override_options(p, "fix a scenario value, e.g. dt=0.002")
    opts.add_workers_option(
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
    opts.add_force_option(p)
    p.add_argument("--no-figures", action="store_true", help="skip the tuning-curve figure")
    opts.add_summary_options(p, "no progress lines")
    p.set_defaults(func=tune_command)
    return p


def _fair(args: argparse.Namespace) -> int:
    """``mmctrl tune --study paper-fair``: the built-in fair study (:mod:`mmctrl.studies.fair`)."""
    from ..studies.fair import PLANTS, run_fair_study

    given = [f for f in ("scenario", "controllers", "objective", "vary", "set") if getattr(args, f)]
    if given:
        raise MmctrlError(
            f"--study {args.study}: takes no {given[0]} (the study defines its scenarios, "
            "controllers, objective and randomisation)"
        )

    def progress(name: str, trial: int, best: str) -> None:
        if not (args.quiet or args.json):
            print(f"{name}: trial {trial} done, best objective {best}", file=sys.stderr)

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
        force=args.force,
    )
    if args.json:
        print(json_text(summary, indent=None), end="")
    elif not args.quiet:
        for plant, cases in summary["plants"].items():
            for case, c in cases.items():
                for t in c["tuned_vs_default"].values():
                    print(f"{plant}/{case}: {t['comparison']['verdict']}")
        print(f"report: {Path(args.out) / 'report.html'}")
    return 0


def tune_command(args: argparse.Namespace) -> int:
    """``mmctrl tune``: tune controllers' gains (:func:`mmctrl.studies.tune.run_tune`), or ``--study
    paper-fair``.

    ``args``: the parsed command line."""
    from ..studies.tune import TuneError, objective_text, parse_objective, run_tune

    if args.scheduler is not None and not SCHEDULER.match(args.scheduler):
        raise MmctrlError(f"--scheduler {shown(args.scheduler)}: expected tcp://HOST:PORT")
    if args.study is not None:
        return _fair(args)
    if args.objective is None:  # the fair study's objective (the metric sse_total)
        from ..studies.fair import OBJECTIVE

        args.objective = OBJECTIVE
    for flag in ("scenario", "controllers", "trials"):
        if getattr(args, flag) is None:
            what = "SCENARIO" if flag == "scenario" else f"--{flag}"
            raise TuneError(f"tune: {what} is required (or --study paper-fair)")
    objective = parse_objective(args.objective)
    names = split_names(args.controllers) or []
    from ..controllers import CONTROLLERS

    for name in names:
        if name not in CONTROLLERS:
            raise TuneError(
                f"--controllers: unknown controller {name!r}; known: {', '.join(CONTROLLERS)}"
            )
    scenario = scenario_from_args(args)
    vary = vary_args(args.vary)

    def progress(name: str, trial: int, best: str) -> None:
        if not (args.quiet or args.json):
            print(f"{name}: trial {trial} done, best objective {best}", file=sys.stderr)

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
        force=args.force,
    )
    summary = result.summary
    if args.json:
        print(json_text(summary, indent=None), end="")
    elif not args.quiet:
        for name, c in summary["controllers"].items():
            gains = ", ".join(f"{k} = {v:.6g}" for k, v in c["best_params"].items())
            runs = summary["train"]
            best = objective_text(c["best_objective"], c["best_failed_runs"], runs)
            default = objective_text(c["default_objective"], c["default_failed_runs"], runs)
            print(
                f"{name}: best {best} (default gains {default}) after {c['trials']} "
                f"trials: {gains or 'the shipped gains kept'}"
            )
        for c in summary.get("heldout", {}).get("controllers", {}).values():
            print(f"held out: {c['comparison']['verdict']}")
        print(f"best gains: {result.files['best.toml']}; report: {result.files['report.html']}")
    return 0
