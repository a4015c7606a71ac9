"""The aggregate section: per-suite rliable aggregates (median, IQM, mean, optimality gap) and the
probability of improvement over the baseline, with their 95% CIs and the metrics table."""

from __future__ import annotations

from analysis import finals_kind, plots, stats, tables
from analysis import normalise as norm
from analysis.context import ReportContext, outer, present_suites
from analysis.names import AGGREGATE_SUITES, BASELINE, ordered_suites, suite_label
from analysis.sections.common import suite_title
from analysis.writer import Writer

TITLE = "Aggregate performance"  # the per-task finals (``sections.task_finals``) join it


def build(ctx: ReportContext, w: Writer) -> None:
    rn, suites, reps, seed = ctx.normalised, ctx.suites, ctx.reps, ctx.seed
    sec = w.section(TITLE)
    sec.intro = (
        f"{finals_kind.describe(ctx.kind)} "
        "Per-suite rliable aggregates of the final agents' min/max normalised scores, and each "
        "method's final agents per task (every task, the sanity suite's included), 95% "
        f"stratified-bootstrap confidence intervals ({reps} replications, seed {seed}). "
        f"{norm.describe_bounds(ctx.bounds, ctx.fallback)} An unscored final agent scores 0 (its task's minimum); the "
        "sanity suite (cartpole) is not aggregated."
    )
    if not present_suites(rn):
        names = ", ".join(suite_label(s) for s in AGGREGATE_SUITES)
        w.text(
            sec,
            f"No run of an aggregated suite ({names}) is in this storage, so there "
            "are no suite aggregates; the final agents of its tasks are in the per-task table "
            "below.",
        )
    agg = stats.aggregates(suites.values(), reps=reps, seed=seed)
    methods = outer(rn)
    poi = stats.probability_of_improvement(suites.values(), reps=reps, seed=seed, methods=methods)
    for suite, ss in suites.items():
        if BASELINE not in ss.scores:
            w.missing.append(
                f"{suite_label(suite)}: no baseline final agents, so no probability of improvement"
            )
        elif not any(m in ss.scores for m in methods):
            w.missing.append(
                f"{suite_label(suite)}: no outer-method final agents, so no probability of improvement"
            )
    metrics = tables.metrics_table(agg, poi)
    if len(agg):
        order = [s for s in ordered_suites(agg["suite"])]
        w.figure(
            sec,
            "aggregates.png",
            "Aggregate point estimates (median, IQM, mean, optimality gap) per "
            "suite; bars are 95% CIs, ticks the point estimates.",
            lambda p: plots.plot_aggregates(
                agg, order, {s: suite_title(ctx, suites[s]) for s in order}, p
            ),
        )
    elif present_suites(rn):
        w.missing.append("no suite has final agents: no aggregate metrics")
    if len(poi):
        poi_order = [s for s in ordered_suites(poi["suite"])]
        w.figure(
            sec,
            "probability_of_improvement.png",
            "Probability that an outer method's final agent "
            "beats a baseline one on a random task of the suite (P(X > Y) + 0.5 P(X = Y), averaged "
            "over tasks), 95% CIs.",
            lambda p: plots.plot_probability_of_improvement(
                poi,
                poi_order,
                {s: suite_title(ctx, suites[s], short=True) for s in poi_order},
                p,
            ),
        )
    shown = (
        sec if present_suites(rn) else None
    )  # the file always; the page only where a suite could have some
    w.table(
        shown,
        "metrics",
        metrics,
        "For probability_of_improvement, method is the outer method compared against the baseline.",
        markdown=tables.metrics_markdown(metrics),
        title="All aggregate metrics, with 95% CIs",
    )
