"""Comparison reports: ``report.md`` and a self-contained ``report.html``.

Claims a scenario makes (its ``[report] claims`` list, e.g.
``"hsmnn.sse_position < bsc.sse_position"``) are evaluated against the runs and
reported as holding or not, with the numbers: a report never hides a failed claim.
A claim involving a run that did not finish (diverged, interrupted) is not judged:
it reads ``not comparable (ctc diverged at t = 0.012 s: <cause>)``, and the metrics of
such a run show as "—" in the tables.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .outputs import atomic_write_text

__all__ = ["check_claims", "claim_verdict", "write_report"]

#: a table cell for a metric that is not comparable (a run that did not finish)
MISSING = "\u2014"

_METRICS = ("sse_position", "sse_velocity", "effort", "final_position_error")
_CLAIM = re.compile(
    r"^\s*(?P<a>[\w-]+)\.(?P<ma>\w+)\s*(?P<op><=|>=|<|>)\s*(?:(?P<factor>[0-9.eE+-]+)\s*\*\s*)?"
    r"(?P<b>[\w-]+)\.(?P<mb>\w+)\s*$"
)


def check_claims(claims: Sequence[str], results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Evaluate claims ``"A.metric OP [k *] B.metric"`` on the runs."""
    out: list[dict[str, Any]] = []
    for claim in claims:
        m = _CLAIM.match(claim)
        if m is None:
            raise ScenarioError(
                f"claim {claim!r}: expected 'controller.metric < [factor *] controller.metric'"
            )
        a, b = m["a"], m["b"]
        for metric in (m["ma"], m["mb"]):
            if metric not in _METRICS:
                raise ScenarioError(
                    f"claim {claim!r}: unknown metric {metric!r}; metrics: {', '.join(_METRICS)}"
                )
        if a not in results or b not in results:
            out.append({"claim": claim, "holds": None, "why": "controller not run"})
            continue
        unfinished = [_unfinished(n, results[n].metrics) for n in dict.fromkeys((a, b))]
        reasons = [r for r in unfinished if r]
        if reasons:
            why = f"not comparable ({'; '.join(reasons)})"
            out.append({"claim": claim, "holds": None, "why": why, "left": None, "right": None})
            continue
        va = float(results[a].metrics[m["ma"]])
        vb = float(results[b].metrics[m["mb"]]) * float(m["factor"] or 1.0)
        holds = {"<": va < vb, "<=": va <= vb, ">": va > vb, ">=": va >= vb}[m["op"]]
        out.append({"claim": claim, "holds": bool(holds), "left": va, "right": vb})
    return out


def _unfinished(name: str, m: Mapping[str, Any]) -> str:
    """Why a run's metrics are not comparable (``""`` if it finished)."""
    status = str(m.get("status", "ok"))
    if status == "ok":
        return ""
    cause = str(m.get("cause") or "")
    if status == "diverged" and m.get("t_end") is not None:
        text = f"{name} diverged at t = {float(m['t_end']):.6g} s"
        return f"{text}: {cause}" if cause else text
    return f"{name} {status}" + (f": {cause}" if cause and cause != status else "")


def claim_verdict(claim: Mapping[str, Any]) -> str:
    """``holds``, ``does not hold`` or why it was not judged (``not comparable (...)``)."""
    if claim["holds"] is None:
        return str(claim.get("why") or "not checked")
    return "holds" if claim["holds"] else "does not hold"


def _cell(value: Any, spec: str) -> str:
    """A metric in a table: ``MISSING`` for a run whose metrics are not comparable."""
    return MISSING if value is None else format(float(value), spec)


def _table(results: Mapping[str, Any]) -> list[list[str]]:
    rows = [
        ["controller", "SSE position", "SSE velocity", "effort [N m s]", "final |p_e|", "status"]
    ]
    for name, r in results.items():
        mt = r.metrics
        rows.append(
            [
                name,
                _cell(mt["sse_position"], ".4g"),
                _cell(mt["sse_velocity"], ".4g"),
                _cell(mt["effort"], ".4g"),
                _cell(mt["final_position_error"], ".3g"),
                str(mt["status"]),
            ]
        )
    return rows


def _html_table(rows: Sequence[Sequence[str]]) -> str:
    head = "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in rows[0]) + "</tr>"
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows[1:]
    )
    return f"<table>{head}{body}</table>"


def _study_table(
    study: Any, rows: Sequence[tuple[Any, Mapping[str, Any]]]
) -> tuple[str, list[list[str]]]:
    title = study.title or f"{study.controller}: {study.parameter}"
    table = [
        [study.parameter, "SSE position", "SSE velocity", "effort [N m s]", "final |p_e|", "status"]
    ]
    for value, m in rows:
        table.append(
            [
                str(value),
                _cell(m["sse_position"], ".4g"),
                _cell(m["sse_velocity"], ".4g"),
                _cell(m["effort"], ".4g"),
                _cell(m["final_position_error"], ".3g"),
                str(m["status"]),
            ]
        )
    return title, table


def _parameters(results: Mapping[str, Any]) -> dict[str, str]:
    out = {}
    for name, r in results.items():
        params = r.log.meta.get("controller_params")
        if params:
            out[name] = ", ".join(f"{k} = {v}" for k, v in params.items())
    return out


def write_report(
    scenario: Any,
    results: Mapping[str, Any],
    out: str | Path,
    figures: Mapping[str, Path],
    *,
    replay: Path | None = None,
    notes: Sequence[str] = (),
    studies: Sequence[tuple[Any, Sequence[tuple[Any, Mapping[str, Any]]]]] = (),
) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` (figures embedded) into ``out``.

    ``studies`` are the results of :func:`mmctrl.studies.run_studies`; every run's
    controller parameters (as resolved on the robot) are listed from its log.
    """
    from .plotting import FIGURES

    out = Path(out)
    claims = check_claims(scenario.table.get("report", {}).get("claims", []), results)
    title = f"mmctrl report: {scenario.name}"
    description = str(scenario.table.get("description", "")).strip()
    rows = _table(results)

    md = [f"# {title}", ""]
    if description:
        md += [description, ""]
    intro = (
        f"Scenario {scenario.source}: {scenario.duration:g} s at dt = {scenario.dt:g} s. "
        "SSEs are time integrals of the squared overall position error (e1, e2, e3 and every "
        "arm joint error) and of the squared velocity error e_s; effort is the time integral "
        "of sum |tau|."
    )
    md += [
        intro,
        "",
        "| " + " | ".join(rows[0]) + " |",
        "|" + "---|" * len(rows[0]),
    ]
    md += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    md.append("")
    if claims:
        md += ["## The paper's claims", ""]
        for c in claims:
            verdict = "**does not hold**" if c["holds"] is False else claim_verdict(c)
            nums = f" ({c['left']:.4g} vs {c['right']:.4g})" if c.get("left") is not None else ""
            md.append(f"- `{c['claim']}`: {verdict}{nums}")
        md.append("")
    if notes:
        md += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    study_tables = [_study_table(study, rows) for study, rows in studies]
    if study_tables:
        md += ["## Studies", ""]
        for title, table in study_tables:
            md += [
                f"### {title}",
                "",
                "| " + " | ".join(table[0]) + " |",
                "|" + "---|" * len(table[0]),
            ]
            md += ["| " + " | ".join(r) + " |" for r in table[1:]]
            md.append("")
    params = _parameters(results)
    if params:
        md += ["## Controller parameters (as resolved on the robot)", ""]
        md += [f"- **{name}**: {text}" for name, text in params.items()] + [""]
    if replay is not None:
        md += [f"3-D replay (meshcat, opens offline): [{replay.name}]({replay.name})", ""]
    md += ["## Figures", ""]
    for name, path in figures.items():
        key = Path(name).stem
        caption = FIGURES.get(key, (None, key))[1]
        md += [f"![{caption}]({Path(path).name})", "", f"*{caption}*", ""]
    md_path = out / "report.md"
    atomic_write_text(md_path, "\n".join(md))

    h = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.3em .6em;"
        "text-align:right}td:first-child{text-align:left}img{max-width:100%}"
        ".fail{color:#b00;font-weight:bold}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    if description:
        h.append(f"<p>{html.escape(description)}</p>")
    h.append(f"<p>{html.escape(intro)}</p>")
    h.append(_html_table(rows))
    if claims:
        h.append("<h2>The paper's claims</h2><ul>")
        for c in claims:
            cls = "" if c["holds"] else " class='fail'"
            verdict = claim_verdict(c)
            nums = f" ({c['left']:.4g} vs {c['right']:.4g})" if c.get("left") is not None else ""
            h.append(
                f"<li><code>{html.escape(c['claim'])}</code>: "
                f"<span{cls}>{html.escape(verdict)}</span>{nums}</li>"
            )
        h.append("</ul>")
    if notes:
        h.append(
            "<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>"
        )
    if replay is not None:
        h.append(
            f"<p>3-D replay: <a href='{html.escape(str(replay))}'>"
            f"{html.escape(replay.name)}</a></p>"
        )
    h.append("<h2>Figures</h2>")
    for name, path in figures.items():
        key = Path(name).stem
        caption = FIGURES.get(key, (None, key))[1]
        data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
        h.append(
            f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    h.append("</body></html>")
    html_path = out / "report.html"
    atomic_write_text(html_path, "\n".join(h))
    return md_path, html_path
