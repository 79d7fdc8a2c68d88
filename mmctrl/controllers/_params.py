"""Typed, frozen, validated parameter dataclasses for the controllers.

Every controller's parameters are a frozen dataclass deriving from :class:`Params`. Each
field is declared with one of the helpers below (:func:`number`, :func:`gain`,
:func:`integer`, :func:`choice`, :func:`flag`, :func:`nested`), which records what the
field accepts; :meth:`Params.__post_init__` coerces plain values (ints, floats, strings,
lists, dicts: what a TOML table holds) to the declared type and raises
:class:`~mmctrl.errors.ParameterError` naming the parameter and its allowed range.

A field whose default is ``None`` takes a robot-dependent default when the controller
is built (see :meth:`~mmctrl.controllers.tracking.TrackingParams.resolved`). Sizes
that depend on the robot (per-joint gains, network sizes) are checked at that point and raise
:class:`~mmctrl.errors.DimensionError` naming the expected size.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np

from ..errors import DimensionError, ParameterError

__all__ = [
    "Params",
    "choice",
    "flag",
    "gain",
    "gain_vector",
    "integer",
    "nested",
    "number",
]

P = TypeVar("P", bound="Params")

_CHECK = "mmctrl_check"


def _meta(kind: str, **extra: Any) -> dict[str, Any]:
    return {_CHECK: {"kind": kind, **extra}}


def number(
    default: float | None, *, low: float = 0.0, strict: bool = True, optional: bool = False
) -> Any:
    """A finite real scalar ``> low`` (``>= low`` when ``strict`` is False)."""
    return dataclasses.field(
        default=default, metadata=_meta("number", low=low, strict=strict, optional=optional)
    )


def gain(default: float | tuple[float, ...] | None, *, optional: bool = False) -> Any:
    """A positive gain: a scalar, or one value > 0 per coordinate (a list or tuple)."""
    return dataclasses.field(default=default, metadata=_meta("gain", optional=optional))


def integer(
    default: int | None, *, low: int = 1, high: str | None = None, optional: bool = False
) -> Any:
    """An integer ``>= low``; ``high`` names a size limit of :mod:`mmctrl.limits` (e.g.
    ``"MAX_HIDDEN"``), read when a value is checked, that bounds it from above."""
    return dataclasses.field(
        default=default, metadata=_meta("integer", low=low, high=high, optional=optional)
    )


def _high(spec: Mapping[str, Any]) -> int | None:
    from .. import limits

    name = spec.get("high")
    return None if name is None else int(getattr(limits, name))


def choice(default: str | None, choices: Sequence[str], *, optional: bool = False) -> Any:
    """One of a fixed set of strings."""
    return dataclasses.field(
        default=default, metadata=_meta("choice", choices=tuple(choices), optional=optional)
    )


def flag(default: bool) -> Any:
    """A boolean (``true``/``false`` in TOML)."""
    return dataclasses.field(default=default, metadata=_meta("flag"))


def nested(default: Any = None) -> Any:
    """A field validated by the owning class's ``_coerce_<name>`` method."""
    return dataclasses.field(default=default, metadata=_meta("nested"))


def _range_text(spec: Mapping[str, Any]) -> str:
    kind = spec["kind"]
    if kind == "number":
        op = ">" if spec["strict"] else ">="
        return f"a finite number {op} {spec['low']:g}"
    if kind == "gain":
        return "a finite number > 0, or a list of such numbers (one per coordinate)"
    if kind == "integer":
        high = _high(spec)
        if high is not None:
            return (
                f"an integer from {spec['low']} to {high} (the limit mmctrl.limits.{spec['high']})"
            )
        return f"an integer >= {spec['low']}"
    if kind == "choice":
        return "one of " + ", ".join(repr(c) for c in spec["choices"])
    if kind == "flag":
        return "true or false"
    return "a valid value"


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _coerce(owner: str, name: str, spec: Mapping[str, Any], value: Any) -> Any:
    """``value`` converted to the field's type, or ParameterError."""
    where = f"{owner}.{name}"
    if value is None:
        if spec.get("optional"):
            return None
        raise ParameterError(f"{where} must be {_range_text(spec)}, got None")
    kind = spec["kind"]
    bad = ParameterError(f"{where} must be {_range_text(spec)}, got {value!r}")
    if kind == "number":
        if not _is_real(value):
            raise bad
        x = float(value)
        low = spec["low"]
        if not math.isfinite(x) or x < low or (spec["strict"] and x == low):
            raise bad
        return x
    if kind == "gain":
        if _is_real(value):
            x = float(value)
            if not math.isfinite(x) or x <= 0:
                raise bad
            return x
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(
            value, (Sequence, np.ndarray)
        ):
            raise bad
        items = list(np.asarray(value, dtype=object).ravel())
        if not items or not all(_is_real(v) for v in items):
            raise bad
        xs = tuple(float(v) for v in items)
        if not all(math.isfinite(x) and x > 0 for x in xs):
            raise bad
        return xs
    if kind == "integer":
        if isinstance(value, (bool, np.bool_)):
            raise bad
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        if not isinstance(value, (int, np.integer)) or value < spec["low"]:
            raise bad
        high = _high(spec)
        if high is not None and value > high:
            raise bad
        return int(value)
    if kind == "choice":
        if not isinstance(value, str) or value not in spec["choices"]:
            raise bad
        return value
    if kind == "flag":
        if not isinstance(value, (bool, np.bool_)):
            raise bad
        return bool(value)
    raise AssertionError(f"unknown field kind {kind!r}")  # pragma: no cover


@dataclasses.dataclass(frozen=True, kw_only=True)
class Params:
    """Base of every parameter dataclass: coercion, validation, construction from dicts."""

    #: accepted spellings of field names that are Python keywords (``lambda``)
    aliases: ClassVar[dict[str, str]] = {}

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            spec = f.metadata.get(_CHECK)
            if spec is None:
                continue
            value = getattr(self, f.name)
            if spec["kind"] == "nested":
                value = getattr(self, f"_coerce_{f.name}")(value)
            else:
                value = _coerce(owner, f.name, spec, value)
            object.__setattr__(self, f.name, value)
        self._check()

    def _check(self) -> None:
        """Cross-field checks; override in subclasses."""

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls: type[P], values: Mapping[str, Any] | None = None, **more: Any) -> P:
        """Build from a plain mapping (a TOML table); unknown names raise ParameterError."""
        merged = {cls.aliases.get(k, k): v for k, v in {**(values or {}), **more}.items()}
        allowed = cls.field_names()
        unknown = sorted(k for k in merged if k not in allowed)
        if unknown:
            raise ParameterError(
                f"{cls.__name__}: unknown parameter(s) {', '.join(map(repr, unknown))}; "
                f"allowed: {', '.join(allowed)}"
            )
        return cls(**merged)

    def as_dict(self) -> dict[str, Any]:
        """Plain values (floats, ints, strings, lists, dicts) for logs and TOML."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Params):
                value = value.as_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out


def gain_vector(
    owner: str, name: str, value: float | Sequence[float], size: int, what: str
) -> np.ndarray:
    """A scalar or per-coordinate gain as a read-only array of ``size`` entries.

    ``what`` names the coordinates (e.g. ``"arm joints (left_arm_joint1, ...)"``) for
    the DimensionError raised when a list has the wrong length.
    """
    if np.isscalar(value):
        out = np.full(size, float(value))  # type: ignore[arg-type]
    else:
        out = np.array(value, dtype=float).ravel()
        if out.size != size:
            raise DimensionError(
                f"{owner}.{name} has {out.size} entries, expected {size} (one per {what}) "
                "or a scalar"
            )
    out.setflags(write=False)
    return out
