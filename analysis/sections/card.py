"""The reproducibility card's section: the checklist over every task, per task and method, and
the wall time per task and phase (``analysis.card``)."""

from __future__ import annotations

from analysis import card, tables
from analysis.context import ReportContext
from analysis.writer import Writer


def build(ctx: ReportContext, w: Writer) -> None:
    prov = (
        ctx.provenance
        if ctx.provenance is not None
        else card.Provenance(versions=card.installed_versions())
    )
    c = card.reproducibility_card(ctx.normalised, ctx.trials, prov)
    sec = w.section(
        "Reproducibility card",
        f"After the reporting checklist of {card.CITATION}: what was searched "
        "and how, the budgets, the tuning and test seeds, what was selected, where and for how long it ran. "
        "Every value comes from the storage (the studies' recorded attributes, the runs, the workers); what "
        f'it does not record says "{card.NOT_RECORDED}". Software versions are those installed when the '
        "report was made, unless a study recorded its own.",
    )
    w.table(
        sec,
        "reproducibility",
        c.overview,
        "One row per checklist item over every task.",
        markdown=tables.markdown_table(c.overview),
        title="The checklist, over every task",
        unfolded=True,
    )
    w.table(
        sec,
        "reproducibility_tasks",
        c.per_task,
        "The same items per task (scope: task, or task / method).",
        markdown=tables.markdown_table(c.per_task),
        title="Per task and method",
    )
    w.table(
        sec,
        "wall_time",
        c.wall,
        "Agents of one batch train together and each carries the batch's wall time: "
        "agent_seconds sums them per agent, batch_seconds once per batch (told apart by study, created_at and "
        "wall_seconds).",
        markdown=tables.markdown_table(c.wall, floatfmt="{:.1f}"),
        title="Wall time per task and phase",
    )
