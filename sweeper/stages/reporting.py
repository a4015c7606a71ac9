"""The report's inputs and its writing, without printing: the results, the Optuna trials and the
provenance the storage records (the studies' attributes, the hosts that did the work), handed to
``analysis`` (``sweeper report`` and ``sweeper.api.report`` call :func:`make_report`)."""

from __future__ import annotations

import os

import optuna
import pandas as pd

import db.optuna_rows
from studies import paper_finals
from sweeper import limits
from sweeper.errors import UsageError
from sweeper.state.storage import open_storage, study_names

TRIAL_COLUMNS = ["study_name", "task", "method", "number", "value", "state", "params", "freeze_at"]
FINALS: tuple[str, ...] = paper_finals.SHOWN
"""``--finals``: the kind of final agents the report shows (``analysis.finals_kind``); never both."""
BOUNDS: tuple[str, ...] = ("data", "paper", "finals")
"""``--bounds``: per task min/max over every sweep and final agent (the paper's procedure) | the paper's
published bounds | over the final agents' returns and evaluations, as marl-eval normalises
``sweeper export --format marl-eval`` (``analysis.normalise.finals_bounds_table``)."""
MAX_REPS = 1_000_000
"""``--reps``: bootstrap repetitions, 1..MAX_REPS (each holds a resample of every agent's score)."""


def _freeze_at(studies: dict[str, optuna.Study], task: str) -> int | None:
    """The freeze point of ``task``'s baseline: the ``--freeze-at`` its grids recorded (the most
    common), else the one its frozen base was stored under (the largest), else None."""

    def number(value) -> int | None:
        try:
            n = int(value)
        except (TypeError, ValueError):
            return None
        return n if n > 0 else None

    grids = [
        number(s.user_attrs.get("freeze_at"))
        for name, s in studies.items()
        if name.partition("/")[0] == task and name.partition("/")[2] != "baseline"
    ]
    grids = [n for n in grids if n is not None]
    if grids:
        return max(set(grids), key=lambda n: (grids.count(n), n))
    baseline = studies.get(f"{task}/baseline")
    frozen = baseline.user_attrs.get("frozen_base") if baseline is not None else None
    keys = [n for n in map(number, frozen) if n is not None] if isinstance(frozen, dict) else []
    return max(keys) if keys else None


def load_studies(storage) -> dict[str, optuna.Study]:
    return {
        name: optuna.load_study(study_name=name, storage=storage.optuna)
        for name in study_names(storage)
    }


def trials_frame(storage, studies: dict[str, optuna.Study] | None = None) -> pd.DataFrame:
    """Every Optuna trial as rows ``study_name, task, method, number, value, state, params, freeze_at``
    (params: the trial's Optuna parameters; freeze_at: on baseline trials, the task's freeze point,
    see ``_freeze_at``; None elsewhere)."""
    studies = load_studies(storage) if studies is None else studies
    with (
        storage.optuna.engine.connect() as conn
    ):  # the rows alone: Optuna's get_trials builds every fact
        trials = db.optuna_rows.trial_rows(conn)
    distributions: dict[str, optuna.distributions.BaseDistribution] = {}

    def external(value: float, dist_json: str):
        if dist_json not in distributions:
            distributions[dist_json] = optuna.distributions.json_to_distribution(dist_json)
        return distributions[dist_json].to_external_repr(value)

    freeze = {
        name: _freeze_at(studies, name.partition("/")[0])
        for name in studies
        if name.endswith("/baseline")
    }
    rows = []
    for t in trials:
        if t.study_name not in studies:
            continue
        task, _, method = t.study_name.partition("/")
        rows.append(
            {
                "study_name": t.study_name,
                "task": task,
                "method": method,
                "number": t.number,
                "value": t.value,
                "state": t.state,
                "params": {k: external(v, d) for k, (v, d) in t.params.items()},
                "freeze_at": freeze.get(t.study_name) if method == "baseline" else None,
            }
        )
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
    return Provenance(
        studies={name: dict(s.user_attrs) for name, s in studies.items()},
        hosts=hosts,
        versions=installed_versions(),
    )


def make_report(
    storage: str | None,
    out: str,
    bounds: str = "data",
    reps: int = 2000,
    seed: int = 0,
    finals: str = "auto",
):
    """Validate the options, load the storage and write the report into ``out`` (made if missing):
    ``(analysis.report.ReportSummary, the storage's label)``. ``finals``: the kind of final agents
    shown (``FINALS``). With ``bounds`` 'data', the tasks without sweep agents to compute their own
    bounds use the paper's (``studies.reference.NORMALISATION_BOUNDS``), and the report says so.
    Prints nothing (``sweeper.api.report``)."""
    if bounds not in BOUNDS:
        raise UsageError(f"--bounds {bounds!r} is not allowed; allowed: {', '.join(BOUNDS)}")
    if finals not in FINALS:
        raise UsageError(
            f"--finals {finals!r} is not allowed; allowed: {' | '.join(FINALS)} (auto: the tuned "
            "finals, or the paper-row ones where the storage holds only those)"
        )
    reps = limits.count(reps, "--reps", MAX_REPS)
    seed = limits.seed(seed)
    out = os.path.abspath(limits.text(out, "--out", "a directory"))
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
    from studies.reference import NORMALISATION_BOUNDS

    reference = dict(NORMALISATION_BOUNDS) if bounds == "paper" else None
    fallback = dict(NORMALISATION_BOUNDS) if bounds == "data" else None
    os.makedirs(out, exist_ok=True)
    summary = write_report(
        runs,
        evaluations,
        trials,
        out,
        reference_bounds=reference,
        reps=reps,
        seed=seed,
        provenance=prov,
        finals_bounds=bounds == "finals",
        finals=finals,
        fallback_bounds=fallback,
    )
    return summary, label
