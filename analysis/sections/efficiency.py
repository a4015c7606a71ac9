"""The sample-efficiency section: per suite, the IQM of the final agents' normalised intermediate
evaluations at each evaluation, with 95% CI bands."""

from __future__ import annotations

from analysis import normalise as norm
from analysis import plots, stats
from analysis.context import ReportContext
from analysis.names import ordered_suites, suite_label
from analysis.sections.common import suite_title
from analysis.writer import Writer


def build(ctx: ReportContext, w: Writer) -> None:
    suites = ctx.suites
    if not suites:
        return
    ev = norm.normalise_evaluations(ctx.evaluations, ctx.normalised, ctx.bounds)
    curves, notes = stats.sample_efficiency(suites.values(), ev, reps=ctx.reps, seed=ctx.seed)
    w.notes.extend(notes)
    for suite in suites:
        if not (curves["suite"] == suite).any():
            w.missing.append(
                f"{suite_label(suite)}: no intermediate evaluations of the final agents, so no "
                "sample-efficiency curve"
            )
    if not len(curves):
        return
    sec = w.section("Sample efficiency")
    order = ordered_suites(curves["suite"])
    w.figure(
        sec,
        "sample_efficiency.png",
        "IQM of the normalised intermediate evaluation return of the final "
        "agents at each evaluation (common axis: evaluation index; x is the mean env step of that "
        "evaluation over the suite's tasks), 95% CI bands.",
        lambda p: plots.plot_sample_efficiency(
            curves, order, {s: suite_title(ctx, suites[s], short=True) for s in order}, p
        ),
    )
    w.table(None, "sample_efficiency", curves, "")
