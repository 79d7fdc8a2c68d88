"""The built-in fair study ``paper-fair`` (``mmctrl tune --study paper-fair --out DIR``).

For each plant of ``plants`` and each of the paper's cases (:data:`STUDIES`: Case A with the
controllers of its claims, HSMNN and BSC; Case B with CTC, NN, SMNN and HSMNN), every
controller is tuned by the same procedure with the same budget
(:func:`mmctrl.studies.tune.run_tune`: ``trials`` TPE trials, each the mean :data:`OBJECTIVE` over
the same ``train`` randomised samples), then judged on ``test`` fresh held-out samples none was
tuned on:

* tuned against shipped gains, per controller (the tuning's paired comparison);
* between controllers, tuned and default, per metric (the held-out sweeps' paired
  comparisons: win fraction, Wilcoxon p-value, bootstrap interval of the median
  difference);
* the claims x reading x gains table (:mod:`mmctrl.reports.claims`) on the scenario as shipped
  (default and tuned gains) and on the held-out samples (on how many each claim holds).

Randomised (:data:`STUDIES` ``vary``): the initial errors (the initial pose), the sizes of
the uncertainty (the added masses and inertias) and, in Case B, the initial velocity
``eta(0)``, which the paper does not state (the shipped scenario starts at rest).

The objective is ``sse_position + sse_velocity`` (the metric ``sse_total``): the paper's
claims are on both SSEs, and an objective on one alone lets a tuning buy it with the other
(Case B's HSMNN k_v study: tighter velocity tracking, larger position SSE). It is the same
sum for every controller, unweighted: a per-controller normalisation (each by its own
default) would make the objectives incomparable between controllers. Effort is not in it:
it is reported, and the Case A effort claim is judged on it.

A plant other than ``"reduced"`` sets the scenario override ``plant.engine`` to it; the
reduced plant leaves the scenarios as shipped. Files: ``DIR/PLANT/CASE/`` holds each case's
tuning (:func:`mmctrl.studies.tune.run_tune`'s files, the held-out sweeps included), ``DIR`` the
combined ``report.md``, ``report.html`` and ``summary.json``. Resumable: the same command
again resumes each tuning where it stopped.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import MmctrlError

__all__ = ["OBJECTIVE", "PLANTS", "STUDIES", "FairError", "run_fair_study"]

#: the objective every controller is tuned on (module docstring)
OBJECTIVE = "sse_position + sse_velocity"

#: case -> the controllers compared and the randomisation of the samples (``--vary``)
STUDIES: dict[str, dict[str, Any]] = {
    "case-a": {
        "controllers": ["hsmnn", "bsc"],
        "vary": {
            "initial.pose.0": "uniform(-6.5, -4.5)",  # shipped -5.5 m
            "initial.pose.1": "uniform(-5.5, -3.5)",  # shipped -4.5 m
            "initial.pose.2": "uniform(0, 40)",  # shipped 20 deg
            "uncertainty.0.link_mass.base_link": "uniform(25, 75)",  # shipped 50 kg
            "uncertainty.0.link_mass.right_arm_link2": "uniform(10, 30)",  # shipped 20 kg
            "uncertainty.0.link_mass.left_arm_link2": "uniform(10, 30)",  # shipped 20 kg
        },
    },
    "case-b": {
        "controllers": ["ctc", "nn", "smnn", "hsmnn"],
        "vary": {
            "initial.pose.0": "uniform(1.8, 2.2)",  # shipped 2 m
            "initial.pose.1": "uniform(0.8, 1.2)",  # shipped 1 m
            "initial.pose.2": "uniform(16.56, 36.56)",  # shipped 26.56 deg
            "initial.velocity.0": "uniform(0, 0.5)",  # shipped 0 m/s (not in the paper)
            "initial.velocity.1": "uniform(-0.5, 0.5)",  # shipped 0 rad/s (not in the paper)
            "uncertainty.0.link_mass.base_link": "uniform(15, 45)",  # shipped 30 kg
            "uncertainty.0.link_inertia.base_link": "uniform(15, 45)",  # shipped 30 kg m^2
        },
    },
}

#: the plants the study runs on by default (``mmctrl tune --study paper-fair --plant P``: one)
PLANTS = ("reduced", "mujoco")
#: the metrics whose between-controller comparisons the combined report lists
_COMPARED = ("sse_total", "sse_position", "sse_velocity", "effort")


class FairError(MmctrlError, ValueError):
    """A fair study that cannot run (an unknown study or plant, bad sizes)."""


def _scenario(case: str, plant: str, duration: float | None) -> Any:
    from .scenario import load_scenario

    scenario = load_scenario(case)
    if duration is not None:
        scenario = scenario.with_value("duration", duration, origin="--duration")
    if plant != "reduced":
        scenario = scenario.with_value(
            "plant.engine", plant, origin=f"--study paper-fair plant {plant!r} (plant.engine)"
        )
    return scenario


def run_fair_study(
    out: str | os.PathLike[str],
    *,
    trials: int = 50,
    train: int = 8,
    test: int = 32,
    duration: float | None = None,
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    plants: Sequence[str] = PLANTS,
    cases: Sequence[str] = tuple(STUDIES),
    progress: Callable[[str, int, str], None] | None = None,
    figures: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Run the ``paper-fair`` study (module docstring) into ``out``; returns its summary.

    ``trials``, ``train``, ``test``: the budget, the same for every controller (defaults
    50, 8, 32); ``duration``: override every case's horizon [s] (None: as shipped);
    ``seed``: of the samples and samplers; ``workers`` / ``scheduler``: as
    :func:`mmctrl.studies.tune.run_tune`; ``plants``: the plants to run on (``"reduced"``, or a
    ``plant.engine`` value); ``cases``: a subset of :data:`STUDIES`; ``progress``: as
    ``run_tune``'s (the controller named ``CASE/NAME``); ``figures``: the tuning curves;
    ``force``: overwrite files in ``out`` (and the cases' folders) that mmctrl did not write
    (:class:`mmctrl.outputs.OutputFolder`).
    """
    from ..outputs import OutputFolder, check_folder
    from .tune import tune_outputs

    if test < 1:
        raise FairError(f"--test must be an integer >= 1 for the fair study, got {test!r}")
    unknown = [c for c in cases if c not in STUDIES]
    if unknown or not cases:
        raise FairError(f"--study paper-fair: unknown case {unknown[:1]}; cases: {list(STUDIES)}")
    if not plants or len(set(plants)) != len(plants):
        raise FairError(f"--study paper-fair: plants must be distinct names, got {list(plants)}")
    root = Path(out)
    with OutputFolder(root, force=force) as folder:
        folder.plan(["summary.json", "report.md", "report.html"])
        for plant in plants:  # every case's files, before the first case runs
            for case in cases:
                for sub, files in tune_outputs(figures, test).items():
                    where = folder.subfolder("/".join(p for p in (plant, case, sub) if p))
                    check_folder(where, files, force=force)
        folder.claim()
        summary = _run_cases(
            root,
            trials,
            train,
            test,
            duration,
            seed,
            workers,
            scheduler,
            plants,
            cases,
            progress,
            figures,
            force,
        )
        merged = {**_earlier_plants(root, summary), **summary["plants"]}
        summary["plants"] = {p: merged[p] for p in sorted(merged, key=_plant_order)}
        folder.begin()
        for path in _write(root, summary):
            folder.wrote(path)
        folder.finish()
    return summary


def _run_cases(
    root: Path,
    trials: int,
    train: int,
    test: int,
    duration: float | None,
    seed: int,
    workers: int,
    scheduler: str | None,
    plants: Sequence[str],
    cases: Sequence[str],
    progress: Callable[[str, int, str], None] | None,
    figures: bool,
    force: bool,
) -> dict[str, Any]:
    """Tune and judge every case on every plant (:func:`run_fair_study`'s arguments)."""
    from .tune import run_tune

    summary: dict[str, Any] = {
        "study": "paper-fair",
        "objective": OBJECTIVE,
        "budget": {"trials": trials, "train": train, "test": test, "seed": seed},
        "duration": duration,
        "plants": {},
    }
    for plant in plants:
        cases_out: dict[str, Any] = {}
        for case in cases:
            spec = STUDIES[case]
            scenario = _scenario(case, plant, duration)
            where = root / plant / case

            def tell(name: str, trial: int, best: str, case: str = case) -> None:
                if progress is not None:
                    progress(f"{case}/{name}", trial, best)

            tuned = run_tune(
                scenario,
                spec["controllers"],
                trials,
                OBJECTIVE,
                out=where,
                vary=spec["vary"],
                train=train,
                seed=seed,
                workers=workers,
                scheduler=scheduler,
                progress=tell,
                figures=figures,
                test=test,
                force=force,
            )
            cases_out[case] = _case_summary(scenario, spec, tuned, where)
        summary["plants"][plant] = cases_out
    return summary


def _plant_order(plant: str) -> int:
    return PLANTS.index(plant) if plant in PLANTS else len(PLANTS)


def _earlier_plants(root: Path, summary: Mapping[str, Any]) -> dict[str, Any]:
    """The plants of an earlier run of the same study (the same budget, horizon and
    objective) into ``root`` that this one did not run, so the combined report keeps them;
    ``{}`` when there is none or it differs."""
    from ..outputs import read_regular

    raw = read_regular(root / "summary.json", follow=False)  # a link or FIFO: refused
    try:
        earlier = json.loads(b"" if raw is None else raw)
    except ValueError:
        return {}
    same = ("study", "objective", "budget", "duration")
    if not isinstance(earlier, dict) or any(earlier.get(k) != summary[k] for k in same):
        return {}
    plants = earlier.get("plants")
    if not isinstance(plants, dict):
        return {}
    return {
        p: c
        for p, c in plants.items()
        if p in PLANTS and p not in summary["plants"] and _counts_failed_runs(c)
    }


def _counts_failed_runs(cases: Any) -> bool:
    """Whether an earlier plant's cases count their failed runs (a summary written before
    failed runs were ranked last scored each 1e9 instead, which the report cannot show)."""
    try:
        return all(
            "best_failed_runs" in t and "tuned_failed_runs" in c["tuned_vs_default"][n]
            for c in cases.values()
            for n, t in c["tuning"].items()
        )
    except (AttributeError, KeyError, TypeError):
        return False


def _case_summary(scenario: Any, spec: Mapping[str, Any], tuned: Any, where: Path) -> dict:
    """One case's results: the tuning, the held-out comparisons, the claims matrix."""
    from ..outputs import read_regular
    from ..reports.claims import claims_matrix, row_results
    from .experiment import run_scenario
    from .sweep.spec import read_table
    from .tune import apply_gains

    names = list(spec["controllers"])
    best = {n: c["best_params"] for n, c in tuned.summary["controllers"].items()}
    between: dict[str, list[dict[str, Any]]] = {}
    samples: dict[str, list[dict[str, Any]]] = {}
    for label in ("tuned", "default"):
        folder = where / f"heldout-{label}"
        raw = read_regular(folder / "summary.json", follow=False)
        if raw is None:
            raise FairError(f"{folder / 'summary.json'}: missing; run the study again")
        sweep = json.loads(raw)
        between[label] = [c for c in sweep["comparisons"] if c["metric"] in _COMPARED]
        rows = read_table(folder)
        by: dict[int, list[dict[str, Any]]] = {}
        for row in rows:
            by.setdefault(int(row["sample"]), []).append(row)
        samples[label] = [row_results(by[k]) for k in sorted(by)]
    default_runs = run_scenario(scenario, names)
    tuned_runs = run_scenario(apply_gains(scenario, best), names)
    claims = scenario.table.get("report", {}).get("claims", [])
    matrix = claims_matrix(
        claims,
        {
            "default": default_runs,
            "tuned": tuned_runs,
            "default gains, held out": samples["default"],
            "tuned gains, held out": samples["tuned"],
        },
    )
    return {
        "scenario": scenario.name,
        "controllers": names,
        "vary": dict(spec["vary"]),
        "tuning": tuned.summary["controllers"],
        "tuned_vs_default": tuned.summary["heldout"]["controllers"],
        "between_controllers": between,
        "claims": matrix,
        "folder": where.as_posix(),
    }


def _write(root: Path, summary: Mapping[str, Any]) -> list[Path]:
    from ..outputs import atomic_write_text, json_text
    from ..reports.claims import matrix_table
    from ..reports.document import (
        Block,
        Bullets,
        Heading,
        Paragraph,
        Table,
        render_html,
        render_markdown,
    )
    from .tune import objective_text

    budget = summary["budget"]
    train, test = int(budget["train"]), int(budget["test"])
    doc: list[Block] = [
        Heading(1, "Fair study: paper-fair"),
        Paragraph(
            f"Every controller tuned with the same budget: {budget['trials']} trials of a seeded "
            f"TPE search, each the mean of the objective {summary['objective']} over the same "
            f"{budget['train']} randomised training samples; then compared on "
            f"{budget['test']} held-out samples none was tuned on (seed {budget['seed']}; "
            "a run that diverged, tipped over or failed has no objective: the means are over "
            "the finished runs, with the failed ones counted beside them, and a tuning ranks "
            "a trial with a failed run after every trial whose runs all finished). Horizon: "
            + (f"{summary['duration']:g} s (overridden)" if summary["duration"] else "as shipped")
            + "."
        ),
    ]
    for plant, cases in summary["plants"].items():
        doc.append(Heading(2, f"Plant: {plant}"))
        for case, c in cases.items():
            doc += [
                Heading(3, f"{case}: {', '.join(c['controllers'])}"),
                Paragraph(
                    "Randomised: "
                    + "; ".join(f"{k} ~ {v}" for k, v in c["vary"].items())
                    + f". Files: {c['folder']}."
                ),
                Table(
                    [
                        [
                            "controller",
                            "trials",
                            "train: default",
                            "train: tuned",
                            "held out: default",
                            "held out: tuned",
                            "tuned against default",
                        ]
                    ]
                    + [
                        [
                            name,
                            str(t["trials"]),
                            objective_text(
                                t["default_objective"], t["default_failed_runs"], train, 4
                            ),
                            objective_text(t["best_objective"], t["best_failed_runs"], train, 4),
                            objective_text(
                                held[name]["default_objective"],
                                held[name]["default_failed_runs"],
                                test,
                                4,
                            ),
                            objective_text(
                                held[name]["tuned_objective"],
                                held[name]["tuned_failed_runs"],
                                test,
                                4,
                            ),
                            str(held[name]["comparison"]["verdict"]),
                        ]
                        for held in [c["tuned_vs_default"]]
                        for name, t in c["tuning"].items()
                    ]
                ),
            ]
            for label in ("tuned", "default"):
                verdicts = [v["verdict"] for v in c["between_controllers"][label]]
                doc += [
                    Paragraph(f"Between controllers, {label} gains, on the held-out samples:"),
                    Bullets(verdicts or ["one controller only"]),
                ]
            if c["claims"]:
                doc += [
                    Paragraph(
                        "The claims under every reading: on the scenario as shipped with the "
                        "default and the tuned gains, and on the held-out samples (on how many "
                        "the claim holds)."
                    ),
                    Table(matrix_table(c["claims"])),
                ]
    return [
        atomic_write_text(root / "summary.json", json_text(summary)),
        atomic_write_text(root / "report.md", render_markdown(doc)),
        atomic_write_text(root / "report.html", render_html(doc)),
    ]
