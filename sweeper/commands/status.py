"""``sweeper status``: per task and study, trials against the target, best value, ETA."""

from __future__ import annotations

import datetime as dt
import json
import statistics
from typing import Sequence

import optuna
from optuna.trial import TrialState
from rich import box
from rich.console import Console
from rich.table import Table

from sweeper.commands import console as P
from sweeper.state.storage import open_storage, study_names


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


def run_status(storage: str | None, tasks: Sequence[str] = (), as_json: bool = False) -> list[dict]:
    """Per study of the storage (of ``tasks`` only, if given): counts, best value, finals, ETA.
    Printed as a table on stderr, or with ``as_json`` as one JSON list on stdout."""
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
    if as_json:
        print(json.dumps(rows))
        return rows
    if not rows:
        P.console.print(f"no studies{' of ' + ', '.join(tasks) if tasks else ''} in {P.shown(label)}; start one with `sweeper baseline --task TASK` "
                        "or `sweeper pipeline --task TASK`")
    else:
        P.console.print(f"studies in {P.shown(label)}", highlight=False, soft_wrap=True)
        print_table(_table(rows))
    return rows


COLUMNS = ("study", "preset", "trials", "running", "failed", "best", "finals", "ETA")
"""``status``'s columns: study ({task}/{method}), budget preset, COMPLETE / target trials, RUNNING,
FAILed (skipped), best value, final agents stored, ETA of the target."""


def _table(rows: list[dict]) -> Table:
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 1, 0, 0))
    for col in COLUMNS:
        table.add_column(col, no_wrap=True, justify="left" if col in ("study", "preset") else "right")
    for r in rows:
        table.add_row(P.shown(r["study"]), P.shown(r["preset"]), f"{r['complete']}/{r['target']}", str(r["running"]),
                      str(r["failed"]), "-" if r["best"] is None else f"{r['best']:.3f}", str(r["finals"]), r["eta"])
    return table


def print_table(table: Table) -> None:
    """On a terminal, as wide as it is; elsewhere (a file, a pipe, a batch log) never cut: as wide
    as the table needs, and no narrower than 80 columns."""
    if P.is_tty():
        P.console.print(table)
        return
    need = Console(width=1000).measure(table).maximum
    Console(stderr=True, width=max(80, need), highlight=False).print(table)
