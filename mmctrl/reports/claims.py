"""Claims: ``"A.metric OP [k *] B.metric"`` parsed and judged on runs, under every reading
of the metrics and under several sets of gains.

:func:`split_claim` parses a claim, :func:`check_claims` judges claims on one set of runs
(holds / does not hold / not comparable, for a run that did not finish) and
:func:`claim_verdict` words one verdict; the reports (:mod:`mmctrl.reports.report`,
:mod:`mmctrl.reports.plants_report`, :mod:`mmctrl.studies.fair`) import them from here and nothing
here imports a report.

The paper does not say against what its velocity SSE is taken, nor whether its position SSE
counts the arm joints, and some verdicts flip with the reading (docs/tuning.md, "Claims
under every reading"). A claim ``"A.metric OP [k *] B.metric"`` whose two sides name the
same SSE is therefore re-read with each alternative metric of :mod:`mmctrl.sim.metrics`
(:data:`ALTERNATIVES`): a velocity claim against ``V_cd`` (``sse_velocity``) and against the
reference velocities (``sse_velocity_ref``), a position claim with and without the arm
joints (``sse_position``, ``sse_position_base``), and both as position + velocity
(``sse_total``). A claim on another metric (effort, final error), or whose sides name
different metrics, is read as stated only.

Each reading is then judged under each set of gains given (e.g. ``default`` and ``tuned``):
on one set of runs (as :func:`check_claims`), or on several samples (held-out runs), where
the cell counts the samples on which it holds among those where it could be judged. The result is
one table: claim x reading x gains (:func:`claims_matrix`, :func:`matrix_table`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from types import SimpleNamespace
from typing import Any

from ..errors import ScenarioError
from ..sim.metrics import SCORED, status_text

__all__ = [
    "ALTERNATIVES",
    "READING_LABELS",
    "check_claims",
    "claim_verdict",
    "claims_matrix",
    "matrix_table",
    "readings",
    "row_results",
    "split_claim",
]

_CLAIM = re.compile(
    r"^\s*(?P<a>[\w-]+)\.(?P<ma>\w+)\s*(?P<op><=|>=|<|>)\s*(?:(?P<factor>[0-9.eE+-]+)\s*\*\s*)?"
    r"(?P<b>[\w-]+)\.(?P<mb>\w+)\s*$"
)


def split_claim(claim: str) -> dict[str, str]:
    """The parts of ``claim`` (``"A.metric OP [k *] B.metric"``): ``a``, ``ma``, ``op``,
    ``factor`` (``""`` if none), ``b``, ``mb``; a malformed claim or an unknown metric
    raises ScenarioError naming it."""
    m = _CLAIM.match(claim)
    if m is None:
        raise ScenarioError(
            f"claim {claim!r}: expected 'controller.metric < [factor *] controller.metric'"
        )
    for metric in (m["ma"], m["mb"]):
        if metric not in SCORED:
            raise ScenarioError(
                f"claim {claim!r}: unknown metric {metric!r}; metrics: {', '.join(SCORED)}"
            )
    return {k: m[k] or "" for k in ("a", "ma", "op", "factor", "b", "mb")}


def check_claims(claims: Sequence[str], results: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Evaluate claims ``"A.metric OP [k *] B.metric"`` on the runs.

    ``claims``: the scenario's ``[report] claims``; ``results``: name -> run result.
    """
    out: list[dict[str, Any]] = []
    for claim in claims:
        m = split_claim(claim)
        a, b = m["a"], m["b"]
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
        item = {"claim": claim, "holds": bool(holds), "left": va, "right": vb}
        # a run that sat at its limits or stops says so beside the verdict
        caveats = [
            f"{n} {text}"
            for n in dict.fromkeys((a, b))
            if (text := status_text(results[n].metrics)) != "ok"
        ]
        if caveats:
            item["caveat"] = "; ".join(caveats)
        out.append(item)
    return out


def _unfinished(name: str, m: Mapping[str, Any]) -> str:
    """Why a run's metrics are not comparable (``""`` if it finished)."""
    status = str(m.get("status", "ok"))
    if status == "ok":
        return ""
    cause = str(m.get("cause") or "")
    if status in ("diverged", "tipped") and m.get("t_end") is not None:
        text = f"{name} {status} at t = {float(m['t_end']):.6g} s"
        return f"{text}: {cause}" if cause else text
    return f"{name} {status}" + (f": {cause}" if cause and cause != status else "")


def claim_verdict(claim: Mapping[str, Any]) -> str:
    """``holds``, ``does not hold`` or why it was not judged (``not comparable (...)``).

    ``claim``: one item of :func:`check_claims`.
    """
    if claim["holds"] is None:
        return str(claim.get("why") or "not checked")
    verdict = "holds" if claim["holds"] else "does not hold"
    return f"{verdict} ({claim['caveat']})" if claim.get("caveat") else verdict


#: metric -> how the table names that reading
READING_LABELS = {
    "sse_position": "position, with arm joints",
    "sse_position_base": "position, platform only",
    "sse_velocity": "velocity vs V_cd",
    "sse_velocity_ref": "velocity vs reference",
    "sse_total": "position + velocity",
    "effort": "effort",
    "final_position_error": "final position error",
}

#: the metric a claim names -> the readings it is judged under (the stated one first)
ALTERNATIVES = {
    "sse_position": ("sse_position", "sse_position_base", "sse_total"),
    "sse_velocity": ("sse_velocity", "sse_velocity_ref", "sse_total"),
}


def readings(claim: str) -> list[tuple[str, str]]:
    """``(metric, re-read claim)`` for each reading of ``claim`` (the stated one first).

    ``claim``: ``"A.metric OP [k *] B.metric"`` (a malformed one raises ScenarioError).
    """
    parts = split_claim(claim)
    if parts["ma"] != parts["mb"]:
        return [(parts["ma"], claim)]
    factor = f"{parts['factor']} * " if parts["factor"] else ""
    out = []
    for metric in ALTERNATIVES.get(parts["ma"], (parts["ma"],)):
        text = f"{parts['a']}.{metric} {parts['op']} {factor}{parts['b']}.{metric}"
        out.append((metric, claim if metric == parts["ma"] else text))
    return out


def row_results(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Controller -> run result (``.metrics``) from sweep rows of one sample, for
    :func:`claims_matrix` (a row's ``message`` is the cause of a run that did not finish).

    ``rows``: typed sweep rows (``controller``, the metrics, ``status``, ``t_end``).
    """
    return {
        str(r["controller"]): SimpleNamespace(metrics={**r, "cause": r.get("message") or ""})
        for r in rows
    }


def _cell(claim: str, runs: Mapping[str, Any] | Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    if isinstance(runs, Mapping):
        c = check_claims([claim], runs)[0]
        nums = f" ({c['left']:.4g} vs {c['right']:.4g})" if c.get("left") is not None else ""
        return {"holds": c["holds"], "text": claim_verdict(c) + nums}
    judged = [check_claims([claim], sample)[0]["holds"] for sample in runs]
    known = [h for h in judged if h is not None]
    if not known:
        return {"holds": None, "text": f"not comparable (0 of {len(judged)} samples)"}
    held = sum(known)
    verdict = "holds" if 2 * held > len(known) else "does not hold"
    text = f"{verdict} ({held} of {len(known)} samples)"
    if len(known) < len(judged):
        text += f"; {len(judged) - len(known)} not comparable"
    return {"holds": 2 * held > len(known), "held": held, "judged": len(known), "text": text}


def claims_matrix(
    claims: Sequence[str],
    gains: Mapping[str, Mapping[str, Any] | Sequence[Mapping[str, Any]]],
) -> list[dict[str, Any]]:
    """Every claim under every reading (:func:`readings`) and every set of gains.

    ``claims``: the scenario's ``[report] claims``; ``gains``: label (``"default"``,
    ``"tuned"``, ...) -> the runs under those gains: controller -> run result (one set of
    runs), or a list of such mappings (one per sample: the cell then says on how many of
    the samples where it could be judged the claim holds, and calls it holding on a
    majority). Returns one item per (claim, reading): ``claim``, ``reading`` (its label),
    ``metric``, ``text`` (the re-read claim) and ``cells`` (label -> ``holds``: True, False
    or None for not comparable, and ``text``, the verdict with its numbers).
    """
    out = []
    for claim in claims:
        for metric, text in readings(claim):
            cells = {label: _cell(text, runs) for label, runs in gains.items()}
            out.append(
                {
                    "claim": claim,
                    "reading": READING_LABELS.get(metric, metric),
                    "metric": metric,
                    "text": text,
                    "cells": cells,
                }
            )
    return out


def matrix_table(matrix: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """The rows of the one table of :func:`claims_matrix`'s ``matrix``: claim, reading, then
    one column per set of gains (the header first)."""
    labels = list(matrix[0]["cells"]) if matrix else []
    rows = [
        ["claim", "reading", *(label if "gains" in label else f"{label} gains" for label in labels)]
    ]
    for item in matrix:
        rows.append([item["claim"], item["reading"], *(item["cells"][k]["text"] for k in labels)])
    return rows
