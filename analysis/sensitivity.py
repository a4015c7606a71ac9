"""Hyperparameter sensitivity of the outer methods, and the baseline sweep, as tables.

Grid points come from phase 'sweep' runs of each outer method (4 seeds per point in the paper).
A point's value is its trial's value, the number ``sweeper final`` selects by: the mean final
return over all its seeds, each scored by its best finite evaluated parameters (also when it
diverged later). It is NaN, the trial FAILed and the point is plotted white, when a seed never had
a finite evaluation (``unscored``), and when the point was not run. ``mean`` and ``sem`` are of
the normalised returns, ``mean_return`` and ``sem_return`` of the raw ones (the paper's per-task
figures: "mean of 4 seeds"). Per suite, a point's value is the mean over the suite's tasks of the
per-task means, and NaN unless every task (that has a grid for the method) has a value there; its
standard error combines the per-task ones, sqrt(sum se_t^2) / T.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from analysis.frames import coerce_evaluations, coerce_runs, coerce_trials
from analysis.names import BASELINE, GRID_AXES

POINT_STATS: tuple[str, ...] = (
    "mean",
    "sem",
    "n_seeds",
    "n_diverged",
    "n_unscored",
    "mean_return",
    "sem_return",
)


def _axis_value(params: dict, name: str) -> float:
    value: Any = params.get(name)
    try:
        return round(float(value), 6)
    except (TypeError, ValueError):
        return np.nan


def _sem(values: pd.Series) -> float:
    if values.isna().any() or len(values) < 2:
        return np.nan
    return float(values.std(ddof=1) / np.sqrt(len(values)))


def _mean(values: pd.Series) -> float:
    """The trial value's rule: NaN if any seed is unscored."""
    return float(values.mean()) if len(values) and not values.isna().any() else np.nan


def grid_points(normalised_runs: pd.DataFrame, method: str) -> pd.DataFrame:
    """Per task and grid point of ``method``: DataFrame[task, suite, *axes, mean, sem, n_seeds,
    n_diverged, n_unscored, mean_return, sem_return] (see the module docstring)."""
    axes = list(GRID_AXES[method])
    df = coerce_runs(normalised_runs)
    sweep = df[(df["phase"] == "sweep") & (df["method"] == method) & ~df["failed"]].copy()
    columns = ["task", "suite", *axes, *POINT_STATS]
    if not len(sweep) or "normalised" not in sweep:
        return pd.DataFrame(columns=columns)
    for axis in axes:
        sweep[axis] = [_axis_value(p, axis) for p in sweep["hyperparameters"]]
    sweep = sweep.dropna(subset=axes)
    sweep["suite"] = sweep["suite"].fillna("")
    grouped = sweep.groupby(["task", "suite", *axes])
    out = pd.DataFrame(
        {
            "mean": grouped["normalised"].apply(_mean),
            "sem": grouped["normalised"].apply(_sem),
            "n_seeds": grouped["normalised"].size(),
            "n_diverged": grouped["diverged"].sum(),
            "n_unscored": grouped["unscored"].sum(),
            "mean_return": grouped["final_return"].apply(_mean),
            "sem_return": grouped["final_return"].apply(_sem),
        }
    ).reset_index()
    return out[columns]


def raw(points: pd.DataFrame) -> pd.DataFrame:
    """``points`` with the raw mean and its standard error in the ``mean`` and ``sem`` columns,
    so the plotting and suite functions draw raw returns (per task only: raw returns of
    different tasks do not average)."""
    return points.assign(mean=points["mean_return"], sem=points["sem_return"])


def suite_grid(points: pd.DataFrame, suite: str, method: str) -> pd.DataFrame:
    """Suite-level grid: DataFrame[*axes, mean, sem, n_tasks] (see the module docstring)."""
    axes = list(GRID_AXES[method])
    rows = points[points["suite"] == suite]
    if not len(rows):
        return pd.DataFrame(columns=[*axes, "mean", "sem", "n_tasks"])
    tasks = sorted(rows["task"].unique())
    means = rows.pivot_table(
        index=axes, columns="task", values="mean", aggfunc="first", dropna=False
    )
    means = means.reindex(columns=tasks)
    sems = rows.pivot_table(index=axes, columns="task", values="sem", aggfunc="first", dropna=False)
    sems = sems.reindex(index=means.index, columns=tasks)
    complete = means.notna().all(axis=1)
    out = pd.DataFrame(
        {
            "mean": means.mean(axis=1).where(complete),
            "sem": (np.sqrt((sems**2).sum(axis=1, min_count=len(tasks))) / len(tasks)).where(
                complete
            ),
            "n_tasks": means.notna().sum(axis=1),
        }
    )
    return out.reset_index()


def heatmap(grid: pd.DataFrame, method: str) -> pd.DataFrame:
    """A 2-D grid as a matrix: rows = the y axis (momentum), columns = the x axis (learning
    rate), both ascending; points never run are NaN."""
    x, y = GRID_AXES[method]
    if not len(grid):
        return pd.DataFrame()
    return (
        grid.pivot_table(index=y, columns=x, values="mean", aggfunc="first", dropna=False)
        .sort_index()
        .sort_index(axis=1)
    )


def optimum(grid: pd.DataFrame, method: str) -> dict[str, float] | None:
    """The grid point with the best mean (ties: the first in axis order), or None if all NaN."""
    finite = grid.dropna(subset=["mean"]) if len(grid) else grid
    if not len(finite):
        return None
    axes = list(GRID_AXES[method])
    best = finite.sort_values(axes).loc[lambda d: d["mean"] == d["mean"].max()].iloc[0]
    return {**{a: float(best[a]) for a in axes}, "mean": float(best["mean"])}


def _task_suites(runs: pd.DataFrame) -> dict[str, str]:
    known = runs.dropna(subset=["task", "suite"]).drop_duplicates("task")
    mapping = dict(zip(known["task"], known["suite"]))
    try:  # the task registry is declarative (no JAX); use it for tasks without runs
        from studies.tasks import TASKS

        for name, spec in TASKS.items():
            mapping.setdefault(name, spec.suite)
    except ImportError:  # pragma: no cover - the registry is part of this repository
        pass
    return mapping


def baseline_sweep(trials: pd.DataFrame | None, runs: pd.DataFrame | None) -> pd.DataFrame:
    """Baseline trial values in trial order: DataFrame[task, suite, number, value, best_so_far,
    source]. From the Optuna ``trials`` (method 'baseline', state COMPLETE); for tasks without
    any, from the baseline sweep ``runs`` (mean final return of each trial's agents with a
    finite return; source 'runs')."""
    tr = coerce_trials(trials)
    df = coerce_runs(runs)
    columns = ["task", "suite", "number", "value", "best_so_far", "source"]
    from_trials = tr[(tr["method"] == BASELINE) & (tr["state"] == "COMPLETE") & tr["value"].notna()]
    from_trials = from_trials[["task", "number", "value"]].assign(source="optuna trials")
    sweep = df[
        (df["phase"] == "sweep")
        & (df["method"] == BASELINE)
        & df["trial_number"].notna()
        & ~df["failed"]
    ]
    sweep = sweep[~sweep["task"].isin(set(from_trials["task"]))]
    from_runs = (
        sweep.groupby(["task", "trial_number"])["final_return"]
        .mean()
        .dropna()
        .reset_index()
        .rename(columns={"trial_number": "number", "final_return": "value"})
        .assign(source="runs")
    )
    parts = [p for p in (from_trials, from_runs) if len(p)]
    if not parts:
        return pd.DataFrame(columns=columns)
    out = pd.concat(parts, ignore_index=True).sort_values(["task", "number"])
    out["number"] = out["number"].astype(int)
    out["suite"] = out["task"].map(_task_suites(df))
    out["best_so_far"] = out.groupby("task")["value"].cummax()
    return out[columns].reset_index(drop=True)


def final_curves(runs: pd.DataFrame | None, evaluations: pd.DataFrame | None) -> pd.DataFrame:
    """Raw intermediate return of final agents per task and method, by evaluation index:
    DataFrame[task, suite, method, eval_index, step, mean, std, n] (mean and sample std over the
    final seeds with a finite return; step is the mean step at that index)."""
    df = coerce_runs(runs)
    ev = coerce_evaluations(evaluations)
    columns = ["task", "suite", "method", "eval_index", "step", "mean", "std", "n"]
    finals = df[(df["phase"] == "final") & ~df["failed"]][["id", "task", "suite", "method"]]
    ev = ev.merge(finals.rename(columns={"id": "run_id"}), on="run_id", how="inner")
    if not len(ev):
        return pd.DataFrame(columns=columns)
    ev = ev.sort_values(["run_id", "step"])
    ev["eval_index"] = ev.groupby("run_id").cumcount() + 1
    ev["suite"] = ev["suite"].fillna("")
    grouped = ev.groupby(["task", "suite", "method", "eval_index"])
    out = pd.DataFrame(
        {
            "step": grouped["step"].mean(),
            "mean": grouped["mean_return"].mean(),
            "std": grouped["mean_return"].std(ddof=1),
            "n": grouped["mean_return"].count(),
        }
    ).reset_index()
    return out[columns]
