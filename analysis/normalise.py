"""Min/max normalisation of returns per task (the paper's section 4 procedure).

Bounds: for each task, the minimum and maximum ``final_return`` over every agent of that task in
phases 'sweep' and 'final', of all methods (baseline and grid sweeps included), ignoring unscored
agents (no finite evaluation ever) and failed runs; an agent that diverged after its best
evaluation is scored by it and counts like any other. 'adhoc' runs never enter the bounds. Alternatively the
paper's published bounds (``reference``: task -> (min, max)) replace the observed ones for the
tasks they cover; other tasks keep their observed bounds (``source`` says which).

Normalised score: ``(final_return - min) / (max - min)``, not clipped (with published bounds a
score may fall outside [0, 1]; the optimality gap clips at 1 as rliable does).

Edge cases, chosen and reported:
* An unscored FINAL agent (no finite evaluation ever) counts as the task's minimum: normalised 0
  (``counted_as_min``). The report counts them per suite and method (``diverged_finals``).
* An unscored SWEEP agent is NaN, and so is its grid point (its trial FAILed): white in the
  sensitivity plots, as in the paper's.
* Degenerate bounds (max == min: every agent scored the same, or one agent only): every finite
  score of the task is 0 (like the minimum, so that "nothing to tell apart" never looks like a
  success), and ``degenerate_warnings`` says so in the report.
* A task without any finite return (and no published bound) has NaN bounds; its unscored finals
  are still 0, anything else is NaN.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from analysis.frames import coerce_evaluations, coerce_runs
from analysis.names import ordered_methods, ordered_suites, suite_label

BOUND_PHASES: tuple[str, ...] = ("sweep", "final")
BOUNDS_COLUMNS: tuple[str, ...] = ("task", "suite", "min", "max", "source", "num_agents")
OBSERVED = "observed"
REFERENCE = "reference"


def bounds_table(runs: pd.DataFrame | None,
                 reference: Mapping[str, tuple[float, float]] | None = None) -> pd.DataFrame:
    """Per-task normalisation bounds: DataFrame[task, suite, min, max, source, num_agents].

    One row per task present in ``runs`` (any phase). ``source`` is 'observed' (min/max over the
    ``num_agents`` sweep and final agents with a finite return) or 'reference' (the published
    bound from ``reference``; ``num_agents`` still counts the observed agents).
    """
    df = coerce_runs(runs)
    df = df[df["task"].notna()]
    rows = []
    for task, group in df.groupby("task", sort=True):
        suite = group["suite"].dropna().iloc[0] if group["suite"].notna().any() else None
        pool = group[group["phase"].isin(BOUND_PHASES) & ~group["failed"]]["final_return"].dropna()
        if reference is not None and task in reference:
            lo, hi = (float(v) for v in reference[task])
            source = REFERENCE
        else:
            lo = float(pool.min()) if len(pool) else np.nan
            hi = float(pool.max()) if len(pool) else np.nan
            source = OBSERVED
        rows.append({"task": task, "suite": suite, "min": lo, "max": hi, "source": source,
                     "num_agents": int(len(pool))})
    table = pd.DataFrame(rows, columns=list(BOUNDS_COLUMNS))
    if len(table):
        order = {s: i for i, s in enumerate(ordered_suites(table["suite"].dropna()))}
        table = table.assign(_o=table["suite"].map(order)).sort_values(["_o", "task"]).drop(columns="_o")
    return table.reset_index(drop=True)


def _scale(values: pd.Series, tasks: pd.Series, bounds: pd.DataFrame) -> pd.Series:
    by_task = bounds.set_index("task") if len(bounds) else pd.DataFrame(columns=["min", "max"])
    lo = tasks.map(by_task["min"]).astype(float)
    hi = tasks.map(by_task["max"]).astype(float)
    span = hi - lo
    scaled = (values - lo) / span.where(span > 0)
    degenerate = (span == 0) & values.notna()
    return scaled.where(~degenerate, 0.0)


def normalise(runs: pd.DataFrame | None, bounds: pd.DataFrame) -> pd.DataFrame:
    """``runs`` (coerced) with columns 'normalised' and 'counted_as_min'.

    counted_as_min: an unscored final agent, normalised 0. Unscored sweep/adhoc agents and failed
    runs are NaN, as are tasks missing from ``bounds``.
    """
    df = coerce_runs(runs).copy()
    df["normalised"] = _scale(df["final_return"], df["task"], bounds) if len(df) else pd.Series(dtype=float)
    df["counted_as_min"] = (df["unscored"] & (df["phase"] == "final")).astype(bool)
    df.loc[df["counted_as_min"], "normalised"] = 0.0
    return df


def normalise_evaluations(evaluations: pd.DataFrame | None, runs: pd.DataFrame | None,
                          bounds: pd.DataFrame) -> pd.DataFrame:
    """``evaluations`` joined with the run's task, suite, method and phase, plus 'normalised'.

    Intermediate returns use the task's final-return bounds. A non-finite intermediate return
    (the agent diverged) counts as the task minimum, 0, as a diverged final agent does.
    """
    ev = coerce_evaluations(evaluations)
    meta = coerce_runs(runs)[["id", "task", "suite", "method", "phase"]].rename(columns={"id": "run_id"})
    ev = ev.merge(meta, on="run_id", how="inner")
    ev["normalised"] = _scale(ev["mean_return"], ev["task"], bounds) if len(ev) else pd.Series(dtype=float)
    known = ev["task"].map(bounds.set_index("task")["min"] if len(bounds) else {}).notna()
    ev.loc[ev["mean_return"].isna() & known, "normalised"] = 0.0
    return ev


def diverged_finals(normalised_runs: pd.DataFrame) -> pd.DataFrame:
    """Final agents per suite and method: DataFrame[suite, method, agents, diverged, unscored, failed].

    ``diverged`` agents diverged at some point and are scored by their best finite evaluated
    parameters; ``unscored`` ones never had a finite evaluation and count as the task minimum in
    the aggregates; ``failed`` runs are left out of them.
    """
    df = coerce_runs(normalised_runs)
    finals = df[df["phase"] == "final"]
    rows = []
    for suite in ordered_suites(finals["suite"].dropna()):
        in_suite = finals[finals["suite"] == suite]
        for method in ordered_methods(in_suite["method"].dropna()):
            group = in_suite[in_suite["method"] == method]
            rows.append({"suite": suite, "method": method, "agents": int((~group["failed"]).sum()),
                         "diverged": int((group["diverged"] & ~group["failed"]).sum()),
                         "unscored": int(group["unscored"].sum()),
                         "failed": int(group["failed"].sum())})
    return pd.DataFrame(rows, columns=["suite", "method", "agents", "diverged", "unscored", "failed"])


def bounds_warnings(bounds: pd.DataFrame, normalised_runs: pd.DataFrame | None = None) -> list[str]:
    """Human-readable warnings about the bounds: degenerate, unknown, or exceeded by agents."""
    out = []
    for row in bounds.itertuples(index=False):
        if not (np.isfinite(row.min) and np.isfinite(row.max)):
            out.append(f"{row.task}: no sweep or final agent with a finite return, so no "
                       "normalisation bounds; its scores are unknown (unscored finals count as 0)")
        elif row.max == row.min:
            out.append(f"{row.task}: degenerate bounds (min = max = {row.min:g}); every score of "
                       "this task is set to 0")
    if normalised_runs is not None and len(bounds) and (bounds["source"] == REFERENCE).any():
        df = normalised_runs
        ref_tasks = set(bounds.loc[bounds["source"] == REFERENCE, "task"])
        scored = df[df["task"].isin(ref_tasks) & df["phase"].isin(BOUND_PHASES) & df["final_return"].notna()]
        outside = scored[(scored["normalised"] < 0) | (scored["normalised"] > 1)]
        for task, group in outside.groupby("task"):
            out.append(f"{task}: {len(group)} agents score outside the published bounds "
                       f"(normalised {group['normalised'].min():.3f} to {group['normalised'].max():.3f}; not clipped)")
    return out


def normalisation_label(bounds: pd.DataFrame, tasks: list[str] | tuple[str, ...] | None = None) -> str:
    """How the scores of ``tasks`` (default all) were normalised, for figure titles."""
    rows = bounds if tasks is None else bounds[bounds["task"].isin(list(tasks))]
    sources = set(rows["source"])
    if sources == {REFERENCE}:
        return "normalised to the paper's published bounds"
    if REFERENCE in sources:
        return "normalised to the paper's published bounds (observed min/max where unpublished)"
    return "normalised to task min/max over all agents"


def describe_bounds(bounds: pd.DataFrame) -> str:
    """One sentence on where the bounds come from, for the report."""
    if not len(bounds):
        return "No tasks, so no normalisation bounds."
    n_ref = int((bounds["source"] == REFERENCE).sum())
    suites = ", ".join(suite_label(s) for s in ordered_suites(bounds["suite"].dropna()))
    if n_ref == len(bounds):
        return f"All {n_ref} tasks ({suites}) use the paper's published min/max bounds."
    if n_ref:
        rest = len(bounds) - n_ref
        return (f"{n_ref} of {len(bounds)} tasks use the paper's published min/max bounds; the other "
                f"{rest} ({', '.join(bounds.loc[bounds['source'] != REFERENCE, 'task'])}) "
                f"{'use' if rest > 1 else 'uses'} the min/max final return over every sweep and final agent "
                "of the task.")
    return ("Every task uses the min/max final return over every sweep and final agent of the task "
            "(all methods; 'adhoc' runs, diverged agents and failed runs excluded).")
