"""The paper's tables as DataFrames, and their markdown form.

* ``base_hyperparameters``: the frozen base PPO hyperparameters per task (appendix table
  "Optimal values from baseline sweep up to trial 500").
* ``optimal_outer``: the best grid point per task and outer method (appendix table "Optimal
  hyperparameters per task for each outer-PPO method").
* ``metrics_table``: aggregates and probabilities of improvement in one long table with columns
  exactly ``suite, method, metric, point, lower, upper``.
* ``task_finals_wide`` / ``task_finals_markdown``: ``stats.task_finals`` (each method's final agents
  per task, IQM and mean with 95% CIs) as one row per task and method.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from analysis.frames import coerce_runs
from analysis.names import (
    BASELINE,
    GRID_AXES,
    OUTER_METHODS,
    PARAM_SYMBOLS,
    method_label,
    ordered_methods,
    ordered_suites,
    suite_label,
)
from analysis.sensitivity import baseline_sweep
from analysis.stats import ESTIMATE_COLUMNS, METRIC_NAMES, POI
from studies import methods as M
from studies.hparams import BASE_NAMES, OUTER_NAMES

DERIVED = tuple(
    d for m in M.REGISTRY for d in m.derived
)  # every method's derived values, one column each

METRIC_ORDER: tuple[str, ...] = METRIC_NAMES + (POI,)


def _config_key(params: Mapping) -> str:
    return json.dumps(
        {k: v for k, v in params.items() if k not in OUTER_NAMES}, sort_keys=True, default=str
    )


def base_hyperparameters(
    runs: pd.DataFrame | None, trials: pd.DataFrame | None = None, freeze_at: int = 500
) -> tuple[pd.DataFrame, list[str]]:
    """Frozen base hyperparameters per task: (DataFrame[task, suite, source, *names], notes).

    The base of a task is what its outer-method sweep runs used, minus the outer hyperparameters
    (the most common configuration, with a note if the grids used several). Without outer grids
    yet, it is the configuration of the best of the first ``freeze_at`` completed baseline trials
    (the platform's freeze rule), as its sweep runs recorded it.
    """
    df = coerce_runs(runs)
    notes: list[str] = []
    rows = []
    sweep = df[(df["phase"] == "sweep") & ~df["failed"]]
    trial_values = baseline_sweep(trials, runs)
    for task in sorted(df["task"].dropna().unique()):
        suite = df.loc[df["task"] == task, "suite"].dropna()
        suite = suite.iloc[0] if len(suite) else None
        outer = sweep[(sweep["task"] == task) & sweep["method"].isin(OUTER_METHODS)]
        if len(outer):
            keys = outer["hyperparameters"].map(_config_key)
            counts = keys.value_counts()
            params = json.loads(counts.index[0])
            source = f"outer-method grids ({len(outer)} runs)"
            if len(counts) > 1:
                notes.append(
                    f"{task}: the outer-method grids used {len(counts)} different base "
                    f"configurations; the table shows the most common ({counts.iloc[0]} of {len(outer)} runs)"
                )
        else:
            values = (
                trial_values[trial_values["task"] == task].sort_values("number").head(freeze_at)
            )
            base_runs = sweep[(sweep["task"] == task) & (sweep["method"] == BASELINE)]
            if not len(values) or not len(base_runs):
                continue
            best = values.loc[values["value"].idxmax()]
            chosen = base_runs[base_runs["trial_number"] == best["number"]]
            if not len(chosen):
                notes.append(
                    f"{task}: best baseline trial #{int(best['number'])} has no recorded runs; "
                    "its hyperparameters are unknown"
                )
                continue
            params = {
                k: v for k, v in chosen["hyperparameters"].iloc[0].items() if k not in OUTER_NAMES
            }
            source = (
                f"best of the first {min(freeze_at, len(values))} baseline trials "
                f"(#{int(best['number'])}, value {best['value']:.4g}); no outer grids yet"
            )
        rows.append({"task": task, "suite": suite, "source": source, **params})
    names = sorted(
        {k for r in rows for k in r} - {"task", "suite", "source"},
        key=lambda k: (BASE_NAMES.index(k) if k in BASE_NAMES else len(BASE_NAMES), k),
    )
    table = pd.DataFrame(rows, columns=["task", "suite", "source", *names])
    return _suite_sorted(table), notes


def base_values(runs: pd.DataFrame | None) -> dict[str, float]:
    """Per task, the value of the outer grids' base in the baseline sweep: the mean final return of
    the baseline trial whose configuration the grids used (the frozen base), NaN if it is unknown."""
    df = coerce_runs(runs)
    sweep = df[(df["phase"] == "sweep") & ~df["failed"]]
    out: dict[str, float] = {}
    for task, group in sweep.groupby("task"):
        outer = group[group["method"].isin(OUTER_METHODS)]
        if not len(outer):
            continue
        key = outer["hyperparameters"].map(_config_key).value_counts().index[0]
        base = group[
            (group["method"] == BASELINE) & (group["hyperparameters"].map(_config_key) == key)
        ]
        trial = base.groupby("trial_number")["final_return"].apply(
            lambda v: float(v.mean()) if not v.isna().any() else np.nan
        )
        out[task] = float(trial.iloc[0]) if len(trial) else np.nan
    return out


def optimal_outer(
    points: Mapping[str, pd.DataFrame], base: Mapping[str, float] | None = None
) -> pd.DataFrame:
    """Best grid point per task and outer method, by its trial value (the mean raw final return
    over its seeds, the number ``sweeper final`` selects by; a point whose trial failed is never
    chosen): DataFrame[task, suite, method, outer_lr, outer_momentum, bias_lr, bias_momentum (the
    axes of the protocol's grids, and of any other method in ``points``), effective_lr, mean_return,
    base_return, improvement_pct, mean_normalised, n_seeds, n_diverged, grid_points]. Hyperparameters
    a method does not vary are NaN; ``effective_lr`` is Nesterov's
    sigma / (1 - mu) (the paper's section 6); ``improvement_pct`` compares ``mean_return`` with the
    grid base's value in the baseline sweep (``base``: task -> value, from ``base_values``).
    ``points`` maps method -> ``sensitivity.grid_points`` output."""
    base = base or {}
    # the outer hyperparameters of the protocol's grids and of those given (not the opt-in methods' otherwise)
    names = [
        n for n in OUTER_NAMES if any(n in GRID_AXES.get(m, ()) for m in (*OUTER_METHODS, *points))
    ]
    rows = []
    for method in ordered_methods(points):
        grid = points[method]
        axes = list(GRID_AXES[method])
        for (task, suite), group in grid.groupby(["task", "suite"]):
            finite = group.dropna(subset=["mean_return"]).sort_values(axes)
            if not len(finite):
                continue
            best = finite.loc[finite["mean_return"].idxmax()]
            row = {"task": task, "suite": suite, "method": method, **{n: np.nan for n in names}}
            row.update({a: float(best[a]) for a in axes})
            ref = float(base.get(task, np.nan))
            row.update({d.name: np.nan for d in DERIVED})
            row.update({d.name: float(d.value(row)) for d in M.get(method).derived})
            row.update(
                mean_return=float(best["mean_return"]),
                base_return=ref,
                improvement_pct=(
                    100.0 * (float(best["mean_return"]) - ref) / abs(ref)
                    if np.isfinite(ref) and ref != 0
                    else np.nan
                ),
                mean_normalised=float(best["mean"]),
                n_seeds=int(best["n_seeds"]),
                n_diverged=int(best["n_diverged"]),
                grid_points=int(len(group)),
            )
            rows.append(row)
    columns = [
        "task",
        "suite",
        "method",
        *names,
        *(d.name for d in DERIVED),
        "mean_return",
        "base_return",
        "improvement_pct",
        "mean_normalised",
        "n_seeds",
        "n_diverged",
        "grid_points",
    ]
    return _suite_sorted(pd.DataFrame(rows, columns=columns))


def final_configuration_notes(runs: pd.DataFrame | None, optimal: pd.DataFrame) -> list[str]:
    """Notes where the final agents of an outer method do not use its grid optimum."""
    df = coerce_runs(runs)
    finals = df[(df["phase"] == "final") & df["method"].isin(M.OUTER_METHODS) & ~df["failed"]]
    notes = []
    for row in optimal.itertuples(index=False):
        group = finals[(finals["task"] == row.task) & (finals["method"] == row.method)]
        if not len(group):
            continue
        params = group["hyperparameters"].iloc[0]
        axes = GRID_AXES[row.method]
        used = {a: params.get(a) for a in axes}
        best = {a: getattr(row, a) for a in axes}
        if any(
            used[a] is None or not math.isclose(float(used[a]), best[a], abs_tol=1e-6) for a in axes
        ):
            fmt = lambda d: ", ".join(f"{PARAM_SYMBOLS[a]}={d[a]}" for a in axes)  # noqa: B023, E731
            notes.append(
                f"{row.task}/{method_label(row.method)}: final agents use {fmt(used)} but the grid "
                f"optimum is {fmt(best)}"
            )
    return notes


def metrics_table(*frames: pd.DataFrame) -> pd.DataFrame:
    """Concatenate estimate tables into DataFrame[suite, method, metric, point, lower, upper]."""
    parts = [f[list(ESTIMATE_COLUMNS)] for f in frames if f is not None and len(f)]
    if not parts:
        return pd.DataFrame(columns=list(ESTIMATE_COLUMNS))
    table = pd.concat(parts, ignore_index=True)
    suites = {s: i for i, s in enumerate(ordered_suites(table["suite"]))}
    methods = {m: i for i, m in enumerate(ordered_methods(table["method"]))}
    metric = {m: i for i, m in enumerate(METRIC_ORDER)}
    key = pd.DataFrame(
        {
            "s": table["suite"].map(suites),
            "m": table["metric"].map(metric),
            "t": table["method"].map(methods),
        }
    )
    return table.loc[key.sort_values(["s", "m", "t"], kind="stable").index].reset_index(drop=True)


# ----------------------------------------------------------------------------- markdown


def _cell(value: object, floatfmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, (float, np.floating)):
        return floatfmt.format(float(value))
    return str(value).replace("|", "\\|")


def markdown_table(
    df: pd.DataFrame, floatfmt: str = "{:.4g}", headers: Sequence[str] | None = None
) -> str:
    """A GitHub-flavoured markdown table of ``df`` (no index)."""
    headers = list(headers) if headers is not None else [str(c) for c in df.columns]
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(" --- " for _ in headers) + "|"]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_cell(v, floatfmt) for v in row) + " |")
    return "\n".join(lines) + "\n"


def metrics_markdown(metrics: pd.DataFrame) -> str:
    """One table per suite: methods as rows, 'point [lower, upper]' per metric."""
    out = []
    for suite in ordered_suites(metrics["suite"]):
        rows = metrics[metrics["suite"] == suite]
        table = []
        for method in ordered_methods(rows["method"]):
            r = rows[rows["method"] == method].set_index("metric")
            cells = [method_label(method)]
            for metric in METRIC_ORDER:
                cells.append(
                    f"{r.at[metric, 'point']:.3f} [{r.at[metric, 'lower']:.3f}, {r.at[metric, 'upper']:.3f}]"
                    if metric in r.index
                    else ""
                )
            table.append(cells)
        headers = ["Method", "Median", "IQM", "Mean", "Optimality gap", "P(method > baseline)"]
        out.append(
            f"### {suite_label(suite)}\n\n" + markdown_table(pd.DataFrame(table), headers=headers)
        )
    return (
        "\n".join(out)
        if out
        else "No aggregate metrics (no suite has final agents of any method).\n"
    )


def _interval(point: float, lower: float, upper: float, fmt: str) -> str:
    if not np.isfinite(point):
        return ""
    return f"{fmt.format(point)} [{fmt.format(lower)}, {fmt.format(upper)}]"


def _interval_cell(r: pd.DataFrame, scale: str, metric: str, fmt: str) -> str:
    """'point [lower, upper]' of one (scale, metric) row of a task's and method's intervals."""
    point, lower, upper = (float(r.at[(scale, metric), c]) for c in ("point", "lower", "upper"))
    return _interval(point, lower, upper, fmt)


TASK_FINALS_HEADERS: tuple[str, ...] = (
    "Suite",
    "Task",
    "Method",
    "Agents",
    "IQM [95% CI]",
    "Mean [95% CI]",
    "Normalised IQM [95% CI]",
    "Normalised mean [95% CI]",
)


def task_finals_wide(table: pd.DataFrame) -> pd.DataFrame:
    """``stats.task_finals`` output as one row per task and method: suite and method labels, the
    number of final agents (with how many never scored), and 'point [lower, upper]' for the raw
    IQM and mean (4 significant digits) and the normalised ones (3 decimals)."""
    rows = []
    keys = ["suite", "task", "method"]
    for (suite, task, method), group in table.groupby(keys, sort=False):
        r = group.set_index(["scale", "metric"])
        agents = int(group["agents"].iloc[0])
        unscored = int(group["unscored"].iloc[0])
        rows.append(
            [
                suite_label(suite),
                task,
                method_label(method),
                f"{agents}" + (f" ({unscored} unscored)" if unscored else ""),
                _interval_cell(r, "raw", "iqm", "{:.4g}"),
                _interval_cell(r, "raw", "mean", "{:.4g}"),
                _interval_cell(r, "normalised", "iqm", "{:.3f}"),
                _interval_cell(r, "normalised", "mean", "{:.3f}"),
            ]
        )
    return pd.DataFrame(rows, columns=list(TASK_FINALS_HEADERS))


def task_finals_markdown(table: pd.DataFrame) -> str:
    """One markdown table per suite of ``task_finals_wide``."""
    wide = task_finals_wide(table)
    if not len(wide):
        return "No final agents.\n"
    out = []
    for suite in wide["Suite"].drop_duplicates():
        rows = wide[wide["Suite"] == suite].drop(columns="Suite")
        out.append(f"### {suite}\n\n" + markdown_table(rows))
    return "\n".join(out)


def outer_markdown(optimal: pd.DataFrame) -> str:
    """The paper's layout: Task, then per outer method (the registry's order) its grid axes, its
    derived values (Nesterov's σ/(1-μ)) and its improvement over the base in percent."""
    headers, cols = ["Task"], []
    digits = {d.name: d.digits for d in DERIVED}
    shown = set(OUTER_METHODS) | set(
        optimal["method"]
    )  # the protocol's, and any other the table has
    for m in M.REGISTRY:
        if not m.is_outer or m.name not in shown:
            continue
        for axis in m.axes:
            headers.append(f"{m.label} {PARAM_SYMBOLS.get(axis, axis)}")
            cols.append((m.name, axis))
        for d in m.derived:
            headers.append(d.header)
            cols.append((m.name, d.name))
        headers.append(f"{m.label} %")
        cols.append((m.name, "improvement_pct"))
    rows = []
    for task in _suite_sorted(optimal[["task", "suite"]].drop_duplicates())["task"]:
        sub = optimal[optimal["task"] == task]
        cells = [task]
        for method, axis in cols:
            hit = sub[sub["method"] == method]
            value = float(hit[axis].iloc[0]) if len(hit) else np.nan
            fmt = (
                "{:+.1f}%"
                if axis == "improvement_pct"
                else f"{{:.{digits[axis]}f}}"
                if axis in digits
                else "{:.1f}"
            )
            if fmt == "{:.1f}" and np.isfinite(value) and round(value, 1) != value:
                fmt = "{:.3g}"  # a grid value that is no decimal (outer-adam's 5e-3, outer-rmsprop's 0.95)
            cells.append(fmt.format(value) if np.isfinite(value) else "")
        rows.append(cells)
    return markdown_table(pd.DataFrame(rows, columns=headers), headers=headers)


def _suite_sorted(table: pd.DataFrame) -> pd.DataFrame:
    if not len(table):
        return table.reset_index(drop=True)
    order = {s: i for i, s in enumerate(ordered_suites(table["suite"].dropna()))}
    key = table["suite"].map(order).fillna(len(order))
    return (
        table.assign(_k=key)
        .sort_values(["_k", "task"], kind="stable")
        .drop(columns="_k")
        .reset_index(drop=True)
    )
