"""``mmctrl warmup``: compile every kernel the commands reach, once per install.

The work is :func:`mmctrl.studies.warmup.warmup`; ``make setup`` and ``make demo`` run
this command, so that no later command prints the compile notice.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from .common import EXIT_CODES

__all__ = ["add_warmup_parser", "warmup_command"]


def add_warmup_parser(sub: Any) -> None:
    """Add ``mmctrl warmup`` to the subparsers ``sub``."""
    p = sub.add_parser(
        "warmup",
        help="compile every kernel the commands reach (once per install; quick when cached)",
        epilog=EXIT_CODES,
    )
    p.add_argument("--json", action="store_true", help="print what was done as one JSON object")
    p.set_defaults(func=warmup_command)


def warmup_command(args: argparse.Namespace) -> int:
    """Run the warm-up; one line (or a JSON object) says what it compiled.

    ``args``: the parsed command line (``json``)."""
    from ..studies.warmup import warmup

    if not args.json:
        print("mmctrl warmup: compiling or loading every kernel (about 1 min the first time)")
    done = warmup()
    if args.json:
        print(json.dumps(done.__dict__))
    elif done.path != "compiled":
        print("nothing to compile: the kernels run interpreted (no numba, or MMCTRL_PURE_PYTHON)")
    elif done.compiled:
        print(f"compiled {done.compiled} kernel signatures in {done.seconds:.0f} s (cached)")
    else:
        print(f"every kernel was already compiled ({done.runs} runs in {done.seconds:.1f} s)")
    if done.pruned and not args.json:
        print(f"removed {done.pruned} kernel cache(s) of earlier sources")
    return 0
