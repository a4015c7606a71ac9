"""Probability of improvement per task: P(method > baseline) on each task's final agents alone.

The suite aggregates give it per suite; a report of one task, of the sanity suite or of a
registered suite (which are never aggregated) would otherwise have IQM and mean but no
probability of improvement. Same estimator as the aggregates (``stats.improvement_interval``)
on a one-task score matrix, an unscored agent counting as the task's minimum.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.frames import coerce_runs
from analysis.names import BASELINE, method_label, ordered_methods, ordered_suites, suite_label
from analysis.stats import improvement_interval
from analysis.tables import markdown_table

COLUMNS: tuple[str, ...] = (
    "suite",
    "task",
    "method",
    "agents",
    "baseline_agents",
    "point",
    "lower",
    "upper",
)
HEADERS: tuple[str, ...] = ("Task", "Method", "Agents (baseline)", "P(method > baseline) [95% CI]")


def task_improvements(
    normalised_runs: pd.DataFrame, bounds: pd.DataFrame, reps: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """Per task and non-baseline method with final agents beside the baseline's: P(X > Y) + 0.5
    P(X = Y) of a method's final return X against the baseline's Y, with a 95% bootstrap CI.

    Args:
        normalised_runs: ``normalise.normalise`` output (only unfailed 'final' rows are used).
        bounds: the bounds table; an unscored agent counts as its task's min (unknown: left out).

    Returns:
        DataFrame[COLUMNS], ordered by suite, task, method.
    """
    df = coerce_runs(normalised_runs)
    finals = df[
        (df["phase"] == "final") & ~df["failed"] & df["task"].notna() & df["method"].notna()
    ]
    low = bounds.set_index("task")["min"] if len(bounds) else pd.Series(dtype=float)
    suites = finals["suite"].where(finals["suite"].notna(), "unknown")
    rows = []
    for suite in ordered_suites(suites):
        of_suite = finals[suites == suite]
        for task in sorted(of_suite["task"].unique()):
            of_task = of_suite[of_suite["task"] == task]
            lo = float(low.get(task, np.nan))

            def scores(method: str, of_task: pd.DataFrame = of_task, lo: float = lo) -> np.ndarray:
                raw = of_task.loc[of_task["method"] == method, "final_return"].to_numpy(float)
                raw = np.where(np.isnan(raw), lo, raw)
                return raw[np.isfinite(raw)].reshape(-1, 1)

            base = scores(BASELINE)
            if not len(base):
                continue
            for method in ordered_methods(of_task["method"]):
                x = scores(method)
                if method == BASELINE or not len(x):
                    continue
                point, lower, upper = improvement_interval(
                    x, base, reps, seed, str(suite), str(task), method, "task-improvement"
                )
                rows.append((suite, task, method, len(x), len(base), point, lower, upper))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def wide(table: pd.DataFrame) -> pd.DataFrame:
    """``task_improvements`` as shown: suite label, task, method label, agents (the baseline's in
    parentheses) and 'point [lower, upper]' to 3 decimals."""
    rows = [
        (
            suite_label(r.suite),
            r.task,
            method_label(r.method),
            f"{r.agents} ({r.baseline_agents})",
            f"{r.point:.3f} [{r.lower:.3f}, {r.upper:.3f}]",
        )
        for r in table.itertuples()
    ]
    return pd.DataFrame(rows, columns=["Suite", *HEADERS])


def markdown(table: pd.DataFrame) -> str:
    """One markdown table per suite of ``wide``."""
    shown = wide(table)
    if not len(shown):
        return "No task has final agents of an outer method beside the baseline's.\n"
    out = []
    for suite in shown["Suite"].drop_duplicates():
        rows = shown[shown["Suite"] == suite].drop(columns="Suite")
        out.append(f"### {suite}\n\n" + markdown_table(rows))
    return "\n".join(out)
