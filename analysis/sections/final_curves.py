"""The individual task performance section: per suite, the final agents' mean raw evaluation
return over seeds against env steps, ± 1 standard deviation shaded."""

from __future__ import annotations

from functools import partial

from analysis import plots, sensitivity
from analysis.context import ReportContext
from analysis.names import ordered_suites, suite_label
from analysis.writer import Writer
from studies import paper_finals as PF


def build(ctx: ReportContext, w: Writer) -> None:
    curves = sensitivity.final_curves(ctx.normalised, ctx.evaluations)
    if not len(curves):
        w.missing.append("no intermediate evaluations of final agents: no per-task final curves")
        return
    sec = w.section("Individual task performance")
    for suite in ordered_suites(curves["suite"]):
        tasks = sorted(curves.loc[curves["suite"] == suite, "task"].unique())
        w.figure(
            sec,
            f"final_curves_{suite}.png",
            f"Final agents of {suite_label(suite)}: mean raw evaluation "
            "return over seeds, ± 1 standard deviation shaded.",
            partial(
                plots.plot_final_curves,
                curves,
                tasks,
                f"Individual task performance, {suite_label(suite)}: mean over "
                f"{PF.KIND_LABELS[ctx.kind]} final seeds, ± 1 std shaded",
            ),
        )
