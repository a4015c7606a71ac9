"""``ReportContext``: what every report section reads, computed once before the sections run:
the coerced and normalised tables, the normalisation bounds, the kind of final agents shown, the
suites' score matrices, the outer grids' points and the fANOVA importances under way.

``load`` and the helpers below add their warnings and gaps to the ``Writer`` as they go.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import pandas as pd

from analysis import card, finals_kind, importance, sensitivity
from analysis import normalise as norm
from analysis.frames import coerce_evaluations, coerce_runs, coerce_trials
from analysis.names import AGGREGATE_SUITES, OUTER_METHODS, outer_with_data, suite_label
from analysis.scores import SuiteScores, all_suite_scores
from analysis.writer import Writer
from studies import paper_finals as PF


@dataclass(frozen=True)
class StartedImportances:
    """The baseline studies rebuilt in memory (per task) and their fANOVA importances, fitting in
    other processes while the other sections are made."""

    studies: dict[str, importance.Rebuilt]
    pending: importance.PendingImportances


@dataclass(frozen=True, eq=False)
class ReportContext:
    """The report's input, loaded and derived once.

    normalised: the runs of the kind shown (``kind``) with their normalised scores.
    bounds: the normalisation bounds per task (``normalise.bounds_table``).
    evaluations / trials: the coerced intermediate evaluations and Optuna trials.
    fallback: the paper's bounds stand in for tasks without sweep agents.
    reps / seed: bootstrap replications per estimate and the seed of every bootstrap and forest.
    suites: the non-empty score matrices per aggregated suite.
    grid_points: per outer method with grid runs, its grid points (``sensitivity.grid_points``).
    importances: the importances under way; None: the baseline section computes them itself.
    """

    normalised: pd.DataFrame
    bounds: pd.DataFrame
    evaluations: pd.DataFrame
    trials: pd.DataFrame
    kind: str
    fallback: bool
    reps: int
    seed: int
    provenance: card.Provenance | None
    suites: Mapping[str, SuiteScores] = field(default_factory=dict)
    grid_points: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    importances: StartedImportances | None = None


def load(
    w: Writer,
    runs: pd.DataFrame | None,
    evaluations: pd.DataFrame | None,
    trials: pd.DataFrame | None,
    reference_bounds: Mapping[str, tuple[float, float]] | None,
    finals_bounds: bool,
    finals: str,
    fallback_bounds: Mapping[str, tuple[float, float]] | None,
    reps: int,
    seed: int,
    provenance: card.Provenance | None,
) -> ReportContext:
    """The coerced tables of the kind of finals shown, their bounds and normalised scores (the
    arguments as ``analysis.report.write_report`` takes them); the derived fields left empty."""
    every = coerce_runs(runs)
    kind, notes = finals_kind.choose(every, finals)
    w.notes.extend(notes)
    shown = finals_kind.only(every, kind)
    evals = coerce_evaluations(evaluations)
    if not len(shown):
        w.missing.append("no runs at all: the database is empty")
    elif kind == PF.PAPER and not (shown["phase"] == "final").any():
        w.missing.append(
            "no paper-row final agents in this storage (`sweeper final --task TASK --hparams paper`)"
        )
    fallback = None if reference_bounds is not None else fallback_bounds
    bounds = (
        norm.finals_bounds_table(shown, evals)
        if finals_bounds
        else norm.bounds_table(shown, reference_bounds, fallback)
    )
    return ReportContext(
        normalised=norm.normalise(shown, bounds),
        bounds=bounds,
        evaluations=evals,
        trials=coerce_trials(trials),
        kind=kind,
        fallback=(
            not finals_bounds
            and fallback is not None
            and bool((bounds["source"] == norm.REFERENCE).any())
        ),
        reps=reps,
        seed=seed,
        provenance=provenance,
    )


def start_importances(trials: pd.DataFrame, seed: int) -> StartedImportances:
    """Rebuild the baseline studies and start their fANOVA fits (the costliest step) elsewhere."""
    studies = importance.rebuild_baseline_studies(trials)
    return StartedImportances(studies, importance.PendingImportances(studies, seed))


def present_suites(rn: pd.DataFrame) -> list[str]:
    """The aggregated suites with any run in the storage: the only ones whose gaps are "missing"."""
    present = set(rn["suite"].dropna())
    return [s for s in AGGREGATE_SUITES if s in present]


def outer(rn: pd.DataFrame) -> tuple[str, ...]:
    """The outer methods compared: the protocol's, and the opt-in ones with runs (``outer_with_data``)."""
    return outer_with_data(rn["method"].dropna().unique())


def suite_scores(w: Writer, rn: pd.DataFrame) -> dict[str, SuiteScores]:
    """The score matrices of the suites with final agents; their gaps and warnings go to ``w``."""
    suites = all_suite_scores(
        rn, present_suites(rn), extra=[m for m in outer(rn) if m not in OUTER_METHODS]
    )
    for ss in suites.values():
        w.missing.extend(ss.missing)
        w.notes.extend(ss.notes)
        if not ss.empty and len(ss.tasks) == 1:
            w.notes.append(
                f"{suite_label(ss.suite)}: aggregates over a single task ({ss.tasks[0]})"
            )
    return {s: ss for s, ss in suites.items() if not ss.empty}


def grid_points(rn: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Per outer method with grid runs, its grid points: the sensitivity plots draw them and the
    hyperparameter tables take their optima."""
    points = {method: sensitivity.grid_points(rn, method) for method in outer(rn)}
    return {method: pts for method, pts in points.items() if len(pts)}
