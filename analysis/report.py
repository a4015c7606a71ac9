"""``write_report``: every table and figure of the paper's section 5 and appendices, plus an
offline ``index.html`` that shows them all.

Partial data (no grids yet, a suite with one task, a method without finals, an empty database)
yields what can be computed and a list of what is missing (of a suite only if the storage has
runs of it: a cartpole-only storage lacks nothing of Brax); ``write_report`` never raises. Each
section (``analysis.sections``) runs on its own: should one fail unexpectedly, its error is listed
in ``missing`` and the other sections are still written.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import pandas as pd

from analysis import card, context, finals_kind, page
from analysis.context import ReportContext
from analysis.scores import SuiteScores
from analysis.sections import SECTIONS
from analysis.sections.baseline import failed_trial_notes as _failed_trial_notes
from analysis.writer import FIGURES_DIR, Writer, inside, replace_file, slug
from studies import paper_finals as PF

__all__ = [
    "FIGURES_DIR",
    "ReportSummary",
    "_failed_trial_notes",
    "inside",
    "replace_file",
    "slug",
    "write_report",
]


@dataclass(frozen=True)
class ReportSummary:
    """What ``write_report`` wrote.

    figures / tables: paths of the PNG figures and of the CSV / markdown tables.
    missing: human-readable messages on what could not be computed and why.
    notes: warnings and decisions the reader should know (diverged agents counted as 0,
      degenerate bounds, seed truncation, ...).
    index: the HTML page showing everything.
    """

    out_dir: Path
    index: Path
    figures: tuple[Path, ...]
    tables: tuple[Path, ...]
    missing: tuple[str, ...]
    notes: tuple[str, ...]
    finals: str = (
        "tuned"  # the kind of final agents shown: 'tuned' | 'paper' (analysis.finals_kind)
    )


def write_report(
    runs: pd.DataFrame | None,
    evaluations: pd.DataFrame | None,
    trials: pd.DataFrame | None,
    out_dir: str | Path,
    reference_bounds: Mapping[str, tuple[float, float]] | None = None,
    reps: int = 2000,
    seed: int = 0,
    provenance: card.Provenance | None = None,
    finals_bounds: bool = False,
    finals: str = finals_kind.AUTO,
    fallback_bounds: Mapping[str, tuple[float, float]] | None = None,
) -> ReportSummary:
    """Write the full report into ``out_dir`` and return what was written.

    Files (tables at the top level, figures under ``figures/``):
      index.html                      every figure and table with a caption (offline, no JS/CSS links);
                                      per section its figures first, then its tables, folded
      reproducibility.csv / .md       the reproducibility card (analysis.card): one row per checklist item
      reproducibility_tasks.csv / .md the same items per task (and per task and method)
      wall_time.csv / .md             per task and phase: agents, summed wall seconds, batches
      bounds.csv / .md                normalisation min/max per task and their source
      diverged_finals.csv / .md       final agents per suite and method, how many diverged / failed
      metrics.csv / .md               suite, method, metric, point, lower, upper (95% CIs)
      task_finals.csv / .md           per task (the sanity suite's too) and method: final agents, IQM and
                                      mean of their returns with 95% CIs, raw and normalised
      performance_profiles.csv, sample_efficiency.csv   the data behind those figures
      sensitivity_{method}.csv        per task and grid point: mean, sem, seeds, diverged
      base_hyperparameters.csv / .md  frozen base PPO hyperparameters per task
      outer_hyperparameters.csv / .md optimal grid point per task and outer method
      baseline_sweep.csv              baseline trial values in trial order
      baseline_importances.csv / .md  fANOVA hyperparameter importances per task (long CSV; wide markdown)
      coopt_history.csv               with co-optimisation studies: per task the baseline's and each
                                      co-optimisation's completed trials, best value so far
      coopt_improvement.csv / .md     P(co-optimised finals > frozen-base finals of the method) per task
      figures/aggregates.png, probability_of_improvement.png, task_finals_{suite}.png, performance_profiles.png,
        sample_efficiency.png, sensitivity_{method}.png (suite level),
        sensitivity_{method}_{suite}.png (per task), baseline_sweep_{suite}.png,
        baseline_history_{task}.png (Optuna's optimisation history, freeze marked),
        baseline_importance_{task}.png (Optuna's importance plot), final_curves_{suite}.png,
        coopt_history_{task}.png and coopt_improvement.png (only with co-optimisation studies)

    reps: bootstrap replications per estimate; seed: fixes every bootstrap and the fANOVA forests.
    provenance: what the storage records besides the tables (the studies' attributes, the workers'
      hosts) and the software versions, for the reproducibility card; None: only what the tables
      hold, with the versions installed here.
    finals_bounds: normalise over the final agents' returns and evaluations
      (``normalise.finals_bounds_table``: marl-eval's bounds for ``sweeper export --format
      marl-eval``) instead of every agent's final return; ``reference_bounds`` is then ignored.
    finals: the kind of final agents shown (``analysis.finals_kind.CHOICES``: auto, tuned, paper);
      the other kind's are left out of every section (a note says they are there), so the two
      never share an aggregate, and the report says which kind it shows.
    fallback_bounds: published bounds (``studies.reference.NORMALISATION_BOUNDS``) for the tasks
      without sweep agents to compute their own (a storage of paper-row finals), said so in the
      figures' titles and the bounds' description; ignored with ``reference_bounds`` or
      ``finals_bounds``.
    """
    out = Path(out_dir)
    w = Writer(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / FIGURES_DIR).mkdir(exist_ok=True)
    except OSError as exc:
        return ReportSummary(out, out / "index.html", (), (), (f"cannot create {out}: {exc}",), ())
    loaded = w.compute(
        "input tables",
        lambda: context.load(
            w,
            runs,
            evaluations,
            trials,
            reference_bounds,
            finals_bounds,
            finals,
            fallback_bounds,
            reps,
            seed,
            provenance,
        ),
        None,
    )
    if loaded is None:
        page.write_index(w, reps, seed, PF.TUNED)
        return _summary(w, PF.TUNED)
    base: ReportContext = loaded
    importances = w.compute(  # fANOVA, the costliest step, fits in other processes meanwhile
        "hyperparameter importances",
        lambda: context.start_importances(base.trials, seed),
        None,
    )
    suites: dict[str, SuiteScores] = w.compute(
        "score matrices", lambda: context.suite_scores(w, base.normalised), {}
    )
    points: dict[str, pd.DataFrame] = w.compute(
        "sensitivity plots", lambda: context.grid_points(base.normalised), {}
    )
    ctx = replace(base, suites=suites, grid_points=points, importances=importances)
    for step in SECTIONS:
        w.run(step.name, partial(step.build, ctx, w))
    page.write_index(w, reps, seed, ctx.kind)
    return _summary(w, ctx.kind)


def _summary(w: Writer, kind: str) -> ReportSummary:
    return ReportSummary(
        w.out_dir,
        w.out_dir / "index.html",
        tuple(w.figures),
        tuple(w.tables),
        tuple(w.missing),
        tuple(w.notes),
        kind,
    )
