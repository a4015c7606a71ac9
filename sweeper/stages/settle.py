"""Crash recovery of trial-backed work (baseline trials, grid points), run under the study lock.

A RUNNING Optuna trial whose owner is dead (``sweeper.state.leases``) is settled by its lease:
'done' (rows stored, Optuna never told): *healed*, told COMPLETE or FAIL with the value its rows
give; 'running': the work is lost, the lease deleted, the trial told FAIL and its rows deleted; no
lease at all: healed if its rows are all there, else failed. Leases and trials change together
only under the study lock, so a live worker's half-made claim is never taken for an orphan; a live
worker releases its own claims that nothing trains (``release_own``). Details:
docs/decisions/sweeper.md.
"""

from __future__ import annotations

import optuna

from sweeper.execution.jobs import NO_FINITE_EVALUATION, trial_value
from sweeper.state import studies
from sweeper.state.leases import Worker
from sweeper.state.outage import outlast
from sweeper.state.storage import Storage


def heal(storage: Storage, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> bool:
    """Tell ``trial`` from its stored rows; False (nothing told) when its rows are incomplete."""
    seeds = trial.user_attrs.get("seeds") or []
    finals = storage.results.trial_finals(study.study_name, [trial.number])[trial.number]
    if not seeds or len(finals) != len(seeds):
        return False
    value = trial_value(finals)
    studies.tell(
        storage, study, trial.number, value, None if value is not None else NO_FINITE_EVALUATION
    )
    return True


def fail(storage: Storage, study: optuna.Study, number: int, reason: str) -> None:
    """FAIL trial ``number`` (tolerating a trial already finished) and delete its rows."""
    studies.tell(storage, study, number, None, reason)
    outlast(
        f"{study.study_name}: deleting trial {number}'s rows",
        lambda: storage.results.delete_runs(study.study_name, [number]),
    )


def settle(storage: Storage, worker: Worker, study: optuna.Study, kind: str) -> int:
    """Settle the study's RUNNING trials of dead owners (module docstring); returns how many.

    ``kind``: the lease kind of the study's work, 'trial' (baseline) or 'grid'. Also deletes dead
    owners' running leases whose trial is gone, so their items can be claimed again.
    """
    name = study.study_name
    settled = 0
    with storage.leases.study_lock(name):
        leases = storage.leases.leases(name, kind)
        running = studies.running_trials(storage, study)
        dead = worker.dead({lease.owner for lease in leases if lease.owner != "adopted"})
        by_trial = {lease.trial_number: lease for lease in leases if lease.trial_number is not None}
        for trial in running:
            lease = by_trial.get(trial.number)
            if lease is not None and lease.owner not in dead:
                continue
            settled += 1
            if lease is not None and lease.state == "running":
                storage.leases.release([(name, kind, lease.item)], lease.owner)
                fail(storage, study, trial.number, "worker stopped (reclaimed)")
            elif not heal(storage, study, trial):
                if lease is None:
                    fail(storage, study, trial.number, "worker stopped before it leased the trial")
                else:
                    fail(storage, study, trial.number, "stored rows incomplete")
            elif lease is None and kind == "grid" and "grid_id" in trial.user_attrs:
                storage.leases.adopt_done(
                    name, kind, {int(trial.user_attrs["grid_id"]): trial.number}
                )
        running_numbers = {t.number for t in running}
        for lease in leases:  # dead owners' claims whose trial never started or is finished already
            if (
                lease.owner in dead
                and lease.state == "running"
                and lease.trial_number not in running_numbers
            ):
                storage.leases.release([(name, kind, lease.item)], lease.owner)
                if lease.trial_number is not None:
                    storage.results.delete_runs(name, [lease.trial_number])
    return settled


def release_own(
    storage: Storage, worker: Worker, study: optuna.Study | None, name: str, kind: str
) -> int:
    """Release ``worker``'s running leases in study ``name`` (of ``kind``) and FAIL their trials
    (``study``: None for finals, which have none); returns how many. Only for a worker with no
    job in flight: then none of its running leases is being trained (``sweeper.execution.jobs.drive``)."""
    with storage.leases.study_lock(name):
        mine = [
            lease
            for lease in storage.leases.leases(name, kind)
            if lease.owner == worker.id and lease.state == "running"
        ]
        for lease in mine:
            storage.leases.release([(name, kind, lease.item)], worker.id)
            if study is not None and lease.trial_number is not None:
                fail(
                    storage,
                    study,
                    lease.trial_number,
                    "claim left behind by a database outage (released)",
                )
    return len(mine)
