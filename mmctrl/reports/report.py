"""Comparison reports: ``report.md`` and a self-contained ``report.html``.

Claims a scenario makes (its ``[report] claims`` list, e.g.
``"hsmnn.sse_position < bsc.sse_position"``) are evaluated against the runs
(:mod:`mmctrl.reports.claims`) and reported as holding or not, with the numbers: a report never
hides a failed claim.
A claim involving a run that did not finish (diverged, tipped over on the MuJoCo plant,
interrupted) is not judged:
it reads ``not comparable (ctc diverged at t = 0.012 s: <cause>)``, and the metrics of
such a run show as "—" in the tables.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..outputs import atomic_write_text
from ..sim.metrics import status_text
from .claims import check_claims, claim_verdict, claims_matrix, matrix_table
from .document import (
    Banner,
    Block,
    Bullets,
    Figure,
    Heading,
    Inline,
    Link,
    Paragraph,
    Span,
    Table,
    render_html,
    render_markdown,
)

__all__ = [
    "ACTUATOR_HEADERS",
    "actuator_cells",
    "parameter_text",
    "readings_section",
    "report_document",
    "saturation_cell",
    "tuned_runs",
    "write_report",
]

#: a table cell for a metric that is not comparable (a run that did not finish)
MISSING = "\u2014"


def _cell(value: Any, spec: str) -> str:
    """A metric in a table: ``MISSING`` for a run whose metrics are not comparable."""
    return MISSING if value is None else format(float(value), spec)


#: the headers of :func:`actuator_cells` (the comparison tables' actuator columns)
ACTUATOR_HEADERS = (
    "peak tau_cmd [N m; N if prismatic]",
    "peak tau [N m; N if prismatic]",
    "saturation (most)",
)


def saturation_cell(metrics: Mapping[str, Any]) -> str:
    """The ``saturation`` metric of a run in one cell: the largest fraction of the time an
    actuator spent at its effort limit, and which (``"13.3 % wheel_right_joint"``);
    ``"no limits"`` when no actuator has one, ``MISSING`` for a run that did not finish.

    ``metrics``: a run's metrics (:func:`mmctrl.sim.metrics.metrics`, or its JSON summary).
    """
    from ..sim.metrics import saturation_peak

    if metrics.get("saturation") is None:
        return MISSING
    fraction, name = saturation_peak(metrics["saturation"])
    return "no limits" if fraction is None else f"{100.0 * fraction:.3g} % {name}"


def actuator_cells(metrics: Mapping[str, Any]) -> list[str]:
    """The cells of :data:`ACTUATOR_HEADERS` for a run: peak commanded and applied torque
    [N m] and :func:`saturation_cell` (``metrics``: a run's metrics or its JSON summary)."""
    return [
        _cell(metrics.get("peak_tau_cmd"), ".4g"),
        _cell(metrics.get("peak_tau"), ".4g"),
        saturation_cell(metrics),
    ]


def _table(results: Mapping[str, Any]) -> list[list[str]]:
    rows = [
        [
            "controller",
            "SSE position",
            "SSE velocity",
            "effort [N m s]",
            "final |p_e|",
            *ACTUATOR_HEADERS,
            "status",
        ]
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
                *actuator_cells(mt),
                status_text(mt),
            ]
        )
    return rows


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


def tuned_runs(results: Mapping[str, Any], tuned: Mapping[str, Any] | None) -> dict[str, Any]:
    """The runs of ``tuned`` (``compare --gains``: name -> run result, the default runs of
    the controllers the gains file leaves alone included) that ran with tuned gains: those
    that are not the default run ``results[name]``."""
    return {n: r for n, r in (tuned or {}).items() if r is not results.get(n)}


def _parameters(results: Mapping[str, Any]) -> dict[str, str]:
    out = {}
    for name, r in results.items():
        params = r.log.meta.get("controller_params")
        if params:
            out[name] = ", ".join(parameter_text(k, v) for k, v in params.items())
    return out


def parameter_text(key: str, value: Any) -> str:
    """``key = value`` of a controller parameter as a scenario table writes it: the TOML key
    (``lambda``, not the field ``lambda_``), and ``from the robot`` for a size left to the
    robot (``None``: ``n_inputs``, ``n_outputs``, checked against the robot when given)."""
    shown = "from the robot" if value is None else value
    return f"{key.rstrip('_')} = {shown}"


def report_document(
    scenario: Any,
    results: Mapping[str, Any],
    figures: Mapping[str, Path],
    *,
    replay: Path | None = None,
    notes: Sequence[str] = (),
    studies: Sequence[tuple[Any, Sequence[tuple[Any, Mapping[str, Any]]]]] = (),
    tuned: Mapping[str, Any] | None = None,
) -> list[Block]:
    """The report as a list of blocks, rendered to ``report.md`` and ``report.html``.

    ``scenario``, ``results`` and ``figures`` (name -> PNG path) as for
    :func:`write_report`, like ``replay`` (an HTML replay to link), ``notes`` (the scenario's
    report notes), ``studies`` and ``tuned`` (the runs with tuned gains).
    """
    claims = check_claims(scenario.table.get("report", {}).get("claims", []), results)
    overrides = scenario.override_lines()
    banner = (
        Banner(
            f"overrides in force: {'; '.join(overrides)}; notes written for the shipped "
            "defaults may not apply"
        )
        if overrides
        else None
    )
    doc: list[Block] = [Heading(1, f"mmctrl report: {scenario.name}")]
    if banner is not None:
        doc.append(banner)
    description = str(scenario.table.get("description", "")).strip()
    if description:
        doc.append(Paragraph(description))
    doc.append(
        Paragraph(
            f"Scenario {scenario.source}: {scenario.duration:g} s at dt = {scenario.dt:g} s. "
            "SSEs are time integrals of the squared overall position error (e1, e2, e3 and "
            "every arm joint error) and of the squared velocity error e_s; effort is the time "
            "integral of sum |tau| (the applied torque). Peak tau_cmd is the largest torque a "
            "controller commanded, peak tau the largest the actuators applied (N m for the "
            "wheels and revolute joints, N for a prismatic joint's force); saturation is "
            "the largest fraction of the time one actuator spent at its effort limit, and "
            "which (every actuator's in metrics.json)."
        )
    )
    doc.append(Table(_table(results)))
    if overrides:
        doc += [
            Heading(2, "Scenario overrides"),
            Paragraph(
                "Values changed from the scenario file (--set, --duration) for every run and "
                "study of this report:"
            ),
            Bullets([[("code", line)] for line in overrides]),
        ]
    if claims:
        items: list[Inline] = []
        for c in claims:
            verdict: Span = ("fail" if c["holds"] is False else "", claim_verdict(c))
            nums = f" ({c['left']:.4g} vs {c['right']:.4g})" if c.get("left") is not None else ""
            items.append([("code", c["claim"]), ("", ": "), verdict, ("", nums)])
        doc += [Heading(2, "The paper's claims"), Bullets(items)]
        doc += readings_section(
            scenario.table.get("report", {}).get("claims", []),
            {"default": results, **({"tuned": tuned} if tuned is not None else {})},
        )
    if notes:
        doc.append(Heading(2, "Notes"))
        if banner is not None:
            doc.append(banner)
        doc.append(Bullets(list(notes)))
    planned = scenario.table.get("report", {}).get("study", [])
    if planned and not studies:
        runs = sum(len(study.get("values", ())) for study in planned if isinstance(study, dict))
        doc += [
            Heading(2, "Studies"),
            Paragraph(
                f"The scenario's {len(planned)} studies ({runs} runs) were not run for this "
                f"report: `mmctrl compare {scenario.name} --studies` runs them (or "
                "write_report with studies); notes that cite a study refer to a report "
                "with them."
            ),
        ]
    if studies:
        doc += [
            Heading(2, "Studies"),
            Paragraph(
                "Where these numbers come from: runs made for this report (`mmctrl compare "
                "--studies`, mmctrl.studies.parameter.run_studies), each value one full run "
                "of the scenario above with that one parameter changed."
            ),
        ]
        if overrides:
            doc.append(
                Paragraph(
                    "Each study varies one parameter; every other value is as in force "
                    "above, overrides included."
                )
            )
        for study, rows in studies:
            study_title, table = _study_table(study, rows)
            doc += [Heading(3, study_title), Table(table)]
    params = _parameters(results)
    if params:
        doc += [
            Heading(2, "Controller parameters (as resolved on the robot)"),
            Bullets([[("strong", name), ("", f": {text}")] for name, text in params.items()]),
        ]
    changed = tuned_runs(results, tuned)
    if changed:
        doc += [
            Heading(2, "With the tuned gains (compare --gains)"),
            Paragraph(
                "The same scenario run again with the gains file's values for "
                f"{', '.join(changed)}; the table above is the scenario's own gains."
            ),
            Table(_table(changed)),
            Heading(3, "Tuned controller parameters (as resolved on the robot)"),
            Bullets(
                [
                    [("strong", name), ("", f": {text}")]
                    for name, text in _parameters(changed).items()
                ]
            ),
        ]
    if replay is not None:
        doc.append(Link("3-D replay (meshcat, opens offline): ", replay.name, replay.as_posix()))
    if figures:
        from .figure_list import caption

        doc.append(Heading(2, "Figures"))
        for name, path in figures.items():
            doc.append(Figure(caption(Path(name).stem), Path(path), Path(path).name))
    return doc


def readings_section(claims: Sequence[str], gains: Mapping[str, Any]) -> list[Block]:
    """The claims x reading x gains table (:func:`mmctrl.reports.claims.claims_matrix`) with its
    heading and a line on how to read it.

    ``claims``: the scenario's; ``gains``: label -> runs (as ``claims_matrix`` takes them).
    """
    if not claims:
        return []
    labels = " and ".join(gains)
    return [
        Heading(3, "Under every reading"),
        Paragraph(
            "Each claim on an SSE re-read with the other metrics the paper's words allow "
            "(velocity against V_cd or the reference velocities, position with or without the "
            f"arm joints, position + velocity), under the {labels} gains."
        ),
        Table(matrix_table(claims_matrix(claims, gains))),
    ]


def write_report(
    scenario: Any,
    results: Mapping[str, Any],
    out: str | Path,
    figures: Mapping[str, Path],
    *,
    replay: Path | None = None,
    notes: Sequence[str] = (),
    studies: Sequence[tuple[Any, Sequence[tuple[Any, Mapping[str, Any]]]]] = (),
    tuned: Mapping[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` (figures embedded) into ``out``.

    Both render one document (:func:`report_document`), so they carry the same sections,
    tables and lists. ``studies`` are the results of :func:`mmctrl.studies.parameter.run_studies`;
    every run's controller parameters (as resolved on the robot) are listed from its log;
    the scenario's overrides (:attr:`mmctrl.studies.scenario.Scenario.overrides`) are listed, and
    flagged before the notes, which are written for the shipped defaults.

    ``replay``: an HTML replay to link from the report; ``notes``: the scenario's report
    notes; ``tuned``: name -> run result with tuned gains (``compare --gains``), judged
    beside the default gains in the claims x reading x gains table.
    """
    out = Path(out)
    doc = report_document(
        scenario, results, figures, replay=replay, notes=notes, studies=studies, tuned=tuned
    )
    md_path = out / "report.md"
    atomic_write_text(md_path, render_markdown(doc))
    html_path = out / "report.html"
    atomic_write_text(html_path, render_html(doc))
    return md_path, html_path
