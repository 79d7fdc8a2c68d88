"""The summary, report and figures of a sweep (:mod:`mmctrl.studies.sweep`).

* Per controller: how many runs were ok, diverged, tipped (the MuJoCo plant's base tipped
  over) or failed, and the median and the 5-95 % band of each metric over its ok runs;
  the other runs are skipped (their metrics are not comparable) and the summary says how
  many (``skipped``).
* Per pair of controllers and metric (lower is better for every metric), over the
  samples where both ran ok: the fraction of samples where each is lower, the median
  paired difference ``A - B`` with a seeded bootstrap 95 % confidence interval, and the
  Wilcoxon signed-rank test's p-value (``scipy.stats.wilcoxon``), with a one-line
  verdict: "hsmnn has lower sse_position than ctc in 96% of 200 paired samples
  (Wilcoxon p = 3e-30; ...)". A difference is called only when p < 0.05.
* Figures (matplotlib, imported only here): per primary metric a box plot per controller with
  the runs as points; per varied key each metric against the value, one colour per
  controller (:func:`mmctrl.reports.palette.controller_colour`).
"""

from __future__ import annotations

import itertools
import json
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...outputs import atomic_path, atomic_write_text
from ...reports.document import (
    Block,
    Bullets,
    Figure,
    Heading,
    Paragraph,
    Table,
    render_html,
    render_markdown,
)
from ...reports.palette import controller_colour
from ...sim.metrics import PRIMARY
from .table import ACTUATOR, METRICS, is_invalid_draw

__all__ = [
    "ALPHA",
    "compare_paired",
    "key_label",
    "problem_line",
    "report_document",
    "report_opening",
    "summarize",
    "summary_lines",
    "figure_names",
    "write_figures",
    "write_report",
]

#: the significance level of the verdicts
ALPHA = 0.05
_METRICS = METRICS
#: metric -> its label with units (table headers and figure axes); the position error
#: mixes the platform's metres with the heading's and the joints' radians
_LABELS = {
    "sse_position": "SSE position [m² s, rad² s]",
    "sse_velocity": "SSE velocity [(m/s)² s, (rad/s)² s]",
    "effort": "effort [N m s]",
    "final_position_error": "final |p_e| [m, rad]",
    "sse_velocity_ref": "SSE velocity vs reference [(m/s)² s, (rad/s)² s]",
    "sse_position_base": "SSE position, platform only [m² s, rad² s]",
    "sse_total": "SSE position + velocity [SI]",
    "peak_tau_cmd": "peak tau_cmd [N m; N if prismatic]",
    "peak_tau": "peak tau [N m; N if prismatic]",
    "saturation": "saturation (most, fraction)",
}

#: scenario key patterns (fnmatch, first match wins) -> unit, for the axes of the varied keys
_KEY_UNITS = (
    ("duration", "s"),
    ("dt", "s"),
    ("uncertainty.*.time", "s"),
    ("uncertainty.*.link_mass.*", "kg"),
    ("uncertainty.*.link_inertia.*", "kg m²"),
    ("uncertainty.*.friction*", "N m s/rad"),
    ("uncertainty.*.disturbance*", "N m"),
    ("initial.pose.0", "m"),
    ("initial.pose.1", "m"),
    ("initial.pose.2", "deg"),
    ("initial.arms.*", "rad"),
    ("initial.velocity*", "m/s, rad/s"),
    ("reference.base.heading_deg", "deg"),
    ("reference.base.phase", "rad"),
    ("reference.base.speed", "m/s"),
    ("reference.base.period", "s"),
    ("reference.base.type", "-"),
    ("reference.base.*", "m"),
    ("reference.arms.*.frequency*", "rad/s"),
    ("reference.arms.*", "rad"),
    ("robot.*", "m"),
)


def key_label(key: str) -> str:
    """An axis label for a varied scenario key, with its unit; a controller parameter's
    unit is that of its law in SI (``controllers.hsmnn.k_v [SI]``)."""
    import fnmatch

    for pattern, unit in _KEY_UNITS:
        if fnmatch.fnmatchcase(key, pattern):
            return f"{key} [{unit}]"
    if key.startswith("controllers."):
        return f"{key} [SI]"
    return f"{key} [as in the scenario]"


def _finite(values: Sequence[float | None]) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    return arr[np.isfinite(arr)]


def _band(values: Sequence[float | None]) -> dict[str, Any]:
    arr = _finite(values)
    if arr.size == 0:
        return {"n": 0, "median": None, "p05": None, "p95": None}
    p05, med, p95 = np.percentile(arr, [5.0, 50.0, 95.0])
    return {"n": int(arr.size), "median": float(med), "p05": float(p05), "p95": float(p95)}


def _g(x: float) -> str:
    return f"{x:.3g}"


def compare_paired(
    a: str, b: str, metric: str, diffs: Sequence[float], *, seed: int = 0, n_boot: int = 2000
) -> dict[str, Any]:
    """The paired comparison of ``a`` and ``b`` on ``metric`` from ``diffs = A - B``.

    ``seed`` seeds the bootstrap of ``n_boot`` resamples.
    """
    d = _finite(diffs)
    n = int(d.size)
    out: dict[str, Any] = {"a": a, "b": b, "metric": metric, "n": n}
    if n == 0:
        # the keys of the comparison below, in its order, all None
        none = dict.fromkeys(
            ("a_lower", "b_lower", "median_difference", "ci95", "wilcoxon_p", "better")
        )
        out.update(none, verdict=f"{metric}: no sample where both {a} and {b} ran ok")
        return out
    a_lower, b_lower = float(np.mean(d < 0)), float(np.mean(d > 0))
    median = float(np.median(d))
    ci: list[float] | None = None
    if n >= 2:
        rng = np.random.default_rng(seed)
        boot = np.median(d[rng.integers(0, n, size=(n_boot, n))], axis=1)
        lo, hi = np.percentile(boot, [2.5, 97.5])
        ci = [float(lo), float(hi)]
    p: float | None = 1.0
    if np.any(d != 0):
        from scipy.stats import wilcoxon

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                p = float(wilcoxon(d).pvalue)
            except ValueError:
                p = None
        if p is not None and not math.isfinite(p):
            p = None
    if a_lower >= b_lower:
        lower, higher, frac, sign = a, b, a_lower, 1.0
    else:
        lower, higher, frac, sign = b, a, b_lower, -1.0
    med_text = f"median difference {lower} - {higher} = {_g(sign * median)}"
    if ci is not None:
        lo, hi = sorted((sign * ci[0], sign * ci[1]))
        med_text += f", 95% CI [{_g(lo)}, {_g(hi)}]"
    p_text = "Wilcoxon p n/a" if p is None else f"Wilcoxon p = {p:.2g}"
    if p is not None and p < ALPHA and frac > 0.5:
        better: str | None = lower
        verdict = (
            f"{lower} has lower {metric} than {higher} in {100 * frac:.0f}% of {n} paired "
            f"samples ({p_text}; {med_text})"
        )
    else:
        better = None
        verdict = (
            f"no significant difference in {metric} between {a} and {b}: {lower} lower in "
            f"{100 * frac:.0f}% of {n} paired samples ({p_text}; {med_text})"
        )
    out.update(
        a_lower=a_lower,
        b_lower=b_lower,
        median_difference=median,
        ci95=ci,
        wilcoxon_p=p,
        better=better,
        verdict=verdict,
    )
    return out


def summarize(rows: Sequence[Mapping[str, Any]], spec: Mapping[str, Any]) -> dict[str, Any]:
    """The summary of a sweep's typed rows (JSON-ready).

    ``rows``: typed rows; ``spec``: the sweep's spec (``sweep.json``).
    """
    names: list[str] = list(spec["controllers"])
    seed = int(spec.get("seed", 0))
    by: dict[str, list[Mapping[str, Any]]] = {name: [] for name in names}
    for row in rows:
        by.setdefault(str(row["controller"]), []).append(row)
    controllers: dict[str, Any] = {}
    for name in names:
        runs = by[name]
        ok = [r for r in runs if r["status"] == "ok"]
        walls = [r["wall_s"] for r in runs if r.get("wall_s") is not None]
        controllers[name] = {
            "runs": len(runs),
            "ok": len(ok),
            "diverged": sum(r["status"] == "diverged" for r in runs),
            "tipped": sum(r["status"] == "tipped" for r in runs),  # the MuJoCo plant
            "error": sum(r["status"] == "error" for r in runs),
            "invalid_draws": sum(is_invalid_draw(r) for r in runs),
            "skipped": len(runs) - len(ok),
            "wall_s_median": float(np.median(walls)) if walls else None,
            "metrics": {
                **{m: _band([r[m] for r in ok]) for m in _METRICS},
                # rows without actuator cells (made by hand): no band
                **{m: _band([r.get(m) for r in ok]) for m in ACTUATOR},
            },
            "saturated": _most_saturated(ok),
        }
    comparisons: list[dict[str, Any]] = []
    for a, b in itertools.combinations(names, 2):
        ok_a = {r["sample"]: r for r in by[a] if r["status"] == "ok"}
        ok_b = {r["sample"]: r for r in by[b] if r["status"] == "ok"}
        common = sorted(set(ok_a) & set(ok_b))
        for metric in _METRICS:
            diffs = [float(ok_a[s][metric]) - float(ok_b[s][metric]) for s in common]
            comparisons.append(compare_paired(a, b, metric, diffs, seed=seed))
    return {
        "scenario": spec.get("scenario"),
        "scenario_source": spec.get("scenario_source"),
        "samples": spec.get("samples"),
        "seed": seed,
        "vary": dict(spec.get("vary", {})),
        "duration": spec.get("duration"),
        "dt": spec.get("dt"),
        "overrides": dict(spec.get("overrides", {})),
        "controllers": controllers,
        "rows": len(rows),
        "expected_rows": int(spec.get("samples", 0)) * len(names),
        # runs refused because a drawn value was invalid, and the other error rows
        "invalid_draws": sum(c["invalid_draws"] for c in controllers.values()),
        "invalid_samples": len({r["sample"] for r in rows if is_invalid_draw(r)}),
        "failed": sum(c["error"] - c["invalid_draws"] for c in controllers.values()),
        "comparisons": comparisons,
    }


def _most_saturated(rows: Sequence[Mapping[str, Any]]) -> str:
    """The actuator most often the most saturated one over ``rows`` (``""``: no limits;
    ties: the first seen)."""
    names = [str(r.get("saturated") or "") for r in rows if r.get("saturation") is not None]
    names = [n for n in names if n]
    return max(dict.fromkeys(names), key=names.count) if names else ""


def _actuator_text(c: Mapping[str, Any]) -> str:
    """Median peak torques and saturation of a controller's summary, for the terminal."""
    m = c["metrics"]
    if "peak_tau" not in m:  # a summary written before the actuator columns
        return ""
    sat = m["saturation"]["median"]
    where = f" ({c['saturated']})" if c.get("saturated") else ""
    return (
        f", peak tau_cmd {_fmt(m['peak_tau_cmd']['median'])}, peak tau "
        f"{_fmt(m['peak_tau']['median'])}, saturation "
        f"{'no limits' if sat is None else _fmt(sat)}{where}"
    )


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


def _skipped(c: Mapping[str, Any]) -> str:
    skipped = c["diverged"] + c.get("tipped", 0) + c["error"]
    return f"{skipped} skipped (not comparable), " if skipped else ""


def summary_lines(summary: Mapping[str, Any]) -> list[str]:
    """A few lines for the terminal: per controller medians, then the verdicts.

    ``summary``: of :func:`summarize`. A last line counts the refused and failed runs, if any
    (:func:`problem_line`).
    """
    lines = []
    for name, c in summary["controllers"].items():
        m = c["metrics"]
        lines.append(
            f"{name:>6}: {c['ok']} ok, {c['diverged']} diverged, {c.get('tipped', 0)} tipped, "
            f"{c['error']} error; "
            f"{_skipped(c)}median SSE position {_fmt(m['sse_position']['median'])}, SSE velocity "
            f"{_fmt(m['sse_velocity']['median'])}, effort {_fmt(m['effort']['median'])}"
            f"{_actuator_text(c)}"
        )
    lines.extend(c["verdict"] for c in summary["comparisons"])
    problems = problem_line(summary)
    if problems:
        lines.append(problems)
    return lines


def problem_line(summary: Mapping[str, Any]) -> str:
    """One line on the runs refused (an invalid drawn value) or failed, ``""`` if none
    (``summary``: of :func:`summarize`; an older summary without the counts gives ``""``)."""
    invalid, failed = int(summary.get("invalid_draws") or 0), int(summary.get("failed") or 0)
    if not invalid and not failed:
        return ""
    parts = []
    n = summary.get("invalid_samples")
    samples = f" ({n} of {summary.get('samples')} samples)" if n else ""
    if invalid:
        parts.append(
            f"{invalid} run(s) refused{samples}: a drawn value was invalid for its key "
            "(runs.csv rows with status error and a message beginning 'invalid draw:'; "
            "narrow the distribution or use uniform bounds inside the valid range)"
        )
    if failed:
        parts.append(f"{failed} run(s) failed (status error; see their message in runs.csv)")
    return "; ".join(parts)


def _setup_lines(summary: Mapping[str, Any]) -> list[str]:
    """Duration, dt and the overrides of the sweep (older sweep folders may lack them)."""
    out = []
    if summary.get("duration") is not None:
        out.append(f"{summary['duration']:g} s at dt = {summary['dt']:g} s per run")
    return out


def _caption(name: str, summary: Mapping[str, Any]) -> str:
    stem = Path(name).stem
    if stem in _LABELS:
        return f"{_LABELS[stem]} per controller (box: quartiles and median; points: ok runs)"
    for key in summary.get("vary", {}):
        if stem == f"vs_{_safe(key)}":
            return f"the metrics against {key_label(key)}, one point per ok run"
    return stem


def report_opening(title: str, label: str, code: str, rest: str) -> list[Block]:
    """The first blocks of a study's report (sweep, tune): the heading ``title``, then one
    paragraph of ``label``, ``code`` (set as code) and ``rest``."""
    return [Heading(1, title), Paragraph([("", label), ("code", code), ("", rest)])]


def report_document(
    summary: Mapping[str, Any], out: Path, figures: Mapping[str, Path] | None = None
) -> list[Block]:
    """The sweep report as blocks (rendered to ``report.md`` and ``report.html``).

    ``summary``: of :func:`summarize`; ``out``: the sweep folder (figure links are relative
    to it); ``figures``: name -> PNG path.
    """
    setup = _setup_lines(summary)
    doc = report_opening(
        f"Sweep of {summary['scenario']}",
        "Scenario ",
        str(summary["scenario_source"]),
        f", {summary['samples']} samples (seed {summary['seed']}), "
        f"{summary['rows']} of {summary['expected_rows']} runs"
        + "".join(f"; {line}" for line in setup)
        + ".",
    )
    overrides = summary.get("overrides") or {}
    if overrides:
        doc += [
            Paragraph("Values fixed for every sample (--set, --duration):"),
            Bullets(
                [[("code", f"{k} = {json.dumps(v, default=str)}")] for k, v in overrides.items()]
            ),
        ]
    doc += [
        Paragraph("Varied values:"),
        Bullets(
            [[("code", key), ("", " ~ "), ("code", dist)] for key, dist in summary["vary"].items()]
        ),
        Heading(2, "Per controller"),
        Paragraph(
            "Median and 5-95 % band over the runs that stayed ok; diverged, tipped (the base "
            "tipped over on the MuJoCo plant) and failed runs are skipped (their metrics are "
            "not comparable): "
            + (
                ", ".join(
                    f"{name} {c['diverged'] + c.get('tipped', 0) + c['error']}"
                    for name, c in summary["controllers"].items()
                )
                or "none"
            )
            + " skipped."
        ),
    ]
    per = summary["controllers"]
    shown = [m for m in (*_METRICS, *ACTUATOR) if all(m in c["metrics"] for c in per.values())]
    table = [["controller", "ok", "diverged", "tipped", "error", *(_LABELS[m] for m in shown)]]
    for name, c in summary["controllers"].items():
        cells = []
        for m in shown:
            band = c["metrics"][m]
            cells.append(
                "-"
                if band["median"] is None
                else f"{band['median']:.4g} [{band['p05']:.3g}, {band['p95']:.3g}]"
            )
        if "saturation" in shown and c.get("saturated"):
            cells[shown.index("saturation")] += f" {c['saturated']}"
        counts = [str(c[k]) for k in ("ok", "diverged")] + [str(c.get("tipped", 0))]
        table.append([name, *counts, str(c["error"]), *cells])
    doc += [
        Table(table),
        Heading(2, "Paired comparisons"),
        Paragraph(
            "Over the samples where both ran ok; lower is better; a difference is called at "
            f"Wilcoxon p < {ALPHA:g}; the 95 % interval of the median difference is a bootstrap."
        ),
        Bullets([c["verdict"] for c in summary["comparisons"]] or ["one controller only"]),
    ]
    problems = problem_line(summary)
    if problems:
        doc[2:2] = [Heading(2, "Runs refused or failed"), Paragraph(problems + ".")]
    if figures:
        doc.append(Heading(2, "Figures"))
        for name, path in figures.items():
            rel = path.relative_to(out) if path.is_relative_to(out) else path
            doc.append(Figure(_caption(name, summary), path, rel.as_posix()))
    return doc


def write_report(
    summary: Mapping[str, Any], out: Path, figures: Mapping[str, Path] | None = None
) -> Path:
    """``out/report.md`` and ``out/report.html`` (figures embedded): the spec, the
    per-controller table, the verdicts, the figures; returns the Markdown file's path.

    ``summary``: of :func:`summarize`; ``figures``: name -> PNG path.
    """
    doc = report_document(summary, out, figures)
    atomic_write_text(out / "report.html", render_html(doc))
    path = out / "report.md"
    atomic_write_text(path, render_markdown(doc))
    return path


# ------------------------------------------------------------------ figures


def _log_scale(values: np.ndarray) -> bool:
    values = values[np.isfinite(values)]
    return bool(values.size and values.min() > 0 and values.max() / values.min() > 100.0)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def figure_names(spec: Mapping[str, Any]) -> list[str]:
    """The PNG files :func:`write_figures` writes for a sweep of ``spec`` (in its folder).

    ``spec``: the sweep's (:func:`~mmctrl.studies.sweep.spec.make_spec`; only its ``vary`` keys
    are read).
    """
    return [f"{metric}.png" for metric in PRIMARY] + [f"vs_{_safe(k)}.png" for k in spec["vary"]]


def write_figures(
    rows: Sequence[Mapping[str, Any]], spec: Mapping[str, Any], folder: Path
) -> dict[str, Path]:
    """Per primary metric a distribution figure, per varied key a metric-against-value figure.

    ``rows``: typed rows; ``spec``: the sweep's; ``folder``: where the PNG files go.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    names: list[str] = list(spec["controllers"])
    ok = [r for r in rows if r["status"] == "ok"]
    written: dict[str, Path] = {}
    jitter = np.random.default_rng(0)
    for metric in PRIMARY:  # the alternative readings are in the tables, not drawn
        fig, ax = plt.subplots(figsize=(1.6 + 1.4 * len(names), 4.2))
        data = [_finite([r[metric] for r in ok if r["controller"] == n]) for n in names]
        positions = [i + 1 for i, d in enumerate(data) if d.size]
        if positions:
            box = ax.boxplot(
                [d for d in data if d.size], positions=positions, widths=0.5, showfliers=False
            )
            for line in box["medians"]:
                line.set_color("k")
        for i, (name, d) in enumerate(zip(names, data)):
            x = i + 1 + jitter.uniform(-0.15, 0.15, d.size)
            ax.plot(x, d, "o", ms=3, alpha=0.6, color=controller_colour(name, i))
        ax.set_xticks(range(1, len(names) + 1), names)
        ax.set_xlabel("controller")
        ax.set_ylabel(_LABELS[metric])
        if _log_scale(np.concatenate(data) if data else np.array([])):
            ax.set_yscale("log")
        ax.set_title(f"{metric} over {spec['samples']} samples")
        ax.grid(alpha=0.3, axis="y")
        written[f"{metric}.png"] = _save(fig, folder / f"{metric}.png", plt)
    for key in spec["vary"]:
        fig, axes = plt.subplots(2, 2, figsize=(9.0, 7.0))
        numeric = all(isinstance(r[key], (int, float)) for r in ok)
        for ax, metric in zip(axes.ravel(), PRIMARY):
            values: list[float] = []
            for i, name in enumerate(names):
                mine = [r for r in ok if r["controller"] == name and r[metric] is not None]
                xs = [r[key] if numeric else str(r[key]) for r in mine]
                ys = [float(r[metric]) for r in mine]
                values += ys
                ax.plot(
                    xs, ys, "o", ms=3.5, alpha=0.7, color=controller_colour(name, i), label=name
                )
            ax.set_xlabel(key_label(key))
            ax.set_ylabel(_LABELS[metric])
            if _log_scale(np.asarray(values, dtype=float)):
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"Metrics against {key}")
        name = f"vs_{_safe(key)}.png"
        written[name] = _save(fig, folder / name, plt)
    return written


def _save(fig: Any, path: Path, plt: Any) -> Path:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path
