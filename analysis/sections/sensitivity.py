"""The hyperparameter-sensitivity section: per outer method its grid points (``ctx.grid_points``)
as suite-level and per-task line plots or heatmaps, normalised and raw."""

from __future__ import annotations

import pandas as pd

from analysis import normalise as norm
from analysis import plots, sensitivity
from analysis.context import ReportContext, outer
from analysis.names import AGGREGATE_SUITES, GRID_AXES, method_label, ordered_suites, suite_label
from analysis.sections.common import count
from analysis.writer import Section, Writer


def build(ctx: ReportContext, w: Writer) -> None:
    sec = w.section(
        "Hyperparameter sensitivity",
        "Phase 'sweep' grid runs of each outer method. A grid point "
        "is the mean normalised final return over its seeds with a finite return; suite panels "
        "average the per-task means (a point is blank unless every task has it). White cells: not "
        "run, or every seed diverged. The star marks the best point.",
    )
    for method in outer(ctx.normalised):
        if method not in ctx.grid_points:
            w.missing.append(
                f"no {method_label(method)} grid runs yet: no {method_label(method)} sensitivity plots"
            )
            continue
        pts = ctx.grid_points[method]
        w.table(None, f"sensitivity_{method}", pts, "")
        unscored = int(pts["n_unscored"].sum())
        if unscored:
            w.notes.append(
                f"{method_label(method)} grids: {unscored} sweep agents never had a finite evaluation; "
                "their points' trials failed and are blank"
            )
        agg_suites = [s for s in ordered_suites(pts["suite"]) if s in AGGREGATE_SUITES]
        grids = {s: sensitivity.suite_grid(pts, s, method) for s in agg_suites}
        label = norm.normalisation_label(ctx.bounds, list(pts["task"].unique()), ctx.fallback)
        if grids:
            names = {
                f"{suite_label(s)} ({count(pts[pts['suite'] == s]['task'].nunique(), 'task')})": g
                for s, g in grids.items()
            }
            title = f"{method_label(method)} sensitivity, mean over each suite's tasks ({label})"
            caption = (
                f"{method_label(method)}: mean normalised return across each suite's tasks as a function "
                "of its grid hyperparameters"
                + (", standard error shaded." if len(GRID_AXES[method]) == 1 else ".")
            )
            _figure(w, sec, method, f"sensitivity_{method}.png", names, title, caption)
        for suite in ordered_suites(pts["suite"]):
            sub = pts[pts["suite"] == suite]
            per_task = {t: sub[sub["task"] == t] for t in sorted(sub["task"].unique())}
            title = f"{method_label(method)} sweep per task, {suite_label(suite)} ({label})"
            caption = (
                f"{method_label(method)} grid per task of {suite_label(suite)}: each point's trial value "
                "(mean of its seeds), normalised."
            )
            _figure(w, sec, method, f"sensitivity_{method}_{suite}.png", per_task, title, caption)
            raw = {t: sensitivity.raw(g) for t, g in per_task.items()}
            _figure(
                w,
                sec,
                method,
                f"sensitivity_{method}_{suite}_raw.png",
                raw,
                f"{method_label(method)} sweep per task, {suite_label(suite)}: mean return of the seeds",
                "The same grids in raw returns, as the paper's appendix figures plot them.",
                "Mean return (seeds)",
            )


def _figure(
    w: Writer,
    sec: Section,
    method: str,
    name: str,
    grids: dict[str, pd.DataFrame],
    title: str,
    caption: str,
    value_label: str = plots.NORMALISED,
) -> None:
    """One sensitivity figure: lines for a one-axis grid, heatmaps for a two-axis one."""
    if len(GRID_AXES[method]) == 1:
        w.figure(
            sec,
            name,
            caption,
            lambda p: plots.plot_line_sensitivity(grids, method, title, p, value_label),
        )
    else:
        matrices = {k: sensitivity.heatmap(g, method) for k, g in grids.items()}
        w.figure(
            sec,
            name,
            caption,
            lambda p: plots.plot_heatmaps(matrices, method, title, p, value_label),
        )
