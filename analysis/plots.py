"""Figures: one function per figure, each drawing tidy DataFrames from ``analysis.stats`` /
``analysis.sensitivity`` and saving one PNG.

Matplotlib is used through ``matplotlib.figure.Figure`` (no pyplot, no global state), so the
functions work headless and never leak open figures; the exceptions, Optuna's matplotlib
visualisations and rliable's ``plot_interval_estimates`` (pyplot-based), run inside
``matplotlib.rc_context`` and close what they drew. Every method has one colour
(``METHOD_COLOURS``) in every figure; suites carry their human-readable names. rliable's
``plot_utils`` draw the profiles, the sample-efficiency curves and the per-task finals; the
aggregates and the probability of improvement are drawn here in rliable's geometry
(docs/decisions/analysis.md says why).
"""

from __future__ import annotations

import contextlib
import math
import textwrap
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import EngFormatter, MaxNLocator
from rliable import plot_utils as rly_plots

from analysis.names import (
    GRID_AXES,
    OUTER_METHODS,
    PARAM_LABELS,
    PARAM_SYMBOLS,
    method_label,
    ordered_methods,
    suite_label,
)
from analysis.stats import METRIC_NAMES
from studies import coopt as C
from studies import methods as M
from studies.hparams import BASELINE_OUTER

# the registry's colours (Okabe-Ito, colour-blind safe; the baseline neutral grey), each
# co-optimised variant a lighter tint of its method's
METHOD_COLOURS: dict[str, str] = {m.name: m.colour for m in (*M.REGISTRY, *C.variants())}
METRIC_TITLES: dict[str, str] = {
    "median": "Median",
    "iqm": "IQM",
    "mean": "Mean",
    "optimality_gap": "Optimality gap (lower is better)",
}
STAR_COLOUR = "#FF1F5B"  # stands out on viridis and next to every method colour
STAR: dict[str, Any] = dict(
    marker="*", s=280, c=STAR_COLOUR, edgecolors="white", linewidths=1.2, zorder=5
)
DPI = 120


def method_colour(method: str) -> str:
    return METHOD_COLOURS.get(method, "#999999")


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tight = None if fig.get_layout_engine() is not None else "tight"
    fig.savefig(path, dpi=DPI, bbox_inches=tight, facecolor="white")
    return path


def _grid(
    n: int, ncols: int = 3, panel: tuple[float, float] = (4.2, 3.3), extra_height: float = 0.9
) -> tuple[Figure, list]:
    ncols = 2 if n == 4 and ncols > 2 else max(1, min(ncols, n))  # 4 tasks: 2 x 2
    nrows = math.ceil(n / ncols)
    width = max(panel[0] * ncols, 7.0)  # room for the suptitle and the legend of a single panel
    fig = Figure(figsize=(width, panel[1] * nrows + extra_height), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel().tolist()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def _method_legend(
    fig: Figure, methods: Sequence[str], extra: Sequence = (), kind: str = "line"
) -> None:
    handles: list[Artist]
    if kind == "patch":
        handles = [
            Patch(facecolor=method_colour(m), alpha=0.8, label=method_label(m)) for m in methods
        ]
    else:
        handles = [
            Line2D([], [], color=method_colour(m), lw=2, label=method_label(m)) for m in methods
        ]
    handles += list(extra)
    fig.legend(
        handles=handles, loc="outside lower center", ncol=min(len(handles), 5), frameon=False
    )


def steps_axis(ax) -> None:
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("Environment steps")


# ----------------------------------------------------------------------------- aggregates

BAR_HEIGHT = 0.6  # rliable's interval_height


def _rliable_spines(ax) -> None:
    """rliable's ``plot_interval_estimates`` look: no top, right or left spine."""
    for side in ("top", "right", "left"):
        ax.spines[side].set_visible(False)
    ax.tick_params(axis="y", length=0)


def plot_aggregates(
    metrics: pd.DataFrame, suites: Sequence[str], titles: dict[str, str], path: str | Path
) -> Path:
    """The paper's "Aggregate point estimates": one row per suite, panels median / IQM / mean /
    optimality gap, a horizontal 95% CI bar per method with the point estimate as a tick.

    ``titles``: suite -> row title (naming the suite, its tasks and the normalisation).
    """
    heights = [
        1.0 + 0.42 * max(1, metrics[metrics["suite"] == s]["method"].nunique()) for s in suites
    ]
    fig = Figure(figsize=(14, sum(heights) + 0.5), layout="constrained")
    rows = fig.subfigures(len(suites), 1, height_ratios=heights, squeeze=False).ravel()
    for sub, suite in zip(rows, suites):
        data = metrics[metrics["suite"] == suite]
        methods = ordered_methods(data["method"])[::-1]  # baseline on top
        axes = sub.subplots(1, len(METRIC_NAMES), sharey=True)
        for ax, metric in zip(axes, METRIC_NAMES):
            rows_m = data[data["metric"] == metric].set_index("method")
            for y, method in enumerate(methods):
                if method not in rows_m.index:
                    continue
                r = rows_m.loc[method]
                ax.barh(
                    y,
                    r["upper"] - r["lower"],
                    left=r["lower"],
                    height=BAR_HEIGHT,
                    color=method_colour(method),
                    alpha=0.75,
                )
                ax.vlines(
                    r["point"],
                    y - 7.5 * BAR_HEIGHT / 16,
                    y + 6 * BAR_HEIGHT / 16,
                    color="black",
                    lw=2,
                )
            ax.use_sticky_edges = False  # barh makes each bar's left end sticky: no margin there
            ax.margins(x=0.12)
            ax.set_title(METRIC_TITLES[metric], fontsize=10)
            ax.set_xlabel("Min-max normalised score")
            ax.xaxis.set_major_locator(MaxNLocator(4))
            _rliable_spines(ax)
            ax.grid(axis="x", alpha=0.25)
            ax.set_yticks(range(len(methods)), [method_label(m) for m in methods])
            ax.set_ylim(-0.6, len(methods) - 0.4)
        sub.suptitle(titles.get(suite, suite_label(suite)), fontsize=11, fontweight="bold")
    handles = [
        Patch(facecolor="#BBBBBB", label="95% stratified-bootstrap CI"),
        Line2D([], [], color="black", lw=2, label="point estimate"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
    return _save(fig, path)


def plot_probability_of_improvement(
    poi: pd.DataFrame, suites: Sequence[str], titles: dict[str, str], path: str | Path
) -> Path:
    """Per suite (one panel each), P(outer method > baseline) per outer method, 95% CI bars."""
    rows = max([poi[poi["suite"] == s]["method"].nunique() for s in suites] + [len(OUTER_METHODS)])
    fig, axes = _grid(len(suites), ncols=3, panel=(4.8, 1.0 + 0.6 * rows), extra_height=0.4)
    for ax, suite in zip(axes, suites):
        data = poi[poi["suite"] == suite].set_index("method")
        methods = [m for m in ordered_methods(data.index)][::-1]
        for y, method in enumerate(methods):
            r = data.loc[method]
            ax.barh(
                y,
                r["upper"] - r["lower"],
                left=r["lower"],
                height=0.6,
                color=method_colour(method),
                alpha=0.75,
            )
            ax.vlines(r["point"], y - 0.3, y + 0.3, color="black", lw=2)
        ax.axvline(0.5, color="black", ls="--", lw=1)
        labels = [
            f"{method_label(m)}\n{data.at[m, 'point']:.2f} [{data.at[m, 'lower']:.2f}, {data.at[m, 'upper']:.2f}]"
            for m in methods
        ]
        ax.set_yticks(range(len(methods)), labels)
        ax.set_ylim(-0.6, len(methods) - 0.4)
        lo = min(0.4, float(data["lower"].min())) if len(data) else 0.0
        hi = max(0.6, float(data["upper"].max())) if len(data) else 1.0
        ax.set_xlim(max(0.0, lo) - 0.03, min(1.0, hi) + 0.03)
        ax.set_xlabel("P(outer method > baseline)")
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(titles.get(suite, suite_label(suite)), fontsize=10)
    fig.suptitle(
        "Probability of improvement over PPO (baseline): point [95% CI]; dashed line: "
        "no improvement (0.5)",
        fontsize=10,
    )
    return _save(fig, path)


def plot_performance_profiles(
    profiles: pd.DataFrame, suites: Sequence[str], titles: dict[str, str], path: str | Path
) -> Path:
    """Per suite, the fraction of (run, task) scores above tau, with 95% CI bands."""
    fig, axes = _grid(len(suites), ncols=3, panel=(4.4, 3.4))
    methods = ordered_methods(profiles["method"])
    for ax, suite in zip(axes, suites):
        data = profiles[profiles["suite"] == suite]
        points, cis, taus = {}, {}, None
        for method in ordered_methods(data["method"]):
            d = data[data["method"] == method].sort_values("tau")
            taus = d["tau"].to_numpy(dtype=float)
            points[method] = d["point"].to_numpy(dtype=float)
            cis[method] = (d["lower"].to_numpy(dtype=float), d["upper"].to_numpy(dtype=float))
        if points:
            rly_plots.plot_performance_profiles(
                points,
                taus,
                performance_profile_cis=cis,
                ax=ax,
                colors={m: method_colour(m) for m in points},
                alpha=0.2,
                xlabel="Min-max normalised score τ",
                ylabel="Fraction of runs with score > τ",
                labelsize="medium",
                ticklabelsize="small",
                wrect=5,
                hrect=5,
            )
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.set_title(titles.get(suite, suite_label(suite)), fontsize=10)
    fig.suptitle("Performance profiles (score distributions), 95% CI bands", fontsize=11)
    _method_legend(fig, methods)
    return _save(fig, path)


def plot_sample_efficiency(
    curves: pd.DataFrame, suites: Sequence[str], titles: dict[str, str], path: str | Path
) -> Path:
    """Per suite, IQM of the normalised intermediate return vs env steps, 95% CI bands."""
    fig, axes = _grid(len(suites), ncols=3, panel=(4.4, 3.4))
    methods = ordered_methods(curves["method"])
    for ax, suite in zip(axes, suites):
        data = curves[curves["suite"] == suite]
        points, cis, frames = {}, {}, None
        for method in ordered_methods(data["method"]):
            d = data[data["method"] == method].sort_values("eval_index")
            frames = d["step"].to_numpy(
                dtype=float
            )  # the same per suite: the mean step of each index
            points[method] = d["point"].to_numpy(dtype=float)
            cis[method] = (d["lower"].to_numpy(dtype=float), d["upper"].to_numpy(dtype=float))
        if points:
            rly_plots.plot_sample_efficiency_curve(
                frames,
                points,
                cis,
                algorithms=list(points),
                colors={m: method_colour(m) for m in points},
                ax=ax,
                xlabel="Environment steps",
                ylabel="IQM normalised return",
                labelsize="medium",
                ticklabelsize="small",
                marker="o",
                wrect=5,
                hrect=5,
            )
        steps_axis(ax)
        ax.set_title(titles.get(suite, suite_label(suite)), fontsize=10)
    fig.suptitle(
        "Sample efficiency of the final agents: IQM over runs and tasks at each intermediate "
        "evaluation, 95% CI bands\n(x: mean env step of the evaluation over the suite's tasks)",
        fontsize=10,
    )
    _method_legend(fig, methods)
    return _save(fig, path)


def plot_task_finals(
    table: pd.DataFrame,
    suite: str,
    title: str,
    path: str | Path,
    scale: str = "raw",
    metric: str = "iqm",
) -> Path:
    """Per task of ``suite`` (one panel each, its own x scale), each method's IQM (``metric``) of its
    final agents' returns with its 95% CI, by rliable's ``plot_utils.plot_interval_estimates``.
    ``table``: ``stats.task_finals`` output; ``scale``: 'raw' or 'normalised'."""
    import matplotlib.pyplot as plt

    rows = table[
        (table["suite"] == suite) & (table["scale"] == scale) & (table["metric"] == metric)
    ]
    tasks = sorted(rows["task"].unique())
    methods = ordered_methods(rows["method"])[
        ::-1
    ]  # rliable draws the first at the bottom: baseline on top
    points, intervals = {}, {}
    for method in methods:
        r = rows[rows["method"] == method].set_index("task").reindex(tasks)
        points[method_label(method)] = r["point"].to_numpy(dtype=float)
        intervals[method_label(method)] = np.vstack(
            [r["lower"].to_numpy(dtype=float), r["upper"].to_numpy(dtype=float)]
        )
    what = {"iqm": "IQM", "mean": "Mean"}[metric]
    xlabel = f"{what} of the final agents' {'normalised score' if scale == 'normalised' else 'return'} (95% CI)"
    with matplotlib.rc_context(), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a method without a task: an empty bar
        fig, _ = rly_plots.plot_interval_estimates(
            points,
            intervals,
            metric_names=tasks,
            algorithms=[method_label(m) for m in methods],
            colors={method_label(m): method_colour(m) for m in methods},
            xlabel=xlabel,
            subfigure_width=3.4,
            row_height=0.45,
            xlabel_y_coordinate=-0.25 if len(methods) > 2 else -0.5,
        )
        try:
            fig.suptitle(title, y=1.0 + 0.9 / max(1, len(methods)), fontsize=13)
            _save(fig, path)
        finally:
            plt.close(fig)
    return Path(path)


# ----------------------------------------------------------------------------- sensitivity


def _line_panel(
    ax, grid: pd.DataFrame, method: str, title: str, ylabel: str = "Mean normalised return"
) -> None:
    (axis,) = GRID_AXES[method]
    d = grid.sort_values(axis)
    colour = method_colour(method)
    ax.plot(d[axis], d["mean"], color=colour, lw=2, marker="o", ms=3)
    ax.fill_between(
        d[axis], d["mean"] - d["sem"], d["mean"] + d["sem"], color=colour, alpha=0.25, lw=0
    )
    ax.axvline(BASELINE_OUTER[axis], color=method_colour(M.BASELINE), ls=":", lw=1.2)
    best = d.dropna(subset=["mean"])
    if len(best):
        b = best.loc[best["mean"].idxmax()]
        ax.scatter([b[axis]], [b["mean"]], **STAR)
        title = (
            f"{title}\noptimum {PARAM_SYMBOLS.get(axis, axis)} = {b[axis]:.1f} ({b['mean']:.2f})"
        )
    ax.set_xlabel(PARAM_LABELS[axis])
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)


NORMALISED = "Mean normalised return"


def plot_line_sensitivity(
    grids: dict[str, pd.DataFrame],
    method: str,
    title: str,
    path: str | Path,
    value_label: str = NORMALISED,
) -> Path:
    """A one-axis grid (outer-LR's sigma): the points' values (``mean`` column, named
    ``value_label``) along the axis, one panel per key of ``grids`` (a suite or a task),
    standard-error band, optimum starred, the baseline value (PPO) dotted."""
    (axis,) = GRID_AXES[method]
    fig, axes = _grid(len(grids), ncols=3, panel=(4.4, 3.4))
    for ax, (name, grid) in zip(axes, grids.items()):
        _line_panel(ax, grid, method, name, value_label)
    fig.suptitle(title, fontsize=11)
    symbol = PARAM_SYMBOLS.get(axis, axis)
    extra = [
        Line2D(
            [],
            [],
            color=method_colour(method),
            lw=2,
            label=f"{method_label(method)}: mean ± standard error",
        ),
        Line2D(
            [],
            [],
            color=method_colour(M.BASELINE),
            ls=":",
            label=f"{symbol} = {BASELINE_OUTER[axis]:g}: {method_label(M.BASELINE)}",
        ),
        Line2D([], [], ls="", marker="*", ms=14, mfc=STAR_COLOUR, mec="white", label="optimum"),
    ]
    fig.legend(handles=extra, loc="outside lower center", ncol=3, frameon=False)
    return _save(fig, path)


def _tick_labels(values: Sequence[float]) -> list[str]:
    one_decimal = all(abs(v * 10 - round(v * 10)) < 1e-6 for v in values)
    return [f"{v:.1f}" if one_decimal else f"{v:g}" for v in values]


def _heatmap_panel(
    fig: Figure, ax, matrix: pd.DataFrame, method: str, title: str, value_label: str = NORMALISED
) -> None:
    x_name, y_name = GRID_AXES[method]
    values = matrix.to_numpy(dtype=float)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
    masked = np.ma.masked_invalid(values)
    image = ax.imshow(masked, origin="lower", aspect="auto", cmap=cmap, interpolation="nearest")
    xs, ys = list(matrix.columns), list(matrix.index)
    ax.set_xticks(range(len(xs)), _tick_labels(xs), fontsize=8, rotation=90 if len(xs) > 12 else 0)
    ax.set_yticks(range(len(ys)), _tick_labels(ys), fontsize=8)
    ax.set_xlabel(PARAM_LABELS[x_name])
    ax.set_ylabel(PARAM_LABELS[y_name])
    if np.isfinite(values).any():
        iy, ix = np.unravel_index(np.nanargmax(values), values.shape)
        ax.scatter([ix], [iy], **STAR)
        title = (
            f"{title}\noptimum {PARAM_SYMBOLS[x_name]} = {_tick_labels(xs)[ix]}, "
            f"{PARAM_SYMBOLS[y_name]} = {_tick_labels(ys)[iy]} ({values[iy, ix]:.2f})"
        )
    cbar = fig.colorbar(image, ax=ax, shrink=0.9)
    cbar.set_label(value_label)
    ax.set_title(_wrapped(title, PANEL_TITLE_CHARS), fontsize=10)


PANEL_TITLE_CHARS = 52
"""A heatmap panel's title lines wrap at this many characters (a 4.8-inch panel at 10 pt)."""


def _wrapped(title: str, width: int) -> str:
    """``title`` with each of its lines wrapped at ``width`` characters, so it is never cut."""
    return "\n".join(textwrap.fill(line, width) for line in title.split("\n"))


def plot_heatmaps(
    matrices: dict[str, pd.DataFrame],
    method: str,
    title: str,
    path: str | Path,
    value_label: str = NORMALISED,
) -> Path:
    """Outer-Nesterov or biased init: one heatmap per key of ``matrices`` (a suite or a task),
    rows = momentum, columns = learning rate; white cells: not run, or the point's trial failed (a
    seed never had a finite evaluation: NaN, as the paper's white regions); star: optimum."""
    fig, axes = _grid(len(matrices), ncols=3, panel=(4.8, 4.0))
    for ax, (name, matrix) in zip(axes, matrices.items()):
        _heatmap_panel(fig, ax, matrix, method, name, value_label)
    fig.suptitle(title, fontsize=11)
    handles = [
        Patch(facecolor="white", edgecolor="grey", label="not run, or NaN (a seed never scored)"),
        Line2D([], [], ls="", marker="*", ms=14, mfc=STAR_COLOUR, mec="white", label="optimum"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
    return _save(fig, path)


# ----------------------------------------------------------------------------- per task


def plot_baseline_sweep(
    sweep: pd.DataFrame, tasks: Sequence[str], title: str, path: str | Path
) -> Path:
    """Per task, each baseline trial's value vs its number, and the running best."""
    fig, axes = _grid(len(tasks), ncols=3, panel=(4.2, 3.2))
    colour = method_colour(M.BASELINE)
    for ax, task in zip(axes, tasks):
        d = sweep[sweep["task"] == task].sort_values("number")
        ax.step(d["number"], d["best_so_far"], where="post", color="#CC79A7", lw=2, zorder=2)
        ax.scatter(d["number"], d["value"], s=12, color=colour, alpha=0.6, lw=0, zorder=3)
        ax.set_xlabel("Trial number")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # trials are whole
        ax.set_ylabel("Trial value (mean return)")
        ax.grid(alpha=0.3)
        ax.set_title(f"{task} ({len(d)} trials, best {d['value'].max():.4g})", fontsize=10)
    fig.suptitle(title, fontsize=11)
    handles = [
        Line2D(
            [], [], ls="", marker="o", color=colour, alpha=0.6, label="trial (mean of its agents)"
        ),
        Line2D([], [], color="#CC79A7", lw=2, label="best so far"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, frameon=False)
    return _save(fig, path)


def plot_coopt_history(history: pd.DataFrame, task: str, title: str, path: str | Path) -> Path:
    """One task's best trial value so far against completed trials: the baseline study and each
    co-optimisation study (``coopt.best_so_far`` rows), each trial a dot, the running best a step."""
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.subplots()
    data = history[history["task"] == task]
    methods = ordered_methods(data["method"])
    for method in methods:
        d = data[data["method"] == method].sort_values("trial")
        ax.step(
            d["trial"], d["best_so_far"], where="post", color=method_colour(method), lw=2, zorder=2
        )
        ax.scatter(
            d["trial"], d["value"], s=12, color=method_colour(method), alpha=0.45, lw=0, zorder=3
        )
    ax.set_xlabel("Completed trials")
    ax.set_ylabel("Best trial value so far (mean return)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10)
    _method_legend(
        fig,
        methods,
        [
            Line2D(
                [],
                [],
                ls="",
                marker="o",
                color="#777777",
                alpha=0.6,
                label="a trial (mean of its agents)",
            )
        ],
    )
    return _save(fig, path)


def plot_coopt_improvement(table: pd.DataFrame, title: str, path: str | Path) -> Path:
    """P(co-optimised final agent > frozen-base final agent of the same method), one row per task
    and method (``coopt.improvement`` rows): 95% CI bars, the point as a tick, 0.5 dashed."""
    rank = {m: i for i, m in enumerate(ordered_methods(table["method"]))}
    rows = table.assign(rank=table["method"].map(rank)).sort_values(["task", "rank"])[
        ::-1
    ]  # first on top
    fig = Figure(figsize=(7.0, 1.2 + 0.45 * len(rows)), layout="constrained")
    ax = fig.subplots()
    for y, r in enumerate(rows.itertuples(index=False)):
        ax.barh(
            y,
            r.upper - r.lower,
            left=r.lower,
            height=0.6,
            color=method_colour(r.method),
            alpha=0.75,
        )
        ax.vlines(r.point, y - 0.3, y + 0.3, color="black", lw=2)
    ax.axvline(0.5, color="black", ls="--", lw=1)
    ax.set_yticks(
        range(len(rows)),
        [
            f"{r.task}: {method_label(r.method)}\n{r.point:.2f} [{r.lower:.2f}, {r.upper:.2f}]"
            for r in rows.itertuples(index=False)
        ],
    )
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlim(-0.03, 1.03)
    ax.set_xlabel("P(co-optimised > frozen base), final agents")
    ax.grid(axis="x", alpha=0.3)
    _rliable_spines(ax)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def plot_final_curves(
    curves: pd.DataFrame, tasks: Sequence[str], title: str, path: str | Path
) -> Path:
    """Per task, mean raw evaluation return of the final agents vs env steps, ± 1 std shaded."""
    fig, axes = _grid(len(tasks), ncols=3, panel=(4.2, 3.2))
    methods = ordered_methods(curves[curves["task"].isin(list(tasks))]["method"])
    for ax, task in zip(axes, tasks):
        data = curves[curves["task"] == task]
        for method in ordered_methods(data["method"]):
            d = data[data["method"] == method].sort_values("eval_index")
            std = d["std"].fillna(0.0)
            ax.plot(d["step"], d["mean"], color=method_colour(method), lw=2)
            ax.fill_between(
                d["step"],
                d["mean"] - std,
                d["mean"] + std,
                color=method_colour(method),
                alpha=0.15,
                lw=0,
            )
        n = int(data["n"].max()) if len(data) else 0
        steps_axis(ax)
        ax.set_ylabel("Evaluation return")
        ax.grid(alpha=0.3)
        ax.set_title(f"{task} (up to {n} seeds per method)", fontsize=10)
    fig.suptitle(title, fontsize=11)
    _method_legend(fig, methods)
    return _save(fig, path)


# ----------------------------------------------------------------------------- Optuna's own plots


@contextlib.contextmanager
def _optuna_figure(path: str | Path, draw: Callable[[], Axes]) -> Iterator[Axes]:
    """Run one of Optuna's matplotlib plot functions (``draw`` returns its Axes), let the caller add
    to the Axes, save it to ``path`` and close it; rcParams (Optuna sets the ggplot style) are
    restored afterwards and Optuna's experimental-feature warning is silenced."""
    import matplotlib.pyplot as plt
    import optuna

    with matplotlib.rc_context(), warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        ax = draw()
        try:
            yield ax
            _save(cast(Figure, ax.figure), path)  # pyplot's: a Figure, never a SubFigure
        finally:
            plt.close(cast(Figure, ax.figure))


def plot_param_importances(
    study, importances: Mapping[str, float], title: str, path: str | Path
) -> Path:
    """Optuna's hyperparameter-importance bar chart of ``study`` (an in-memory baseline study),
    drawing the given ``importances`` (Optuna parameter -> importance, e.g. fANOVA's)."""
    import optuna.visualization.matplotlib as ovm

    from analysis.importance import FixedImportances

    with _optuna_figure(
        path,
        lambda: ovm.plot_param_importances(
            study,
            evaluator=FixedImportances(importances),
            params=list(importances),
            target_name="Trial value (mean return)",
        ),
    ) as ax:
        ax.set_title("", loc="left")  # Optuna's own title, replaced by ``title``
        ax.set_title(title, fontsize=10)
    return Path(path)


FREEZE_COLOUR = "#CC79A7"


def plot_optimization_history(
    study,
    title: str,
    path: str | Path,
    freeze_at: int,
    cutoff: int | None,
    base_number: int | None = None,
    base_value: float | None = None,
    freeze_label: str | None = None,
) -> Path:
    """Optuna's optimisation history of ``study`` (each COMPLETE trial's value and the best so far
    vs trial number), with the freeze marked by hand: a vertical line after ``cutoff``, the number
    of the ``freeze_at``-th completed trial (none while fewer have completed), and the frozen base
    (``base_number``, ``base_value``) starred."""
    import optuna.visualization.matplotlib as ovm

    with _optuna_figure(
        path, lambda: ovm.plot_optimization_history(study, target_name="Trial value (mean return)")
    ) as ax:
        if cutoff is not None:
            ax.axvline(
                cutoff + 0.5,
                color=FREEZE_COLOUR,
                ls="--",
                lw=1.5,
                label=freeze_label or f"freeze: first {freeze_at} completed trials",
            )
        if base_number is not None and base_value is not None:
            ax.scatter([base_number], [base_value], label="frozen base", **STAR)
        ax.legend(bbox_to_anchor=(1.02, 1.0), loc="upper left", fontsize=8)
        ax.set_xlabel("Trial number")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # trials are whole
        ax.set_title("", loc="left")  # Optuna's own title, replaced by ``title``
        ax.set_title(title, fontsize=10)
    return Path(path)
