"""``sweeper report``: load the results and the Optuna trials, hand them to ``analysis``."""

from __future__ import annotations

import os

import optuna
import pandas as pd

from sweeper import progress as P
from sweeper.errors import UsageError
from sweeper.storage import open_storage, study_names


def trials_frame(storage) -> pd.DataFrame:
    """Every Optuna trial as rows ``study_name, task, method, number, value, state``."""
    rows = []
    for name in study_names(storage):
        study = optuna.load_study(study_name=name, storage=storage.optuna)
        task, _, method = name.partition("/")
        for t in study.get_trials(deepcopy=False):
            rows.append({"study_name": name, "task": task, "method": method, "number": t.number,
                         "value": t.value, "state": t.state.name})
    return pd.DataFrame(rows, columns=["study_name", "task", "method", "number", "value", "state"])


def run_report(storage: str | None, out: str, bounds: str, reps: int, seed: int) -> None:
    if bounds not in ("data", "paper"):
        raise UsageError(f"--bounds {bounds!r} is not allowed; allowed: data, paper")
    if reps <= 0:
        raise UsageError(f"--reps {reps} is not allowed; allowed: a positive integer")
    out = os.path.abspath(out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise UsageError(f"--out {out!r} exists and is not a directory")
    from analysis.report import write_report

    with open_storage(storage, create=False) as st:
        runs = st.results.runs_frame()
        evaluations = st.results.evaluations_frame()
        trials = trials_frame(st)
        label = st.results.label
    reference = None
    if bounds == "paper":
        from studies.reference import NORMALISATION_BOUNDS

        reference = dict(NORMALISATION_BOUNDS)
    os.makedirs(out, exist_ok=True)
    with P.console.status(f"computing the report ({reps} bootstrap repetitions)"):
        summary = write_report(runs, evaluations, trials, out, reference_bounds=reference, reps=reps, seed=seed)
    P.console.print(f"report of {label}: {len(summary.figures)} figures, {len(summary.tables)} tables in {out}")
    for line in summary.missing:
        P.console.print(f"  missing: {line}")
    P.console.print(f"open {os.path.join(out, 'index.html')}")
