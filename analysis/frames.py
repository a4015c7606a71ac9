"""The input tables' columns, and their coercion into one canonical form.

Every public function of the package accepts the tables as they come from the database layer
(possibly empty, possibly without some columns, hyperparameters as dicts or JSON strings,
``final_return`` as None or NaN for diverged agents) and calls these first. Coercion is
idempotent and never raises on missing columns: they are added, empty.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd

RUN_COLUMNS: tuple[str, ...] = (
    "id",
    "study_name",
    "trial_number",
    "task",
    "suite",
    "method",
    "phase",
    "seed",
    "hyperparameters",
    "total_timesteps",
    "final_return",
    "status",
    "wall_seconds",
    "created_at",
)
EVALUATION_COLUMNS: tuple[str, ...] = ("run_id", "step", "mean_return")
TRIAL_COLUMNS: tuple[str, ...] = (
    "study_name",
    "task",
    "method",
    "number",
    "value",
    "state",
    "params",
    "freeze_at",
)


def _with_columns(df: pd.DataFrame | None, columns: tuple[str, ...]) -> pd.DataFrame:
    if df is None:
        df = pd.DataFrame()
    out = df.copy()
    for col in columns:
        if col not in out.columns:
            out[col] = pd.Series([None] * len(out), index=out.index, dtype=object)
    return out.reset_index(drop=True)


def _as_dict(value: Any) -> dict[str, Any]:
    if isinstance(value, dict):
        return value
    if isinstance(value, str):
        try:
            parsed = json.loads(value)
        except ValueError:
            return {}
        return parsed if isinstance(parsed, dict) else {}
    return {}


def _finite_float(series: pd.Series) -> pd.Series:
    values = pd.to_numeric(series, errors="coerce").astype(float)
    return values.where(np.isfinite(values))


def coerce_runs(runs: pd.DataFrame | None) -> pd.DataFrame:
    """``runs`` with every RUN_COLUMN, plus two derived boolean columns.

    final_return: float, NaN where it was None/NaN/inf.
    hyperparameters: always a dict (JSON strings are parsed; anything else becomes {}).
    failed: status == 'failed' (an infrastructure failure: not an agent, left out everywhere).
    diverged: status == 'diverged' (its training became NaN/inf at some point). Such an agent is
      still scored by its best finite evaluated parameters, like any other.
    unscored: no finite final_return on a run that did not fail: the agent never had a finite
      evaluation (its trial FAILed; a final one counts as its task's minimum).
    """
    if runs is not None and all(
        c in runs.columns for c in ("diverged", "failed", "unscored", *RUN_COLUMNS)
    ):
        return runs  # already coerced
    df = _with_columns(runs, RUN_COLUMNS)
    df["final_return"] = _finite_float(df["final_return"])
    df["hyperparameters"] = [_as_dict(v) for v in df["hyperparameters"]]
    for col in ("task", "suite", "method", "phase", "status", "study_name"):
        df[col] = df[col].astype(object).where(df[col].notna(), None)
    df["seed"] = pd.to_numeric(df["seed"], errors="coerce")
    df["trial_number"] = pd.to_numeric(df["trial_number"], errors="coerce")
    df["failed"] = (df["status"] == "failed").astype(bool)
    df["diverged"] = (df["status"] == "diverged").astype(bool)
    df["unscored"] = (df["final_return"].isna() & ~df["failed"]).astype(bool)
    return df


def coerce_evaluations(evaluations: pd.DataFrame | None) -> pd.DataFrame:
    """``evaluations`` with run_id, step (float) and mean_return (float, NaN if not finite)."""
    df = _with_columns(evaluations, EVALUATION_COLUMNS)
    df["step"] = pd.to_numeric(df["step"], errors="coerce").astype(float)
    df["mean_return"] = _finite_float(df["mean_return"])
    return df


def coerce_trials(trials: pd.DataFrame | None) -> pd.DataFrame:
    """``trials`` with every TRIAL_COLUMN; value is float, state an upper-case string, params a dict
    (JSON strings are parsed; anything else becomes {}), freeze_at a float (NaN where absent)."""
    df = _with_columns(trials, TRIAL_COLUMNS)
    df["value"] = _finite_float(df["value"])
    df["number"] = pd.to_numeric(df["number"], errors="coerce")
    df["params"] = [_as_dict(v) for v in df["params"]]
    df["freeze_at"] = pd.to_numeric(df["freeze_at"], errors="coerce").astype(float)
    df["state"] = [
        str(s).upper().replace("TRIALSTATE.", "") if s is not None else None for s in df["state"]
    ]
    if df["task"].isna().any() and len(df):
        # study names are '{task}/{method}': recover task and method from them where absent
        named = df["study_name"].notna()
        parts = df["study_name"].astype(str).str.split("/", n=1, expand=True)
        if parts.shape[1] == 2:
            df["task"] = df["task"].where(df["task"].notna() | ~named, parts[0])
            df["method"] = df["method"].where(df["method"].notna() | ~named, parts[1])
    return df
