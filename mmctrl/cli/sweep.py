from __future__ import annotations

import argparse
import sys
from typing import Any

from .._ranges import SEED
from ..outputs import json_text
from .common import (
    EXIT_REFUSED,
    add_force_option,
    add_override_options,
    add_size_option,
    add_study_parser,
    add_summary_options,
    add_vary_option,
    add_workers_option,
    scenario_from_args,
    split_names,
    vary_args,
)

__all__ = ["add_sweep_parser", "sweep_command"]


def add_sweep_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``mmctrl sweep`` to the subparsers (:mod:`mmctrl.studies.sweep` runs it). ``sub``: the
    subparsers."""
    p = add_study_parser(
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
    add_size_option(  # maximum: the sweep's budget
        p,
        "--samples",
        "number of samples, at most 1000000 (a larger N on an existing --out extends that sweep)",
    )
    add_vary_option(
        p,
        "a scenario value and its distribution: uniform(a,b), normal(mu,sigma) or "
        "choice(a,b,...), e.g. controllers.hsmnn.k_v=uniform(2,20) (repeatable)",
        required=True,
    )
    p.add_argument("--controllers", metavar="A,B,...", help="controllers (default: all)")
    engine = p.add_mutually_exclusive_group()
    add_workers_option(engine, "local worker processes (default: all cores)")
    engine.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask distributed scheduler"
    )
    p.add_argument("--seed", type=SEED.argtype(), default=0, help="seed of the samples (default 0)")
    add_override_options(p, "fix a scenario value for every sample, e.g. dt=0.002")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--overwrite", action="store_true", help="discard a different sweep found in --out"
    )
    add_force_option(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--parquet", action="store_true", help="also write runs.parquet (needs pyarrow)")
    p.add_argument(
        "--retry-errors",
        action="store_true",
        help="on a resume, run again the rows with status error (a worker that died, ...)",
    )
    add_summary_options(
        p,
        "no progress bar and no summary: one line at the end, only if some runs were "
        "refused or failed",
    )
    p.set_defaults(func=sweep_command)
    return p


def sweep_command(args: argparse.Namespace) -> int:
    """``mmctrl sweep``: a Monte Carlo sweep (:func:`mmctrl.studies.sweep.run_sweep`).

    ``args``: the parsed command line.
    """
    from ..studies.sweep import run_sweep
    from ..studies.sweep.report import problem_line, summary_lines

    scenario = scenario_from_args(args)
    vary = vary_args(args.vary)
    result = run_sweep(
        scenario,
        vary,
        args.samples,
        split_names(args.controllers),
        workers=args.workers,
        scheduler=args.scheduler,
        out=args.out,
        seed=args.seed,
        progress=not args.quiet,
        overwrite=args.overwrite,
        figures=not args.no_figures,
        parquet=args.parquet,
        retry_errors=args.retry_errors,
        force=args.force,
    )
    summary = result.summary
    problems = problem_line(summary)
    code = EXIT_REFUSED if problems else 0
    report = result.files["report.html"]
    if args.json:
        print(json_text(summary, indent=None), end="")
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
