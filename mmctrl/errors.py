"""The exceptions of mmctrl.

Every error the library raises on bad input derives from :class:`MmctrlError`
and also from the matching built-in (``ValueError``, ``RuntimeError``), so
``except ValueError`` keeps working. Messages are one line and name the problem:
the file, the joint, the parameter and its allowed range.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

#: the most characters of a value an error message echoes (:func:`shown`)
ECHO_CHARS = 200
#: the most characters of a whole error message (:func:`clip`, the command line's backstop)
MESSAGE_CHARS = 2000


__all__ = [
    "ECHO_CHARS",
    "MESSAGE_CHARS",
    "DimensionError",
    "MmctrlError",
    "OutputError",
    "ParameterError",
    "RobotDescriptionError",
    "RobotWarning",
    "ScenarioError",
    "SimulationDiverged",
    "SimulationTipped",
    "clip",
    "did_you_mean",
    "shown",
]


class MmctrlError(Exception):
    """Base class of every error mmctrl raises on purpose."""


class RobotDescriptionError(MmctrlError, ValueError):
    """A robot description (URDF file, wheel or arm names, locked joints) is unusable."""


class ParameterError(MmctrlError, ValueError):
    """A controller or simulation parameter is out of its allowed range."""


class DimensionError(MmctrlError, ValueError):
    """Arrays or parameters do not fit the robot's reduced dimension."""


class ScenarioError(MmctrlError, ValueError):
    """A scenario file or table is malformed (unknown key, wrong type, missing value)."""


class SimulationDiverged(MmctrlError, RuntimeError):
    """The simulated state became non-finite or left its sane bounds.

    ``log`` holds the simulation log up to and including the last finite step,
    so a diverged run can still be inspected, plotted and scored.
    """

    def __init__(self, message: str, log: Any = None) -> None:
        super().__init__(message)
        self.log = log


class SimulationTipped(SimulationDiverged):
    """The base tipped over on a contact plant (roll or pitch beyond the tip angle, or the
    chassis on the ground): the run ends with status ``tipped``, its ``log`` kept as for a
    diverged run."""


class OutputError(MmctrlError, RuntimeError):
    """An output file or folder cannot be written safely (in use, or not mmctrl's to replace)."""


class ScenarioWarning(UserWarning):
    """A scenario loaded, but with a value the user should know about (one line), e.g. an
    event's friction or disturbance beyond a joint's effort limit.

    The command line prints it as ``mmctrl: warning: ...`` on stderr.
    """


class RobotWarning(UserWarning):
    """A robot loaded, but with a choice the user should know about (one line).

    The command line prints it as ``mmctrl: warning: ...`` on stderr.
    """


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the close matches of ``name`` among ``choices``, or ``""``."""
    close = difflib.get_close_matches(name, list(choices), n=3, cutoff=0.6)
    if not close:
        return ""
    quoted = [repr(c) for c in close]
    listed = quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
    return f"; did you mean {listed}?"


def clip(text: str, limit: int = ECHO_CHARS) -> str:
    """``text`` cut to at most ``limit`` characters: its head, ``" ... "`` and its tail, so a
    message built around a huge value keeps both what it is about and the allowed range.

    ``text``: any text; ``limit``: the most characters kept (at least 20).
    """
    limit = max(20, int(limit))
    if len(text) <= limit:
        return text
    tail = limit // 4
    return f"{text[: limit - tail - 5]} ... {text[len(text) - tail :]}"


def shown(value: Any, limit: int = ECHO_CHARS) -> str:
    """``repr(value)`` as an error message echoes it: at most ``limit`` characters
    (:func:`clip`), so a 4 MB array or string gives a short line; a value too deep or too
    long to print at all (5,000 nested lists, an integer of more than 4,300 digits) is
    named by its type.

    ``value``: the value echoed; ``limit``: the most characters shown.
    """
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        return f"<a {type(value).__name__} too large to show>"
    return clip(text, limit)
