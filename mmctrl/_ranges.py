"""Allowed ranges of numbers: one check for every numeric input (scenario keys,
controller parameters, command-line numbers).

A :class:`Range` says what a number may be (a finite real or an integer, its bounds)
and produces the one-line problem text naming the value and the allowed range. Types
are strict: a boolean is not a number, text is not a number, and an integer-valued
key refuses ``2.5`` (and, unless ``integer_floats``, ``2.0`` too).

Bounds here are validity bounds (finite, positive, representable). How *large* a run
may get (duration, rates, substeps, network sizes against memory) is a budget, checked
separately; the ranges below leave ``high`` open where a budget applies.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .errors import MESSAGE_CHARS, clip, shown

__all__ = ["INVALID", "MAX_INT", "MAX_MAGNITUDE", "Range", "one_line"]

#: the largest magnitude of a physical value or gain (|x| <= 1e9): far beyond any robot,
#: small enough that products of a few of them stay finite in double precision
MAX_MAGNITUDE = 1e9
#: the largest integer (a 64-bit signed integer, what TOML holds)
MAX_INT = 2**63 - 1


def _g(x: float) -> str:
    return f"{x:g}"


@dataclasses.dataclass(frozen=True)
class Range:
    """A finite number (or integer) in ``[low, high]``; ``open_low`` excludes ``low``.

    ``None`` for a bound means no bound beyond being finite (or a 64-bit integer).
    """

    low: float | None = -MAX_MAGNITUDE
    high: float | None = MAX_MAGNITUDE
    open_low: bool = False
    integer: bool = False
    integer_floats: bool = False  # an integer accepts 3.0 (a controller parameter does)

    def describe(self) -> str:
        """``"a finite number > 0 and <= 1e+09"``, ``"an integer >= 1 ..."``, ..."""
        what = "an integer" if self.integer else "a finite number"
        low = self.low
        high = self.high
        if self.integer:
            low = -MAX_INT - 1 if low is None else low
            high = MAX_INT if high is None else high
            if high == MAX_INT:
                return f"{what} >= {int(low)} (at most 2^63 - 1)"
            return f"{what} in [{int(low)}, {int(high)}]"
        if low is None and high is None:
            return what
        if high is None:
            assert low is not None
            return f"{what} {'>' if self.open_low else '>='} {_g(low)}"
        if low is None:
            return f"{what} <= {_g(high)}"
        if low == -high:
            return f"{what} in [{_g(low)}, {_g(high)}]"
        return f"{what} {'>' if self.open_low else '>='} {_g(low)} and <= {_g(high)}"

    def problem(self, value: Any) -> str | None:
        """``None`` if ``value`` is allowed, else ``"must be ..., got ..."``."""
        if self.coerce(value) is INVALID:
            return f"must be {self.describe()}, got {shown(value)}"
        return None

    def check(self, value: Any) -> Any:
        """``value`` as a float (or int); ValueError with :meth:`problem` if not allowed."""
        out = self.coerce(value)
        if out is INVALID:
            raise ValueError(f"must be {self.describe()}, got {shown(value)}")
        return out

    def coerce(self, value: Any) -> Any:
        if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)
        ):
            return INVALID
        if self.integer:
            is_float = isinstance(value, (float, np.floating))
            if is_float and not (self.integer_floats and float(value).is_integer()):
                return INVALID  # is_integer() is False for inf and nan
            x: float | int = int(value)
            if not -MAX_INT - 1 <= x <= MAX_INT:
                return INVALID
        else:
            x = float(value)
            if not math.isfinite(x):
                return INVALID
        if self.low is not None and (x < self.low or (self.open_low and x == self.low)):
            return INVALID
        if self.high is not None and x > self.high:
            return INVALID
        return x

    def argtype(self) -> Callable[[str], Any]:
        """An argparse ``type=``: parses the text and checks the range (one-line error)."""

        def parse(text: str) -> Any:
            try:
                value: Any = int(text) if self.integer else float(text)
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"must be {self.describe()}, got {shown(text)}"
                ) from None
            if self.coerce(value) is INVALID:
                raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {shown(text)}")
            return self.coerce(value)

        parse.__name__ = "number"
        return parse


INVALID: Any = object()

#: common ranges
ANY = Range()
POSITIVE = Range(0.0, open_low=True)
NON_NEGATIVE = Range(0.0)
#: a length of the robot (wheel radius, half track) [m]: its inverse enters Bbar
LENGTH = Range(1e-6, MAX_MAGNITUDE)
#: a ground contact's stiffness on the MuJoCo plant relative to the default contact's (1)
CONTACT_STIFFNESS = Range(0.01, 100.0)
#: the most a contact's stiffness may be of another's (the default 1 counted): the softest
#: contact sinks this many times deeper than the stiffest at the same load
CONTACT_RATIO = 100.0
#: the most control steps a run can count (integers exact in double precision); how many
#: fit in memory is the run's budget
MAX_STEPS = 2**53
#: command-line numbers (their maxima, where memory is at stake, are budgets)
DURATION = Range(0.0, None, open_low=True)  # [s]
FPS = Range(0.0, None, open_low=True)  # [1/s]
COUNT = Range(1, None, integer=True)  # samples, workers
SEED = Range(0, None, integer=True)
PORT = Range(0, 65535, integer=True)  # 0: any free port
SECONDS = Range(0.0, None)  # a wait [s]


def one_line(text: Any) -> str:
    """A message as one line of at most :data:`~mmctrl.errors.MESSAGE_CHARS` characters
    (:func:`~mmctrl.errors.clip`); a native (C++) error keeps its text, not its file/line.

    Pinocchio and coal report ``From file: ... in function: ... at line: ... message:
    ... Hint: ...`` over several lines; what is left is the message.
    """
    kept: list[str] = []
    for raw in str(text).splitlines():
        line = raw.strip()
        low = line.lower()
        cut = low.find("from file:")
        if cut >= 0:
            line = line[:cut].rstrip()
        elif low.startswith(("in function:", "at line:", "hint:")):
            continue
        elif low.startswith("message:"):
            line = line[len("message:") :].strip()
        if not line:
            continue
        if kept and not kept[-1].endswith("(") and not line.startswith(")"):
            kept[-1] += ";"
        kept.append(line)
    return clip(" ".join(kept).replace("( ", "(").replace(" )", ")"), MESSAGE_CHARS)
