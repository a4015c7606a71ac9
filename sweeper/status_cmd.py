"""``sweeper status``: per task and study, trials against the target, best value, ETA."""

from __future__ import annotations

import datetime as dt
import statistics

import optuna
from optuna.trial import TrialState
from rich.table import Table

from sweeper import progress as P
from sweeper.storage import open_storage, study_names


MAX_ETA_SECONDS = 100 * 365 * 86400  # beyond a century an ETA means nothing (and timedelta overflows)


def _eta(trials: list[optuna.trial.FrozenTrial], remaining: int) -> str:
    durations = [(t.datetime_complete - t.datetime_start).total_seconds() for t in trials
                 if t.state == TrialState.COMPLETE and t.datetime_complete and t.datetime_start]
    if remaining <= 0:
        return "done"
    if not durations:
        return "?"
    # trials of one batch finish together: use the completion-time span for throughput when possible
    done = sorted(t.datetime_complete for t in trials if t.state == TrialState.COMPLETE and t.datetime_complete)
    starts = [t.datetime_start for t in trials if t.datetime_start]
    span = (done[-1] - min(starts)).total_seconds() if done and starts else 0.0
    per_trial = span / len(done) if span > 0 else statistics.fmean(durations)
    seconds = per_trial * remaining
    return str(dt.timedelta(seconds=round(seconds))) if seconds < MAX_ETA_SECONDS else "> 100 years"


def run_status(storage: str | None) -> list[dict]:
    rows = []
    with open_storage(storage, create=False) as st:
        for name in study_names(st):
            study = optuna.load_study(study_name=name, storage=st.optuna)
            trials = study.get_trials(deepcopy=False)
            count = {s: sum(t.state == s for t in trials) for s in TrialState}
            try:
                target = int(study.user_attrs.get("target", count[TrialState.COMPLETE]))
            except (TypeError, ValueError):
                target = count[TrialState.COMPLETE]
            complete = [t for t in trials if t.state == TrialState.COMPLETE]
            best = max((t.value for t in complete), default=None)
            task = study.user_attrs.get("task", name.split("/")[0])
            finals = st.results.count_runs(study_name=name, phase="final")
            rows.append({
                "task": task, "study": name, "preset": study.user_attrs.get("preset", "?"),
                "complete": count[TrialState.COMPLETE], "target": target, "running": count[TrialState.RUNNING],
                "waiting": count[TrialState.WAITING], "failed": count[TrialState.FAIL], "best": best,
                "finals": finals, "eta": _eta(trials, target - count[TrialState.COMPLETE]),
            })
        label = st.results.label
    table = Table(title=f"studies in {P.shown(label)}")
    for col in ("task", "study", "preset", "complete / target", "running", "failed (skipped)", "best value",
                "final agents", "ETA"):
        table.add_column(col)
    for r in rows:
        table.add_row(P.shown(r["task"]), P.shown(r["study"]), P.shown(r["preset"]), f"{r['complete']} / {r['target']}",
                      str(r["running"]), str(r["failed"]), "-" if r["best"] is None else f"{r['best']:.3f}",
                      str(r["finals"]), r["eta"])
    if not rows:
        P.console.print(f"no studies in {P.shown(label)}; start one with `sweeper baseline --task TASK` "
                        "or `sweeper pipeline --task TASK`")
    else:
        P.console.print(table)
    return rows
