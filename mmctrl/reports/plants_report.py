"""The same controllers on several plants side by side (``mmctrl compare --plants``).

``plants.md`` and ``plants.html`` hold one table, per controller a row of each plant's
metrics (the MuJoCo plant's with its validity metrics), and the scenario's claims judged on
each plant; each plant's own report, logs and figures are in ``<out>/<plant>/``. A run that
did not finish (diverged, tipped over) shows "—" for its scored metrics and makes the claims
that involve it "not comparable" (:func:`mmctrl.reports.claims.check_claims`).
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..outputs import atomic_write_text
from .claims import check_claims, claim_verdict
from .document import (
    Block,
    Bullets,
    Heading,
    Inline,
    Paragraph,
    Span,
    Table,
    render_html,
    render_markdown,
)
from .report import MISSING

__all__ = ["plants_document", "write_plants_report"]

#: the columns of the table: metric key, heading, format
_COLUMNS = (
    ("sse_position", "SSE position", ".4g"),
    ("sse_velocity", "SSE velocity", ".4g"),
    ("effort", "effort [N m s]", ".4g"),
    ("final_position_error", "final |p_e|", ".3g"),
    ("max_slip", "max slip [m/s]", ".3g"),
    ("liftoff_time", "lift-off time", ".3g"),
    ("max_tilt", "max tilt [rad]", ".3g"),
)


def _cell(m: Mapping[str, Any], key: str, spec: str) -> str:
    if key not in m:  # a validity metric of the reduced plant
        return "n/a"
    value = m[key]
    return MISSING if value is None else format(float(value), spec)


def _status(m: Mapping[str, Any]) -> str:
    status = str(m.get("status"))
    if status in ("diverged", "tipped") and m.get("t_end") is not None:
        return f"{status} at t = {float(m['t_end']):.6g} s"
    return status


def plants_document(
    scenario: Any, runs: Mapping[str, Mapping[str, Mapping[str, Any]]]
) -> list[Block]:
    """The side-by-side report as blocks: ``runs`` maps plant -> controller -> metrics
    (``metrics.json``'s ``controllers``) of ``scenario``."""
    claims = scenario.table.get("report", {}).get("claims", [])
    plants = list(runs)
    controllers = list(dict.fromkeys(name for by in runs.values() for name in by))
    doc: list[Block] = [
        Heading(1, f"mmctrl plants report: {scenario.name}"),
        Paragraph(
            f"Scenario {scenario.source}: {scenario.duration:g} s at dt = {scenario.dt:g} s, "
            f"the same controllers on the plants {', '.join(plants)} (docs/plants.md). "
            "reduced: the controllers' own reduced model (rolling without slip); mujoco: "
            "MuJoCo contact physics from the same URDF. The validity metrics (slip, lift-off "
            "time as a fraction of the run, tilt) exist on the MuJoCo plant only (n/a). Each "
            "plant's full report is in its folder."
        ),
    ]
    header = ["controller", "plant", *(title for _, title, _ in _COLUMNS), "status"]
    table = [header]
    for name in controllers:
        for plant in plants:
            m = runs[plant].get(name)
            if m is None:
                continue
            table.append([name, plant, *(_cell(m, k, spec) for k, _, spec in _COLUMNS), _status(m)])
    doc.append(Table(table))
    if claims:
        doc.append(Heading(2, "The paper's claims on each plant"))
        for plant in plants:
            results = {n: types.SimpleNamespace(metrics=m) for n, m in runs[plant].items()}
            items: list[Inline] = []
            for c in check_claims(claims, results):
                verdict: Span = ("fail" if c["holds"] is False else "", claim_verdict(c))
                nums = (
                    f" ({c['left']:.4g} vs {c['right']:.4g})" if c.get("left") is not None else ""
                )
                items.append([("code", c["claim"]), ("", ": "), verdict, ("", nums)])
            doc += [Heading(3, plant), Bullets(items)]
    return doc


def write_plants_report(
    scenario: Any, runs: Mapping[str, Mapping[str, Mapping[str, Any]]], out: str | Path
) -> tuple[Path, Path]:
    """Write ``plants.md`` and ``plants.html`` of :func:`plants_document` into ``out``.

    ``scenario`` and ``runs`` (plant -> controller -> metrics) as for :func:`plants_document`.
    """
    out = Path(out)
    doc = plants_document(scenario, runs)
    md, html = out / "plants.md", out / "plants.html"
    atomic_write_text(md, render_markdown(doc))
    atomic_write_text(html, render_html(doc))
    return md, html
