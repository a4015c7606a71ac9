"""The normalisation bounds' section: the bounds per task and their source, and the diverged and
unscored final agents per suite and method (with a note for each)."""

from __future__ import annotations

from analysis import normalise as norm
from analysis import tables
from analysis.context import ReportContext
from analysis.names import method_label, suite_label
from analysis.writer import Writer


def build(ctx: ReportContext, w: Writer) -> None:
    rn, bounds = ctx.normalised, ctx.bounds
    sec = w.section("Normalisation bounds", norm.describe_bounds(bounds, ctx.fallback))
    w.notes.extend(norm.bounds_warnings(bounds, rn))
    w.table(
        sec,
        "bounds",
        bounds,
        "Min/max final return per task used for normalisation "
        "(source: 'observed' over num_agents sweep and final agents, or 'reference': the paper's table).",
        title="Normalisation bounds per task",
        markdown=norm.describe_bounds(bounds, ctx.fallback)
        + "\n\n"
        + tables.markdown_table(bounds, floatfmt="{:.6g}"),
    )
    diverged = norm.diverged_finals(rn)
    for row in diverged.itertuples(index=False):
        label = f"{suite_label(row.suite)} / {method_label(row.method)}"
        if row.unscored:
            w.notes.append(
                f"{label}: {row.unscored} of {row.agents} final agents never had a finite evaluation; "
                "each counts as its task's minimum (score 0)"
            )
        if row.diverged:
            w.notes.append(
                f"{label}: {row.diverged} of {row.agents} final agents diverged during training; each "
                "is scored by its best finite evaluated parameters"
            )
        if row.failed:
            w.notes.append(f"{label}: {row.failed} final runs failed and are left out")
    total = int(diverged["unscored"].sum()) if len(diverged) else 0
    w.table(
        sec,
        "diverged_finals",
        diverged,
        "Final agents per suite and method: diverged = its training became NaN/inf at some point (it is "
        'scored by its best finite evaluated parameters, the paper\'s "best policy identified"); unscored = '
        f"it never had a finite evaluation, and counts as its task's minimum (normalised 0) in every "
        f"aggregate ({total} in all). Failed runs are left out.",
        markdown=tables.markdown_table(diverged),
        title="Diverged and unscored final agents",
    )
