"""The per-task finals, in the aggregate section: each method's final agents per task (the sanity
suite's too), IQM and mean of their returns with 95% CIs, raw and normalised, and each outer
method's probability of improvement over the baseline on the task."""

from __future__ import annotations

from functools import partial

from analysis import plots, stats, tables, task_improvement
from analysis.context import ReportContext, present_suites
from analysis.names import ordered_suites, suite_label
from analysis.sections import aggregate
from analysis.sections.common import count
from analysis.writer import Writer
from studies import paper_finals as PF


def build(ctx: ReportContext, w: Writer) -> None:
    rn = ctx.normalised
    sec = w.section(aggregate.TITLE)
    table = stats.task_finals(rn, ctx.bounds, reps=ctx.reps, seed=ctx.seed)
    if not len(table):
        if len(rn):
            how = "--task TASK --hparams paper" if ctx.kind == PF.PAPER else "--task TASK"
            w.missing.append(
                f"no final agents of any task: no per-task finals (`sweeper final {how}`)"
            )
        return
    for suite in ordered_suites(table["suite"]):
        tasks = table.loc[table["suite"] == suite, "task"].nunique()
        w.figure(
            sec,
            f"task_finals_{suite}.png",
            f"{suite_label(suite)}: IQM of each method's final agents' raw "
            "returns per task (one panel per task, its own scale); bars are 95% CIs, ticks the point estimates "
            "(rliable's plot_interval_estimates).",
            partial(
                plots.plot_task_finals,
                table,
                suite,
                f"{PF.KIND_LABELS[ctx.kind].capitalize()} final agents per task, "
                f"{suite_label(suite)}: {count(tasks, 'task')}",
            ),
        )
    wide = tables.task_finals_wide(table)
    w.table(
        sec,
        "task_finals",
        table,
        "Per task and method, its final agents (failed runs left out; an unscored "
        "one counts as the task's minimum): IQM and mean of their final returns with 95% stratified-bootstrap "
        "CIs, raw and normalised by the task's bounds. The CSV is long: suite, task, method, agents, unscored, "
        "scale (raw | normalised), metric (iqm | mean), point, lower, upper.",
        markdown=tables.task_finals_markdown(table),
        show=wide,
        title="Final agents per task and method",
        unfolded=not present_suites(rn),
    )
    improvements = task_improvement.task_improvements(rn, ctx.bounds, reps=ctx.reps, seed=ctx.seed)
    if len(improvements):
        w.table(
            sec,
            "task_improvement",
            improvements,
            "Per task, each method's probability of improvement over the baseline on that task's "
            "final agents alone: P(X > Y) + 0.5 P(X = Y) of a method's final return X against the "
            "baseline's Y, with a 95% bootstrap CI (the aggregates' estimator on one task; an unscored "
            "agent counts as the task's minimum). The CSV: suite, task, method, agents, "
            "baseline_agents, point, lower, upper.",
            markdown=task_improvement.markdown(improvements),
            show=task_improvement.wide(improvements),
            title="Probability of improvement per task",
            unfolded=not present_suites(rn),
        )
