"""Planning a sweep: the varied keys checked against the scenario, and the values of each
sample drawn lazily from seeded streams, one per varied key.

The k-th varied key draws from ``numpy.random.default_rng(SeedSequence(seed,
spawn_key=(k,)))`` (spec version 2), so sample ``i`` has the same values whatever the
number of samples: a sweep can be extended and resumed. These draws are the sweep's
record: they must not change (``tests/test_sweep_plan.py`` pins them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from ...errors import ParameterError, ScenarioError, shown
from ..scenario import Scenario
from .distributions import Distribution, parse_distribution
from .table import LEAD, TAIL

__all__ = [
    "SPEC_VERSION",
    "iter_samples",
    "normalise_vary",
    "plan_samples",
    "vary_label",
    "validate_key",
]

SPEC_VERSION = 2  # 2: one random stream per varied key (plans extend by prefix)


def normalise_vary(vary: Mapping[str, Distribution | str]) -> dict[str, Distribution]:
    """``vary`` (key -> a :class:`Distribution` or its text) with every value parsed; a key
    that is a column of the sweep's table is refused."""
    out: dict[str, Distribution] = {}
    for key, dist in vary.items():
        if isinstance(dist, str):
            try:
                dist = parse_distribution(dist)
            except ParameterError as exc:
                raise ParameterError(f"--vary {key}: {exc}") from None
        if key in LEAD or key in TAIL:
            raise ScenarioError(f"--vary {key}: not a scenario key (a column of the sweep's table)")
        out[key] = dist
    return out


def vary_label(key: str, dist: Distribution | None = None) -> str:
    """How errors name a varied ``key`` (and its distribution ``dist``): ``--vary KEY=DIST``."""
    return f"--vary {key}" if dist is None else f"--vary {key}={dist}"


def _param_fields(controller: str) -> list[str] | None:
    from ...controllers import CONTROLLERS

    entry = CONTROLLERS.get(controller)
    if entry is None:
        return None
    return [f.name for f in dataclasses.fields(entry[1])]


def validate_key(scenario: Scenario, key: str, dist: Distribution | None = None) -> None:
    """Raise ScenarioError unless ``key`` addresses one value of ``scenario``.

    ``controllers.<name>.<param>`` may be absent from the table (a default) if
    ``<param>`` is a field of that controller's parameters. A key holding a table is
    refused, and so is a key holding a list when ``dist`` draws numbers (address one
    entry, ``initial.pose.2``). The values ``dist`` can draw must be valid for the key
    (:func:`_check_support`).
    """
    _check_address(scenario, key, dist)
    if dist is not None:
        _check_support(scenario, key, dist)


def _check_support(scenario: Scenario, key: str, dist: Distribution) -> None:
    """The scenario's own checks on the values ``dist`` draws: both ends of a uniform
    (just inside them), the mean of a normal (whose tails are the user's choice), every
    value of a choice. So a range no run could use is refused before the sweep."""
    if dist.kind == "uniform":
        a, b = dist.args
        values: tuple[Any, ...] = (float(np.nextafter(a, b)), float(np.nextafter(b, a)))
    elif dist.kind == "normal":
        values = (dist.args[0],)
    else:
        values = dist.args
    for value in values:
        scenario.with_value(key, value, origin=vary_label(key, dist))


def _check_address(scenario: Scenario, key: str, dist: Distribution | None) -> None:
    """:func:`_address`, its errors beginning ``--vary KEY=DIST:`` (the argument is wrong,
    not the scenario file)."""
    try:
        _address(scenario, key, dist)
    except ScenarioError as exc:
        text, prefix = str(exc), f"{scenario.source}: "
        if text.startswith(prefix):
            text = text[len(prefix) :]
        raise ScenarioError(f"{vary_label(key, dist)}: {text}") from None


def _address(scenario: Scenario, key: str, dist: Distribution | None) -> None:
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError(f"{key!r}: not a dotted key")
    try:
        current = scenario.value(key)
    except ScenarioError:
        if len(parts) == 3 and parts[0] == "controllers":
            name, param = parts[1], parts[2]
            scenario.controller_params(name)  # the controller must be in the scenario
            fields = _param_fields(name)
            if fields is not None and param in fields:
                return
            known = ", ".join(fields) if fields else "none known"
            raise ScenarioError(
                f"{key}: {name} has no parameter {param!r}; parameters: {known}"
            ) from None
        raise
    if isinstance(current, dict):
        raise ScenarioError(
            f"{key}: holds a table; vary one of its values: "
            + ", ".join(f"{key}.{k}" for k in current)
        )
    if isinstance(current, list) and dist is not None and dist.numeric:
        raise ScenarioError(
            f"{key}: holds a list; vary one entry ({key}.0 ...), "
            "or draw whole lists with choice([...], [...])"
        )


def plan_samples(
    scenario: Scenario,
    vary: Mapping[str, Distribution | str],
    samples: int,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """The values of each sample: ``samples`` dicts ``key -> value``, in ``vary`` order.

    Every key is validated against ``scenario`` first (:func:`validate_key`). The k-th key
    draws from its own stream, ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``,
    so a plan is reproducible, and a plan of more samples starts with the plan of fewer
    (a sweep can be extended); every controller of a sweep runs on the same plan.
    ``samples`` is at most :data:`mmctrl.limits.MAX_SAMPLES`. A sweep itself draws the
    same values lazily (:func:`iter_samples`), so its memory does not grow with ``samples``.
    """
    return list(iter_samples(scenario, vary, samples, seed))


#: samples drawn at a time by :func:`iter_samples` (draws in chunks equal one big draw)
_CHUNK = 4096


def iter_samples(
    scenario: Scenario,
    vary: Mapping[str, Distribution | str],
    samples: int,
    seed: int = 0,
) -> Iterator[dict[str, Any]]:
    """:func:`plan_samples` as an iterator: the same values, drawn ``4096`` samples at a
    time (numpy's generators give the same stream in chunks), so memory stays flat
    whatever ``samples``. The arguments are checked now, not at the first draw.

    ``scenario``, ``vary`` and ``seed``: as for :func:`plan_samples`.
    """
    from ...limits import MAX_SAMPLES

    dists = normalise_vary(vary)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ParameterError(f"samples must be an integer >= 1, got {shown(samples)}")
    if samples > MAX_SAMPLES:
        raise ParameterError(
            f"samples {samples} is over the limit of {MAX_SAMPLES} samples per sweep "
            "(mmctrl.limits.MAX_SAMPLES); run fewer, or split the sweep over several --out "
            "folders with different --seed"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {shown(seed)}")
    for key, dist in dists.items():
        validate_key(scenario, key, dist)
    return draw_plan(dists, samples, seed)


def draw_plan(dists: dict[str, Distribution], samples: int, seed: int) -> Iterator[dict[str, Any]]:
    rngs = [
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(k,)))
        for k in range(len(dists))
    ]
    for start in range(0, samples, _CHUNK):
        size = min(_CHUNK, samples - start)
        columns = [dist.sample(rng, size) for rng, dist in zip(rngs, dists.values(), strict=True)]
        for i in range(size):
            yield {key: column[i] for key, column in zip(dists, columns, strict=True)}
