"""``sweeper report``: load the results, the Optuna trials and the provenance the storage records
(the studies' attributes, the hosts that did the work), hand them to ``analysis``."""

from __future__ import annotations

import os

import optuna
import pandas as pd

from sweeper.commands import console as P
from sweeper.errors import UsageError
from sweeper.state.storage import open_storage, study_names


TRIAL_COLUMNS = ["study_name", "task", "method", "number", "value", "state", "params", "freeze_at"]


def _freeze_at(studies: dict[str, optuna.Study], task: str) -> int | None:
    """The freeze point of ``task``'s baseline: the ``--freeze-at`` its grids recorded (the most
    common), else the one its frozen base was stored under (the largest), else None."""
    def number(value) -> int | None:
        try:
            n = int(value)
        except (TypeError, ValueError):
            return None
        return n if n > 0 else None

    grids = [number(s.user_attrs.get("freeze_at")) for name, s in studies.items()
             if name.partition("/")[0] == task and name.partition("/")[2] != "baseline"]
    grids = [n for n in grids if n is not None]
    if grids:
        return max(set(grids), key=lambda n: (grids.count(n), n))
    baseline = studies.get(f"{task}/baseline")
    frozen = baseline.user_attrs.get("frozen_base") if baseline is not None else None
    keys = [n for n in map(number, frozen) if n is not None] if isinstance(frozen, dict) else []
    return max(keys) if keys else None


def load_studies(storage) -> dict[str, optuna.Study]:
    return {name: optuna.load_study(study_name=name, storage=storage.optuna) for name in study_names(storage)}


def trials_frame(storage, studies: dict[str, optuna.Study] | None = None) -> pd.DataFrame:
    """Every Optuna trial as rows ``study_name, task, method, number, value, state, params, freeze_at``
    (params: the trial's Optuna parameters; freeze_at: on baseline trials, the task's freeze point,
    see ``_freeze_at``; None elsewhere)."""
    studies = load_studies(storage) if studies is None else studies
    rows = []
    for name, study in studies.items():
        task, _, method = name.partition("/")
        freeze_at = _freeze_at(studies, task) if method == "baseline" else None
        for t in study.get_trials(deepcopy=False):
            rows.append({"study_name": name, "task": task, "method": method, "number": t.number,
                         "value": t.value, "state": t.state.name, "params": dict(t.params), "freeze_at": freeze_at})
    return pd.DataFrame(rows, columns=TRIAL_COLUMNS)


def provenance(storage, studies: dict[str, optuna.Study]):
    """The reproducibility card's input beyond the tables: each study's ``user_attrs``, the hosts of
    the workers that did the leased work (None where the storage cannot say: a version-1 database
    has no workers table), and the software versions installed here."""
    from analysis.card import HOST_COLUMNS, Provenance, installed_versions
    from db import StorageError

    try:
        hosts = pd.DataFrame(storage.leases.done_hosts(), columns=list(HOST_COLUMNS))
    except StorageError:
        hosts = None
    return Provenance(studies={name: dict(s.user_attrs) for name, s in studies.items()}, hosts=hosts,
                      versions=installed_versions())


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
        studies = load_studies(st)
        trials = trials_frame(st, studies)
        prov = provenance(st, studies)
        label = st.results.label
    reference = None
    if bounds == "paper":
        from studies.reference import NORMALISATION_BOUNDS

        reference = dict(NORMALISATION_BOUNDS)
    os.makedirs(out, exist_ok=True)
    with P.console.status(f"computing the report ({reps} bootstrap repetitions)"):
        summary = write_report(runs, evaluations, trials, out, reference_bounds=reference, reps=reps, seed=seed,
                               provenance=prov)
    P.console.print(f"report of {label}: {len(summary.figures)} figures, {len(summary.tables)} tables in {out}")
    for line in summary.missing:
        P.console.print(f"  missing: {line}")
    P.console.print(f"open {os.path.join(out, 'index.html')}")
