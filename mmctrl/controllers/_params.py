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
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np

from .._ranges import INVALID, MAX_INT, MAX_MAGNITUDE, Range
from ..errors import DimensionError, ParameterError, shown

__all__ = [
    "Params",
    "choice",
    "flag",
    "gain",
    "gain_vector",
    "integer",
    "nested",
    "number",
    "Tunable",
    "tunable_gains",
]

P = TypeVar("P", bound="Params")

_CHECK = "mmctrl_check"


def _meta(kind: str, **extra: Any) -> dict[str, Any]:
    return {_CHECK: {"kind": kind, **extra}}


@dataclasses.dataclass(frozen=True)
class Tunable:
    """The search range of a gain for ``mmctrl tune``: ``low <= value <= high``, sampled on
    a log scale (``scale = "log"``) or uniformly (``"linear"``). A per-coordinate gain is
    tuned as one scalar (the same value on every coordinate)."""

    low: float
    high: float
    scale: str = "log"

    def __post_init__(self) -> None:
        if not (0.0 < self.low < self.high < MAX_MAGNITUDE):
            raise ValueError(f"tunable range needs 0 < low < high, got ({self.low}, {self.high})")
        if self.scale not in ("log", "linear"):
            raise ValueError(f"tunable scale must be 'log' or 'linear', got {shown(self.scale)}")

    @property
    def log(self) -> bool:
        return self.scale == "log"


def _tunable(value: tuple[float, float, str] | None) -> dict[str, Any]:
    return {} if value is None else {"tunable": Tunable(*value)}


def number(
    default: float | None,
    *,
    low: float = 0.0,
    strict: bool = True,
    high: float = MAX_MAGNITUDE,
    optional: bool = False,
    tunable: tuple[float, float, str] | None = None,
) -> Any:
    """A finite real scalar ``> low`` (``>= low`` when ``strict`` is False) and ``<= high``.

    ``tunable``: ``(low, high, "log" | "linear")``, the range ``mmctrl tune`` searches
    (:class:`Tunable`); ``None``: not tuned.
    """
    spec = Range(low, high, open_low=strict)
    return dataclasses.field(
        default=default,
        metadata=_meta("number", range=spec, optional=optional, **_tunable(tunable)),
    )


def gain(
    default: float | tuple[float, ...] | None,
    *,
    high: float = MAX_MAGNITUDE,
    strict: bool = True,
    optional: bool = False,
    tunable: tuple[float, float, str] | None = None,
) -> Any:
    """A positive gain: a scalar, or one value in (0, high] per coordinate (a list or tuple);
    ``[0, high]`` when ``strict`` is False.

    ``tunable``: as for :func:`number`.
    """
    spec = Range(0.0, high, open_low=strict)
    return dataclasses.field(
        default=default,
        metadata=_meta("gain", range=spec, optional=optional, **_tunable(tunable)),
    )


def integer(
    default: int | None, *, low: int = 1, high: int | str = MAX_INT, optional: bool = False
) -> Any:
    """An integer in ``[low, high]`` (an integer-valued float such as ``3.0`` is accepted).

    ``high`` defaults to what a 64-bit integer holds; a size that costs memory names its
    limit in :mod:`mmctrl.limits` instead (e.g. ``"MAX_HIDDEN"``), read when a value is
    checked, so raising the limit there raises the bound.
    """
    limit = high if isinstance(high, str) else None
    bound = MAX_INT if isinstance(high, str) else high
    spec = Range(low, bound, integer=True, integer_floats=True)
    return dataclasses.field(
        default=default, metadata=_meta("integer", range=spec, limit=limit, optional=optional)
    )


def _range(spec: Mapping[str, Any]) -> Range:
    """The field's range, its upper bound read from :mod:`mmctrl.limits` if it names one."""
    limit = spec.get("limit")
    if not limit:
        return spec["range"]  # type: ignore[no-any-return]
    from .. import limits

    return dataclasses.replace(spec["range"], high=int(getattr(limits, limit)))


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
    if kind in ("number", "integer"):
        text = str(_range(spec).describe())
        return f"{text} (the limit mmctrl.limits.{spec['limit']})" if spec.get("limit") else text
    if kind == "gain":
        return f"{spec['range'].describe()}, or a list of such numbers (one per coordinate)"
    if kind == "choice":
        return "one of " + ", ".join(repr(c) for c in spec["choices"])
    if kind == "flag":
        return "true or false"
    return "a valid value"


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _bad(where: str, name: str, spec: Mapping[str, Any], value: Any) -> ParameterError:
    exc = ParameterError(f"{where} must be {_range_text(spec)}, got {shown(value)}")
    exc.field = name  # type: ignore[attr-defined]  # the scenario names its --set key
    return exc


def _coerce(owner: str, name: str, spec: Mapping[str, Any], value: Any) -> Any:
    """``value`` converted to the field's type, or ParameterError."""
    where = f"{owner}.{name}"
    if value is None:
        if spec.get("optional"):
            return None
        raise _bad(where, name, spec, None)
    kind = spec["kind"]
    bad = _bad(where, name, spec, value)
    if kind in ("number", "integer"):
        x = _range(spec).coerce(value)
        if x is INVALID:
            raise bad
        return x
    if kind == "gain":
        if _is_real(value):
            x = spec["range"].coerce(value)
            if x is INVALID:
                raise bad
            return x
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(
            value, (Sequence, np.ndarray)
        ):
            raise bad
        items = list(np.asarray(value, dtype=object).ravel())
        xs = tuple(spec["range"].coerce(v) for v in items)
        if not xs or any(x is INVALID for x in xs):
            raise bad
        return xs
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


def tunable_gains(params_class: type[Params]) -> dict[str, Tunable]:
    """The fields of ``params_class`` that ``mmctrl tune`` searches, in declaration order,
    with their ranges (declared once, with ``tunable=`` on the field)."""
    out: dict[str, Tunable] = {}
    for f in dataclasses.fields(params_class):
        spec = f.metadata.get(_CHECK) or {}
        if "tunable" in spec:
            out[f.name] = spec["tunable"]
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
