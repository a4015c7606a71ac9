"""What a storage's studies hold, per study: trials by state against the target, best value,
final agents stored and an ETA of the target, without printing (``sweeper status`` shows it as a
table, ``sweeper.api.studies`` as a frame)."""

from __future__ import annotations

import datetime as dt
import statistics
from collections.abc import Sequence

import optuna
from optuna.trial import TrialState

from sweeper.state import study_files
from sweeper.state.storage import open_storage, study_names

MAX_ETA_SECONDS = (
    100 * 365 * 86400
)  # beyond a century an ETA means nothing (and timedelta overflows)


def _eta(trials: list[optuna.trial.FrozenTrial], remaining: int) -> str:
    if remaining <= 0:
        return "done"
    seconds = _eta_seconds(trials, remaining)
    if seconds is None:
        return "?"
    return str(dt.timedelta(seconds=round(seconds))) if seconds < MAX_ETA_SECONDS else "> 100 years"


def _eta_seconds(trials: list[optuna.trial.FrozenTrial], remaining: int) -> float | None:
    """Seconds until ``remaining`` more trials complete at the study's rate so far (0 when none
    remain; None before a first COMPLETE trial)."""
    if remaining <= 0:
        return 0.0
    durations = [
        (t.datetime_complete - t.datetime_start).total_seconds()
        for t in trials
        if t.state == TrialState.COMPLETE and t.datetime_complete and t.datetime_start
    ]
    if not durations:
        return None
    # trials of one batch finish together: use the completion-time span for throughput when possible
    done = sorted(
        t.datetime_complete
        for t in trials
        if t.state == TrialState.COMPLETE and t.datetime_complete
    )
    starts = [t.datetime_start for t in trials if t.datetime_start]
    span = (done[-1] - min(starts)).total_seconds() if done and starts else 0.0
    per_trial = span / len(done) if span > 0 else statistics.fmean(durations)
    return round(per_trial * remaining, 1)


def study_rows(storage: str | None, tasks: Sequence[str] = ()) -> tuple[list[dict], str]:
    """Per study of the storage (of ``tasks`` only, if given), one dict: ``task, study, preset,
    complete, target, running, waiting, failed, pruned, best, finals, eta`` (the trial counts by
    state, ``pruned`` those a ``--pruner`` stopped;
    ``best``: the highest COMPLETE value, None before one; ``finals``: final agents stored; ``eta``:
    of the target, as text; ``eta_s``: the same in seconds, None when unknown; ``study_files``: the
    ``--config`` files it was started and resumed with, oldest first, each ``path, sha256, keys,
    text``: ``sweeper.state.study_files``), and the storage's label. Prints nothing
    (``sweeper.api.studies``)."""
    rows = []
    with open_storage(storage, create=False) as st:
        for name in study_names(st):
            if tasks and name.split("/")[0] not in tasks:
                continue
            study = optuna.load_study(study_name=name, storage=st.optuna)
            trials = study.get_trials(deepcopy=False)
            count = {s: sum(t.state == s for t in trials) for s in TrialState}
            try:
                target = int(study.user_attrs.get("target", count[TrialState.COMPLETE]))
            except (TypeError, ValueError):
                target = count[TrialState.COMPLETE]
            complete = [t for t in trials if t.state == TrialState.COMPLETE]
            best = max((t.value for t in complete if t.value is not None), default=None)
            task = study.user_attrs.get("task", name.split("/")[0])
            finals = st.results.count_runs(study_name=name, phase="final")
            rows.append(
                {
                    "task": task,
                    "study": name,
                    "preset": study.user_attrs.get("preset", "?"),
                    "complete": count[TrialState.COMPLETE],
                    "target": target,
                    "running": count[TrialState.RUNNING],
                    "waiting": count[TrialState.WAITING],
                    "failed": count[TrialState.FAIL],
                    "pruned": count[TrialState.PRUNED],
                    "best": best,
                    "finals": finals,
                    "eta": _eta(trials, target - count[TrialState.COMPLETE]),
                    "eta_s": _eta_seconds(trials, target - count[TrialState.COMPLETE]),
                    "study_files": [f.record() for f in study_files.recorded(study.user_attrs)],
                }
            )
        label = st.results.label
    return rows, label
