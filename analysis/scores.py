"""rliable score matrices per suite: method -> ndarray of shape (num_runs x num_tasks).

Built from the final-phase agents of ``normalise``'d runs (failed runs left out, unscored ones
already 0). Rules, each reported in ``SuiteScores.missing`` / ``notes``:

* A method without any final agent in the suite is not compared.
* Only tasks with final agents for every compared method are used; the others are named.
* Tasks (and methods) may have different numbers of final seeds: every column is truncated to
  the smallest count in the suite, keeping the agents with the lowest seeds (an order unrelated
  to their scores), so each method's matrix is rectangular and all methods have the same shape.
* A task and method whose final agents hold more than one configuration (mixed by an older
  version or an import) is left out and named: its agents are not one method's result.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from analysis.frames import coerce_runs
from analysis.names import AGGREGATE_SUITES, METHODS, method_label, ordered, suite_label
from studies.hparams import with_legacy


@dataclass(frozen=True)
class SuiteScores:
    """Score matrices of one suite.

    scores: method -> (num_runs x num_tasks) normalised final scores; columns follow ``tasks``.
    run_ids: method -> the run id of each entry of ``scores`` (same shape), to fetch evaluations.
    missing: what could not be compared (methods or tasks without finals).
    notes: what was done to make the matrices (truncation of seeds).
    """

    suite: str
    tasks: tuple[str, ...]
    scores: Mapping[str, np.ndarray]
    run_ids: Mapping[str, np.ndarray] = field(default_factory=dict)
    missing: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def methods(self) -> tuple[str, ...]:
        return tuple(self.scores)

    @property
    def num_runs(self) -> int:
        return next(iter(self.scores.values())).shape[0] if self.scores else 0

    @property
    def empty(self) -> bool:
        return not self.scores or self.num_runs == 0 or not self.tasks


def suite_scores(
    normalised_runs: pd.DataFrame,
    suite: str,
    methods: Iterable[str] = METHODS,
    extra: Iterable[str] = (),
) -> SuiteScores:
    """The score matrices of ``suite`` for ``methods`` (those with finals), from ``normalise`` output.

    The tasks and the seeds per task are those that every method of ``methods`` with finals has;
    a method of ``extra`` (an opt-in outer method) is compared beside them only where it has at
    least as many final agents on each of those tasks, so that running it on some tasks, or with
    fewer seeds, never shrinks the protocol's comparison (``missing`` says why it is left out)."""
    df = coerce_runs(normalised_runs)
    label = suite_label(suite)
    finals = df[(df["phase"] == "final") & (df["suite"] == suite) & ~df["failed"]]
    if "normalised" in finals:
        finals = finals[finals["normalised"].notna()]
    else:
        finals = finals.iloc[0:0]
    missing: list[str] = []
    finals = _without_mixed(finals, label, missing)
    wanted = list(methods)
    present = [m for m in wanted if (finals["method"] == m).any()]
    if not present:
        return SuiteScores(suite, (), {}, {}, (f"{label}: no final agents for any method yet",))
    for m in wanted:
        if m not in present:
            missing.append(f"{label}: no final agents for {method_label(m)}; it is not compared")
    tasks_of = {m: set(finals.loc[finals["method"] == m, "task"]) for m in present}
    all_tasks = sorted(set().union(*tasks_of.values()))
    tasks = [t for t in all_tasks if all(t in tasks_of[m] for m in present)]
    for t in all_tasks:
        if t not in tasks:
            lacking = ", ".join(method_label(m) for m in present if t not in tasks_of[m])
            missing.append(
                f"{label}/{t}: no final agents for {lacking}; task left out of the "
                f"{label} aggregates"
            )
    if not tasks:
        return SuiteScores(suite, (), {}, {}, tuple(missing))

    finals = finals[finals["task"].isin(tasks)].sort_values(["seed", "id"], na_position="last")
    counts = finals[finals["method"].isin(present)].groupby(["method", "task"]).size()
    n = int(counts.min())
    for m in extra:
        if m in wanted or not (finals["method"] == m).any():
            continue
        have = finals[finals["method"] == m].groupby("task").size().reindex(tasks, fill_value=0)
        if int(have.min()) >= n:
            present.append(m)
            wanted.append(m)
            continue
        short = [t for t in tasks if have[t] < n]
        missing.append(
            f"{label}: {method_label(m)} has fewer than {n} final agents on {', '.join(short)} "
            f"(of the {len(tasks)} tasks compared); it is not in the {label} aggregates"
        )
    finals = finals[finals["method"].isin(present)]
    counts = finals.groupby(["method", "task"]).size()
    notes: list[str] = []
    if counts.max() != n:
        (m_low, t_low) = counts.idxmin()
        notes.append(
            f"{label}: final agents per task range from {n} to {int(counts.max())}; every task "
            f"is truncated to {n} (lowest seeds kept; fewest: {method_label(m_low)} on {t_low})"
        )
    scores: dict[str, np.ndarray] = {}
    ids: dict[str, np.ndarray] = {}
    for m in ordered(present, tuple(wanted)):
        cols, id_cols = [], []
        for t in tasks:
            group = finals[(finals["method"] == m) & (finals["task"] == t)].iloc[:n]
            cols.append(group["normalised"].to_numpy(dtype=float))
            id_cols.append(group["id"].to_numpy(dtype=object))
        scores[m] = np.stack(cols, axis=1)
        ids[m] = np.stack(id_cols, axis=1)
    return SuiteScores(suite, tuple(tasks), scores, ids, tuple(missing), tuple(notes))


def configuration_key(hyperparameters: Mapping) -> str:
    """One agent's configuration as comparable text (a record that predates a setting means its
    legacy value, ``studies.hparams.with_legacy``)."""
    return json.dumps(with_legacy(dict(hyperparameters or {})), sort_keys=True, default=str)


def _without_mixed(finals: pd.DataFrame, label: str, missing: list[str]) -> pd.DataFrame:
    """``finals`` less the (task, method) groups whose agents hold more than one configuration
    (finals mixed by an older version or an import): named in ``missing``, never aggregated."""
    if finals.empty:
        return finals
    keys = finals["hyperparameters"].map(configuration_key)
    counts = keys.groupby([finals["task"], finals["method"]]).nunique()
    mixed = counts[counts > 1]
    for (task, method), n in mixed.items():
        missing.append(
            f"{label}/{task}: the {method_label(method)} final agents hold {n} configurations; "
            "they are left out of the aggregates (train them again in another storage)"
        )
    if mixed.empty:
        return finals
    bad = pd.MultiIndex.from_frame(finals[["task", "method"]]).isin(mixed.index)
    return finals[~bad]


def all_suite_scores(
    normalised_runs: pd.DataFrame,
    suites: Iterable[str] = AGGREGATE_SUITES,
    methods: Iterable[str] = METHODS,
    extra: Iterable[str] = (),
) -> dict[str, SuiteScores]:
    """``suite_scores`` for each suite (the 'sanity' suite is not aggregated by default)."""
    methods, extra = tuple(methods), tuple(extra)
    return {s: suite_scores(normalised_runs, s, methods, extra) for s in suites}
