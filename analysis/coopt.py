"""The co-optimisation section's data (``sweeper coopt``): per task the best trial value
so far of the baseline study and of each co-optimisation study ``{task}/coopt-{method}``, and the
probability that a co-optimised method's final agent beats a final agent of the same method on
the frozen base.

The probability of improvement is rliable's (P(X > Y) + 0.5 P(X = Y) over all pairs of final
agents, ``stats.improvement_probability``) on one task's score matrices, with a 95% stratified-
bootstrap interval (``stats.improvement_interval``); the matrices are ``scores.suite_scores``'
(normalised final scores, failed runs left out, unscored agents 0, both methods truncated to
their common number of seeds, mixed configurations left out), restricted to the task.
"""

from __future__ import annotations

import pandas as pd

from analysis import stats
from analysis.frames import coerce_runs, coerce_trials
from analysis.names import BASELINE, COOPT_METHODS, method_label, ordered_methods
from analysis.scores import suite_scores
from studies import coopt as C

HISTORY_COLUMNS: tuple[str, ...] = (
    "task",
    "method",
    "study_name",
    "trial",
    "number",
    "value",
    "best_so_far",
)
IMPROVEMENT_COLUMNS: tuple[str, ...] = (
    "suite",
    "task",
    "method",
    "against",
    "seeds",
    "point",
    "lower",
    "upper",
)


def coopt_tasks(trials: pd.DataFrame | None, runs: pd.DataFrame | None = None) -> list[str]:
    """The tasks with a co-optimisation study (a trial of one) or co-optimised agents, sorted."""
    tr, rn = coerce_trials(trials), coerce_runs(runs)
    return sorted(
        {str(t) for t in tr.loc[tr["method"].isin(COOPT_METHODS), "task"].dropna()}
        | {str(t) for t in rn.loc[rn["method"].isin(COOPT_METHODS), "task"].dropna()}
    )


def best_so_far(trials: pd.DataFrame | None) -> pd.DataFrame:
    """Per task with a co-optimisation study, the COMPLETE trials of its baseline and
    co-optimisation studies in trial-number order: DataFrame[task, method, study_name, trial (1-based
    count of completed trials), number, value, best_so_far]."""
    tr = coerce_trials(trials)
    tasks = set(coopt_tasks(tr))
    done = tr[
        tr["task"].isin(tasks)
        & tr["method"].isin((BASELINE, *COOPT_METHODS))
        & (tr["state"] == "COMPLETE")
        & tr["value"].notna()
    ]
    if not len(done):
        return pd.DataFrame(columns=list(HISTORY_COLUMNS))
    done = done.sort_values(["task", "method", "number"]).copy()
    done["number"] = done["number"].astype(int)
    by = done.groupby(["task", "method"])
    done["trial"] = by.cumcount() + 1
    done["best_so_far"] = by["value"].cummax()
    return done[list(HISTORY_COLUMNS)].reset_index(drop=True)


def improvement(
    normalised_runs: pd.DataFrame, reps: int = 2000, seed: int = 0
) -> tuple[pd.DataFrame, list[str]]:
    """Per task and co-optimised method with final agents, P(its final agent > a final agent of the
    same method on the frozen base) with its 95% CI: (DataFrame[suite, task, method (the
    co-optimised one), against (the frozen-base method), seeds (per method, after truncation),
    point, lower, upper], what could not be compared)."""
    df = coerce_runs(normalised_runs)
    finals = df[(df["phase"] == "final") & ~df["failed"] & df["task"].notna()]
    rows, missing = [], []
    for task in sorted(finals.loc[finals["method"].isin(COOPT_METHODS), "task"].unique()):
        of_task = finals[finals["task"] == task]
        suite = of_task["suite"].dropna().iloc[0] if of_task["suite"].notna().any() else "unknown"
        for method in ordered_methods(of_task.loc[of_task["method"].isin(COOPT_METHODS), "method"]):
            against = C.base_of(method)
            if against is None:  # never: ``method`` is one of COOPT_METHODS
                continue
            if not (of_task["method"] == against).any():
                missing.append(
                    f"{task}: no {method_label(against)} final agents on the frozen base, so no probability "
                    f"of improvement of {method_label(method)} (`sweeper final --task {task} --method "
                    f"{against}`)"
                )
                continue
            ss = suite_scores(of_task, suite, (against, method))
            if ss.empty or method not in ss.scores or against not in ss.scores:
                missing.append(
                    f"{task}: {method_label(method)} and {method_label(against)} have no comparable final "
                    f"agents ({'; '.join(ss.missing) or 'no normalised scores'})"
                )
                continue
            point, lower, upper = stats.improvement_interval(
                ss.scores[method], ss.scores[against], reps, seed, str(task), method, "coopt"
            )
            rows.append((suite, task, method, against, ss.num_runs, point, lower, upper))
    return pd.DataFrame(rows, columns=list(IMPROVEMENT_COLUMNS)), missing


def missing_finals(trials: pd.DataFrame | None, runs: pd.DataFrame | None) -> list[str]:
    """The co-optimisation studies without final agents, each with the command that trains them."""
    tr, rn = coerce_trials(trials), coerce_runs(runs)
    finals = rn[(rn["phase"] == "final") & ~rn["failed"]]
    have = set(zip(finals["task"], finals["method"]))
    studies = tr[tr["method"].isin(COOPT_METHODS)][["task", "method"]].drop_duplicates()
    return [
        f"{task}/{method}: no final agents yet, so no probability of improvement (`sweeper final --task {task} "
        f"--method {method}`)"
        for task, method in sorted(map(tuple, studies.to_numpy()))
        if (task, method) not in have
    ]
