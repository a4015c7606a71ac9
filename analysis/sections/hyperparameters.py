"""The hyperparameters' section: the frozen base PPO hyperparameters per task and the optimal grid
point per task and outer method (from ``ctx.grid_points``)."""

from __future__ import annotations

from analysis import tables
from analysis.context import ReportContext
from analysis.writer import Writer
from studies import paper_finals as PF


def build(ctx: ReportContext, w: Writer) -> None:
    rn = ctx.normalised
    sec = w.section("Hyperparameters")
    base, notes = tables.base_hyperparameters(rn, ctx.trials)
    w.notes.extend(notes)
    if not len(base):
        w.missing.append("no outer grids and no baseline sweep runs: no base hyperparameters")
    shown = [c for c in ["task", "suite", *tables.BASE_NAMES, "source"] if c in base.columns]
    w.table(
        sec,
        "base_hyperparameters",
        base,
        "Frozen base PPO hyperparameters per task (those of the outer "
        "grids, or of the best of the first 500 baseline trials while there are no grids); the CSV has "
        "every recorded setting.",
        markdown=tables.markdown_table(base[shown]),
        show=base[shown],
        title="Frozen base PPO hyperparameters per task",
    )
    optimal = tables.optimal_outer(ctx.grid_points, tables.base_values(rn))
    if ctx.kind == PF.TUNED:  # paper-row finals do not use the grids' optima, by design
        w.notes.extend(tables.final_configuration_notes(rn, optimal))
    w.table(
        sec,
        "outer_hyperparameters",
        optimal,
        "Optimal grid point per task and outer method: the best "
        "trial value (mean final return of the point's seeds, what `sweeper final` selects by); "
        "improvement_pct against the base's value in the baseline sweep; effective_lr = σ / (1 - μ) for "
        "Nesterov; n_diverged seeds diverged during training (scored by their best earlier parameters).",
        markdown=tables.outer_markdown(optimal) + "\n" + tables.markdown_table(optimal),
        title="Optimal grid point per task and outer method",
    )
