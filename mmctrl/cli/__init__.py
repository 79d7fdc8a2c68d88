"""The ``mmctrl`` command line.

This package holds one module per family of subcommands, each with its parser and its
command: :mod:`~mmctrl.cli.inspect` (``inspect``, ``list``), :mod:`~mmctrl.cli.run`
(``run``, ``compare``, ``replay``), :mod:`~mmctrl.cli.sweep`, :mod:`~mmctrl.cli.tune`
(``tune``, ``tune --study``) and :mod:`~mmctrl.cli.warmup`; :mod:`~mmctrl.cli.common`
holds the options and checks they share and the exit codes. Here: the parser
(:func:`build_parser`) and :func:`main`, which turns every error into one line and an exit
code. ``python -m mmctrl`` and ``python -m
mmctrl.cli`` run :func:`main`.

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
import atexit
import errno
import gc
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from .._ranges import one_line
from ..errors import MmctrlError, shown
from .common import (
    EXIT_CODES,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_REFUSED,
    Parser,
    preflight_sweep,
)
from .inspect import add_inspect_parser, add_list_parser
from .run import add_replay_parser, add_run_parsers
from .sweep import add_sweep_parser
from .tune import add_tune_parser
from .warmup import add_warmup_parser

__all__ = ["EXIT_DIVERGED", "EXIT_INTERRUPTED", "EXIT_REFUSED", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="mmctrl",
        description="Model-based control of wheeled mobile manipulators.",
        epilog=EXIT_CODES,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"mmctrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    add_inspect_parser(sub)
    add_run_parsers(sub)
    add_list_parser(sub)
    add_replay_parser(sub)
    add_sweep_parser(sub)
    add_tune_parser(sub)
    add_warmup_parser(sub)
    return parser


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """mmctrl's own warnings as one line on stderr, a library's UserWarning too (MuJoCo's
    compiler warns through Python, naming a source line of ours: the line is left out);
    others as Python prints them."""
    from ..errors import RobotWarning
    from ..model.resources import AssetWarning

    if issubclass(category, (RobotWarning, AssetWarning)):
        print(f"mmctrl: warning: {message}", file=sys.stderr)
    elif issubclass(category, UserWarning):
        print(f"mmctrl: warning: {category.__name__}: {one_line(message)}", file=sys.stderr)
    else:
        _PYTHON_SHOWWARNING(message, category, filename, lineno, file, line)


_PYTHON_SHOWWARNING = warnings.showwarning


def _as_a_program() -> None:
    """The garbage collector of a process that ends with the command (:func:`gc.freeze`).

    The objects made so far (the modules imported: numpy, Pinocchio, mmctrl) live until
    the process ends: they are moved out of the collector's reach now, so its full
    collections during the command do not traverse them again (about 0.05 s of CPU). At
    the interpreter's exit, before its final collections, so is every other object: those
    collections over numba's, Pinocchio's and numpy's objects cost a command about 0.3 s of
    CPU. Files are closed by then (every output is written by :mod:`mmctrl.outputs` and
    closed before its rename), every atexit handler still runs and the standard streams are
    still flushed."""
    gc.freeze()
    atexit.register(gc.freeze)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; 0 on success, 2 on bad input, 1 on a bug (one line on stderr).

    ``argv``: the arguments after ``mmctrl`` (default ``sys.argv[1:]``: the program's own
    command line, which the process ends after, see :func:`_as_a_program`). Exit codes: see
    the module docstring.
    """
    if argv is None:
        _as_a_program()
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
                preflight_sweep(args)
            code = int(args.func(args))
        except MmctrlError as exc:
            print(f"mmctrl: error: {one_line(exc)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("mmctrl: interrupted", file=sys.stderr)
            return 130
        except Exception as exc:  # a bug: one line, not a traceback (MMCTRL_DEBUG=1: both)
            if isinstance(exc, OSError) and exc.errno == errno.ENAMETOOLONG:
                # a path the user gave (a --set robot.urdf of 100 kB) no file system takes
                name = shown("" if exc.filename is None else exc.filename, 80)
                print(f"mmctrl: error: file name too long: {name}", file=sys.stderr)
                return 2
            if os.environ.get("MMCTRL_DEBUG"):
                raise
            what = f"{type(exc).__name__}: {one_line(exc)}"
            print(f"mmctrl: internal error: {what} (please report)", file=sys.stderr)
            return 1
    for w in dict.fromkeys((str(w.message), w.category) for w in held):
        print(f"mmctrl: warning: {w[1].__name__}: {w[0]}", file=sys.stderr)
    return code
