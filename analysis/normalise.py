"""Min/max normalisation of returns per task (the paper's section 4 procedure).

Bounds: per task, the min and max ``final_return`` over every agent in phases 'sweep' and
'final', of all methods, ignoring unscored agents and failed runs ('adhoc' runs never enter).
Alternatively the paper's published bounds (``reference``) replace the observed ones for the
tasks they cover, or (``finals_bounds_table``, ``--bounds finals``) the min and max over what
``sweeper export --format marl-eval`` writes; ``source`` says which.

Normalised score: ``(final_return - min) / (max - min)``, not clipped. Edge cases, chosen and
reported: an unscored FINAL agent counts as the task's minimum (0); an unscored SWEEP agent is
NaN, and so is its grid point; degenerate bounds (max == min) score every finite return 0 with
a warning; a task without any finite return has NaN bounds. docs/decisions/analysis.md has the
reasons.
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
FINALS = "finals"


def bounds_table(
    runs: pd.DataFrame | None,
    reference: Mapping[str, tuple[float, float]] | None = None,
    fallback: Mapping[str, tuple[float, float]] | None = None,
) -> pd.DataFrame:
    """Per-task normalisation bounds: DataFrame[task, suite, min, max, source, num_agents].

    One row per task present in ``runs`` (any phase). ``source`` is 'observed' (min/max over the
    ``num_agents`` sweep and final agents with a finite return) or 'reference' (the published
    bound from ``reference``; ``num_agents`` still counts the observed agents). ``fallback``: the
    published bounds of the tasks without a sweep agent with a finite return (a storage of
    paper-row finals alone, ``sweeper final --hparams paper``, has nothing to compute its own
    from but the finals compared), source 'reference'; the other tasks keep their observed ones.
    """
    df = coerce_runs(runs)
    df = df[df["task"].notna()]
    rows = []
    for task, group in df.groupby("task", sort=True):
        suite = group["suite"].dropna().iloc[0] if group["suite"].notna().any() else None
        pool = group[group["phase"].isin(BOUND_PHASES) & ~group["failed"]]["final_return"].dropna()
        swept = group[(group["phase"] == "sweep") & ~group["failed"]]["final_return"].notna().any()
        published = reference if reference is not None else (fallback if not swept else None)
        if published is not None and task in published:
            lo, hi = (float(v) for v in published[task])
            source = REFERENCE
        else:
            lo = float(pool.min()) if len(pool) else np.nan
            hi = float(pool.max()) if len(pool) else np.nan
            source = OBSERVED
        rows.append(
            {
                "task": task,
                "suite": suite,
                "min": lo,
                "max": hi,
                "source": source,
                "num_agents": int(len(pool)),
            }
        )
    table = pd.DataFrame(rows, columns=list(BOUNDS_COLUMNS))
    if len(table):
        order = {s: i for i, s in enumerate(ordered_suites(table["suite"].dropna()))}
        table = (
            table.assign(_o=table["suite"].map(order))
            .sort_values(["_o", "task"])
            .drop(columns="_o")
        )
    return table.reset_index(drop=True)


def finals_bounds_table(
    runs: pd.DataFrame | None, evaluations: pd.DataFrame | None
) -> pd.DataFrame:
    """Per-task bounds as marl-eval computes them from ``sweeper export --format marl-eval``:
    DataFrame[task, suite, min, max, source, num_agents], like ``bounds_table``.

    For a task with final agents (phase 'final', not failed): the min and max over their finite
    final returns and finite intermediate evaluations, every method's (marl-eval's
    ``data_process_pipeline`` takes the global min and max of the metric over every step and the
    absolute metrics of a task); source 'finals', num_agents the final agents. marl-eval divides
    by ``max - min + 1e-6``, so its scores differ from these by a relative 1e-6 / (max - min).
    Other tasks keep their observed bounds (``bounds_table``).
    """
    table = bounds_table(runs)
    df = coerce_runs(runs)
    finals = df[(df["phase"] == "final") & ~df["failed"] & df["task"].notna()]
    if not len(table) or not len(finals):
        return table
    ev = coerce_evaluations(evaluations)
    ev = ev[ev["run_id"].isin(finals["id"])]
    values = pd.concat(
        [
            pd.DataFrame({"task": finals["task"], "value": finals["final_return"]}),
            pd.DataFrame(
                {
                    "task": ev["run_id"].map(dict(zip(finals["id"], finals["task"]))),
                    "value": ev["mean_return"],
                }
            ),
        ],
        ignore_index=True,
    ).dropna()
    lo, hi = values.groupby("task")["value"].min(), values.groupby("task")["value"].max()
    agents = finals.groupby("task").size()
    use = table["task"].isin(lo.index)
    table.loc[use, "min"] = table.loc[use, "task"].map(lo).astype(float)
    table.loc[use, "max"] = table.loc[use, "task"].map(hi).astype(float)
    table.loc[use, "source"] = FINALS
    table.loc[use, "num_agents"] = table.loc[use, "task"].map(agents).astype(int)
    return table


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
    df["normalised"] = (
        _scale(df["final_return"], df["task"], bounds) if len(df) else pd.Series(dtype=float)
    )
    df["counted_as_min"] = (df["unscored"] & (df["phase"] == "final")).astype(bool)
    df.loc[df["counted_as_min"], "normalised"] = 0.0
    return df


def normalise_evaluations(
    evaluations: pd.DataFrame | None, runs: pd.DataFrame | None, bounds: pd.DataFrame
) -> pd.DataFrame:
    """``evaluations`` joined with the run's task, suite, method and phase, plus 'normalised'.

    Intermediate returns use the task's final-return bounds. A non-finite intermediate return
    (the agent diverged) counts as the task minimum, 0, as a diverged final agent does.
    """
    ev = coerce_evaluations(evaluations)
    meta = coerce_runs(runs)[["id", "task", "suite", "method", "phase"]].rename(
        columns={"id": "run_id"}
    )
    ev = ev.merge(meta, on="run_id", how="inner")
    ev["normalised"] = (
        _scale(ev["mean_return"], ev["task"], bounds) if len(ev) else pd.Series(dtype=float)
    )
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
            rows.append(
                {
                    "suite": suite,
                    "method": method,
                    "agents": int((~group["failed"]).sum()),
                    "diverged": int((group["diverged"] & ~group["failed"]).sum()),
                    "unscored": int(group["unscored"].sum()),
                    "failed": int(group["failed"].sum()),
                }
            )
    return pd.DataFrame(
        rows, columns=["suite", "method", "agents", "diverged", "unscored", "failed"]
    )


def bounds_warnings(bounds: pd.DataFrame, normalised_runs: pd.DataFrame | None = None) -> list[str]:
    """Human-readable warnings about the bounds: degenerate, unknown, or exceeded by agents."""
    out = []
    for row in bounds.itertuples(index=False):
        if not (np.isfinite(row.min) and np.isfinite(row.max)):
            out.append(
                f"{row.task}: no sweep or final agent with a finite return, so no "
                "normalisation bounds; its scores are unknown (unscored finals count as 0)"
            )
        elif row.max == row.min:
            out.append(
                f"{row.task}: degenerate bounds (min = max = {row.min:g}); every score of "
                "this task is set to 0"
            )
    if (
        normalised_runs is not None
        and len(bounds)
        and bounds["source"].isin([REFERENCE, FINALS]).any()
    ):
        df = normalised_runs
        ref_tasks = set(bounds.loc[bounds["source"].isin([REFERENCE, FINALS]), "task"])
        scored = df[
            df["task"].isin(ref_tasks) & df["phase"].isin(BOUND_PHASES) & df["final_return"].notna()
        ]
        outside = scored[(scored["normalised"] < 0) | (scored["normalised"] > 1)]
        for task, group in outside.groupby("task"):
            published = (bounds.loc[bounds["task"] == task, "source"] == REFERENCE).all()
            which = "published" if published else "final agents'"
            out.append(
                f"{task}: {len(group)} agents score outside the {which} bounds "
                f"(normalised {group['normalised'].min():.3f} to {group['normalised'].max():.3f}; not clipped)"
            )
    return out


PAPER_TABLE = (
    'the paper\'s table "Minimum and maximum returns used for normalization" '
    "(studies/reference.py NORMALISATION_BOUNDS)"
)
"""Where the published bounds come from, as the report names them."""


def normalisation_label(
    bounds: pd.DataFrame, tasks: list[str] | tuple[str, ...] | None = None, fallback: bool = False
) -> str:
    """How the scores of ``tasks`` (default all) were normalised, for figure titles. ``fallback``:
    the published bounds stand in for a storage without the sweep agents to compute its own."""
    rows = bounds if tasks is None else bounds[bounds["task"].isin(list(tasks))]
    sources = set(rows["source"])
    if fallback and REFERENCE in sources:
        where = "" if sources == {REFERENCE} else "; observed min/max elsewhere"
        return f"normalised to the paper's published bounds (no sweep agents here{where})"
    if sources == {REFERENCE}:
        return "normalised to the paper's published bounds"
    if REFERENCE in sources:
        return "normalised to the paper's published bounds (observed min/max where unpublished)"
    if sources == {FINALS}:
        return "normalised to task min/max over the final agents (marl-eval's)"
    if FINALS in sources:
        return (
            "normalised to task min/max over the final agents (marl-eval's; all agents where none)"
        )
    return "normalised to task min/max over all agents"


def describe_bounds(bounds: pd.DataFrame, fallback: bool = False) -> str:
    """One sentence on where the bounds come from, for the report (``fallback``: as
    ``normalisation_label``)."""
    if fallback and (bounds["source"] == REFERENCE).any():
        ref = bounds.loc[bounds["source"] == REFERENCE, "task"].tolist()
        rest = bounds.loc[bounds["source"] != REFERENCE, "task"].tolist()
        others = (
            f" The other {len(rest)} ({', '.join(rest)}) use the min/max final return over every sweep and "
            "final agent of the task."
            if rest
            else ""
        )
        return (
            f"{len(ref)} of {len(bounds)} tasks ({', '.join(ref)}) have no sweep agents in this storage to "
            f"compute their own bounds, so they use the paper's published min/max bounds, from {PAPER_TABLE}."
            + others
        )
    if not len(bounds):
        return "No tasks, so no normalisation bounds."
    n_ref = int((bounds["source"] == REFERENCE).sum())
    n_finals = int((bounds["source"] == FINALS).sum())
    if n_finals:
        rest = bounds.loc[bounds["source"] != FINALS, "task"].tolist()
        others = (
            f"; the other {len(rest)} ({', '.join(rest)}), without final agents, the min/max final return "
            "over every sweep agent of the task"
            if rest
            else ""
        )
        return (
            f"{n_finals} of {len(bounds)} tasks use the min/max over their final agents' final returns and "
            "intermediate evaluations (all methods; failed runs excluded), the bounds marl-eval computes from "
            f"`sweeper export --format marl-eval` (`--bounds finals`){others}."
        )
    suites = ", ".join(suite_label(s) for s in ordered_suites(bounds["suite"].dropna()))
    if n_ref == len(bounds):
        return f"All {n_ref} tasks ({suites}) use the paper's published min/max bounds, from {PAPER_TABLE}."
    if n_ref:
        rest = len(bounds) - n_ref
        return (
            f"{n_ref} of {len(bounds)} tasks use the paper's published min/max bounds, from {PAPER_TABLE}; the other "
            f"{rest} ({', '.join(bounds.loc[bounds['source'] != REFERENCE, 'task'])}) "
            f"{'use' if rest > 1 else 'uses'} the min/max final return over every sweep and final agent "
            "of the task."
        )
    return (
        "Every task uses the min/max final return over every sweep and final agent of the task "
        "(all methods; 'adhoc' runs, diverged agents and failed runs excluded)."
    )
