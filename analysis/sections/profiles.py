"""The performance profiles' section: per suite, the fraction of final runs whose normalised score
exceeds τ, with 95% CI bands."""

from __future__ import annotations

from analysis import plots, stats
from analysis.context import ReportContext
from analysis.names import ordered_suites
from analysis.sections.common import suite_title
from analysis.writer import Writer


def build(ctx: ReportContext, w: Writer) -> None:
    suites = ctx.suites
    if not suites:
        return
    sec = w.section("Performance profiles")
    prof = stats.performance_profiles(suites.values(), reps=ctx.reps, seed=ctx.seed)
    order = ordered_suites(prof["suite"])
    w.figure(
        sec,
        "performance_profiles.png",
        "Fraction of final runs (all tasks of the suite) whose normalised "
        "score exceeds τ, with 95% CI bands.",
        lambda p: plots.plot_performance_profiles(
            prof, order, {s: suite_title(ctx, suites[s], short=True) for s in order}, p
        ),
    )
    w.table(None, "performance_profiles", prof, "")
