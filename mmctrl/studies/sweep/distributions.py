"""The distribution language of a sweep: ``uniform(a, b)``, ``normal(mu, sigma)``,
``choice(a, b, ...)`` and the ``--vary KEY=DIST`` arguments that name them.

Choice values are TOML literals (``1``, ``2.5``, ``"tsai"``, ``[1, 2]``, ``true``) or bare
words (``tsai``); a distribution prints as text that parses back to itself.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from typing import Any

import numpy as np

from ...errors import ParameterError
from ..scenario import toml_literal as _literal

__all__ = ["Distribution", "is_number", "parse_distribution", "parse_vary"]

_CALL = re.compile(r"^\s*([A-Za-z_]\w*)\s*\((.*)\)\s*$", re.DOTALL)
_KINDS = {"uniform": "uniform(a, b) with a < b", "normal": "normal(mu, sigma) with sigma > 0"}


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A distribution of one scenario value: ``uniform``, ``normal`` or ``choice``.

    ``args`` are ``(a, b)`` for uniform (``a < b``), ``(mu, sigma)`` for normal
    (``sigma > 0``), and the values to choose from (equally likely) for choice.
    """

    kind: str
    args: tuple[Any, ...]

    def __post_init__(self) -> None:
        if self.kind in _KINDS:
            if len(self.args) != 2:
                raise ParameterError(f"{self.kind}: expected {_KINDS[self.kind]}")
            for value in self.args:
                if not is_number(value) or not math.isfinite(float(value)):
                    raise ParameterError(f"{self}: arguments must be finite numbers")
            a, b = (float(v) for v in self.args)
            object.__setattr__(self, "args", (a, b))
            if self.kind == "uniform" and not a < b:
                raise ParameterError(f"{self}: needs a < b, got a = {a:g}, b = {b:g}")
            if self.kind == "normal" and not b > 0:
                raise ParameterError(f"{self}: needs sigma > 0, got sigma = {b:g}")
        elif self.kind == "choice":
            if not self.args:
                raise ParameterError("choice(): needs at least one value")
            object.__setattr__(self, "args", tuple(self.args))
        else:
            raise ParameterError(
                f"unknown distribution {self.kind!r}; known: uniform(a, b), normal(mu, sigma), "
                "choice(a, b, ...)"
            )

    def __str__(self) -> str:
        if self.kind == "choice":
            return f"choice({', '.join(json.dumps(v) for v in self.args)})"
        return f"{self.kind}({', '.join(repr(float(v)) for v in self.args)})"

    @property
    def numeric(self) -> bool:
        """Whether every value it draws is a number."""
        return self.kind != "choice" or all(is_number(v) for v in self.args)

    def sample(self, rng: np.random.Generator, size: int) -> list[Any]:
        """``size`` draws as plain Python values (floats, or the choice's own values)."""
        if self.kind == "uniform":
            return [float(x) for x in rng.uniform(self.args[0], self.args[1], size)]
        if self.kind == "normal":
            return [float(x) for x in rng.normal(self.args[0], self.args[1], size)]
        picks = rng.integers(0, len(self.args), size)
        return [self.args[int(i)] for i in picks]


def is_number(value: Any) -> bool:
    """Whether ``value`` is an int or a float (a bool is not a number here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _split_args(text: str) -> list[str]:
    """Split on the commas outside brackets and quotes."""
    parts: list[str] = []
    depth, quote, start = 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    if len(parts) == 1 and not parts[0].strip():
        return []
    return [p.strip() for p in parts]


def parse_distribution(text: str) -> Distribution:
    """``uniform(a,b)``, ``normal(mu,sigma)`` or ``choice(a,b,...)`` from text.

    Raises ParameterError naming the problem (syntax, ``a < b``, ``sigma > 0``).
    Choice values are TOML literals (``1``, ``2.5``, ``"tsai"``, ``[1, 2]``, ``true``) or
    bare words (``tsai``).
    """
    match = _CALL.match(text)
    if match is None:
        raise ParameterError(
            f"distribution {text!r}: expected uniform(a,b), normal(mu,sigma) or choice(a,b,...)"
        )
    kind, inner = match.group(1), match.group(2)
    args = _split_args(inner)
    if any(not a for a in args):
        raise ParameterError(f"distribution {text!r}: empty argument")
    if kind in _KINDS:
        numbers: list[float] = []
        for a in args:
            try:
                numbers.append(float(a))
            except ValueError:
                raise ParameterError(
                    f"distribution {text!r}: {a!r} is not a number; expected {_KINDS[kind]}"
                ) from None
        return Distribution(kind, tuple(numbers))
    return Distribution(kind, tuple(_literal(a) for a in args))


def parse_vary(item: str) -> tuple[str, Distribution]:
    """``KEY=DIST`` (a ``--vary`` argument) as ``(key, distribution)``.

    ``item``: the argument. Raises ParameterError naming it.
    """
    key, sep, dist = item.partition("=")
    key = key.strip()
    if not sep or not key or not dist.strip():
        raise ParameterError(f"--vary {item!r}: expected KEY=DIST, e.g. controllers.hsmnn.k_v=...")
    try:
        return key, parse_distribution(dist)
    except ParameterError as exc:
        raise ParameterError(f"--vary {key}: {exc}") from None
