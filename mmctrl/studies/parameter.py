"""One-parameter studies that back a report's verdicts with evidence.

A scenario's ``[[report.study]]`` tables (``controller``, ``parameter``, ``values``, an
optional ``title``) each vary one controller parameter over a few values, the rest of
the scenario unchanged, and tabulate the metrics: e.g. the effort against the SSE of
HSMNN's ``switching = "sgn"`` against its boundary layers, or a gain sweep, so that a
claim that does not hold is shown with the trade-off behind it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from ..errors import ScenarioError
from .scenario import STUDY_KEYS, Scenario

__all__ = ["Study", "parse_studies", "run_studies"]

_KEYS = STUDY_KEYS
_METRICS = ("sse_position", "sse_velocity", "effort", "final_position_error", "status")


@dataclasses.dataclass(frozen=True)
class Study:
    controller: str
    parameter: str
    values: tuple[Any, ...]
    title: str = ""


def parse_studies(scenario: Scenario) -> list[Study]:
    """The studies of ``[[report.study]]``, checked against the scenario."""
    tables = scenario.table.get("report", {}).get("study", [])
    if not isinstance(tables, list):
        raise ScenarioError(f"{scenario.source}: report.study: must be [[report.study]] tables")
    out = []
    for i, table in enumerate(tables):
        where = f"{scenario.source}: report.study.{i}"
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{where}: must be a table")
        unknown = set(table) - set(_KEYS)
        if unknown:
            raise ScenarioError(
                f"{where}.{sorted(unknown)[0]}: unknown key; allowed: {', '.join(_KEYS)}"
            )
        for key in ("controller", "parameter", "values"):
            if key not in table:
                raise ScenarioError(f"{where}.{key}: missing value")
        if table["controller"] not in scenario.controller_names:
            raise ScenarioError(
                f"{where}.controller: {table['controller']!r} is not a controller of the scenario "
                f"({', '.join(scenario.controller_names)})"
            )
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{where}.values: must be a non-empty list")
        for value in values:  # each variant passes the scenario's checks, before any run
            key = f"controllers.{table['controller']}.{table['parameter']}"
            scenario.with_value(key, value, origin=f"{where}.values")
        out.append(
            Study(
                str(table["controller"]),
                str(table["parameter"]),
                tuple(values),
                str(table.get("title", "")),
            )
        )
    return out


def _variant(args: tuple[dict[str, Any], str, str, str, Any]) -> dict[str, Any]:
    from pathlib import Path

    from .experiment import run_controller

    table, source, base_dir, controller, value = args
    scenario = Scenario.from_dict(table, source=source, base_dir=Path(base_dir))
    result = run_controller(scenario, controller)
    return {k: result.metrics[k] for k in _METRICS}


def run_studies(
    scenario: Scenario, studies: Sequence[Study], *, workers: int = 1
) -> list[tuple[Study, list[tuple[Any, dict[str, Any]]]]]:
    """Run every variant of every study; ``workers`` > 1 runs them in parallel processes.

    ``scenario``: the scenario run; ``studies``: :func:`parse_studies` of it.
    """
    jobs = []
    for study in studies:
        for value in study.values:
            variant = scenario.with_value(
                f"controllers.{study.controller}.{study.parameter}", value
            )
            # fail early, in this process, on a value the controller refuses
            variant.controller_params(study.controller)
            jobs.append(
                (variant.table, scenario.source, str(scenario.base_dir), study.controller, value)
            )
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            rows = list(pool.map(_variant, jobs))
    else:
        rows = [_variant(job) for job in jobs]
    out = []
    k = 0
    for study in studies:
        block = []
        for value in study.values:
            block.append((value, rows[k]))
            k += 1
        out.append((study, block))
    return out
