"""Choosing from the baseline: the frozen base of the grids and the baseline's final configuration.

"The best of the first N COMPLETE trials in trial-number order" is only settled once no trial
numbered below the N-th complete one is still RUNNING: with parallel workers a lower-numbered trial
can complete later and change the set. These functions wait for that (reclaiming dead owners on
the way). The frozen base, once chosen, is stored with the baseline study (``frozen_base``:
freeze point -> trial number) and read back on every resume, so it never moves.
"""

from __future__ import annotations

import time

import optuna

from studies import hparams
from sweeper.errors import SweepError, UsageError
from sweeper.execution.jobs import POLL_SECONDS, RECLAIM_SECONDS, Progress, noop
from sweeper.stages.settle import settle
from sweeper.state import studies
from sweeper.state.leases import Worker, stale_seconds
from sweeper.state.storage import Storage


def baseline_study(storage: Storage, task: str) -> optuna.Study:
    study = studies.load_study(storage, studies.study_name(task, "baseline"))
    if study is None:
        raise UsageError(
            f"no baseline study for task {task!r} in this storage; run `sweeper baseline --task {task}` first"
        )
    return study


def _best(
    storage: Storage, study: optuna.Study, complete: list[tuple[int, int, float | None]]
) -> optuna.trial.FrozenTrial:
    """The best of some of the study's COMPLETE trials (``studies.best_of``), which Optuna has
    each given a value."""
    best = studies.best_of(storage, complete)
    if best is None:
        raise SweepError(f"study {study.study_name!r}: its completed trials have no value")
    return best


def settled_best(
    storage: Storage,
    worker: Worker,
    study: optuna.Study,
    n: int,
    *,
    strict: bool,
    progress: Progress = noop,
    poll_seconds: float = POLL_SECONDS,
) -> optuna.trial.FrozenTrial:
    """The best of the first ``n`` COMPLETE trials, once that set can no longer change.

    ``strict``: fewer than ``n`` COMPLETE (and RUNNING) trials is an error; otherwise the best of
    all trials is taken once none is RUNNING.
    """
    settle_every, settled = min(RECLAIM_SECONDS, stale_seconds() / 4), time.monotonic()
    while (
        True
    ):  # numbers and values only: building 600 trials of 20 intermediate values each costs ~1 s
        complete = studies.complete_values(
            storage, study
        )  # (trial id, number, value) in number order
        running = studies.running_numbers(storage, study)
        if len(complete) >= n:
            cutoff = complete[n - 1][1]
            if not any(number < cutoff for number in running):
                return _best(storage, study, complete[:n])
        elif strict and len(complete) + len(running) < n:
            raise UsageError(
                f"{n}: study {study.study_name!r} has only {len(complete)} completed trials"
                f"{f' and {len(running)} running' if running else ''}; allowed: 1..{len(complete)} "
                "(or run more baseline trials)"
            )
        elif not strict and not running:
            if not complete:
                raise UsageError(
                    f"study {study.study_name!r} has no completed trials; run `sweeper baseline` first"
                )
            return _best(storage, study, complete)
        progress(
            "waiting",
            {"reason": f"{study.study_name}: trials still running below the choice point"},
        )
        time.sleep(poll_seconds)
        if (
            time.monotonic() - settled >= settle_every
        ):  # a dead owner's trial below the point: heal it
            settle(storage, worker, study, "trial")
            settled = time.monotonic()


def frozen_base(
    storage: Storage, worker: Worker, task: str, freeze_at: int, progress: Progress = noop
) -> tuple[optuna.trial.FrozenTrial, optuna.Study]:
    """The grids' base: the best of the first ``freeze_at`` COMPLETE baseline trials, chosen once."""
    study = baseline_study(storage, task)
    if freeze_at <= 0:
        raise UsageError(f"--freeze-at {freeze_at} is not allowed; allowed: a positive integer")
    key = str(freeze_at)
    stored = (study.user_attrs.get("frozen_base") or {}).get(key)
    if stored is None:
        best = settled_best(storage, worker, study, freeze_at, strict=True, progress=progress)
        with storage.leases.study_lock(study.study_name):
            frozen = dict(study.user_attrs.get("frozen_base") or {})
            stored = frozen.setdefault(key, best.number)
            study.set_user_attr("frozen_base", frozen)
    return studies.trial_by_number(storage, study, int(stored)), study


def base_overrides(trial: optuna.trial.FrozenTrial, study: str = "the baseline") -> dict:
    """The base values of a baseline trial of ``study`` (every non-outer, non-budget hyperparameter
    it used); UsageError for a trial that records none (``recorded_hyperparameters``)."""
    hp = studies.recorded_hyperparameters(study, trial)  # legacy values for settings it predates
    names = {h.name for h in hparams.HPARAMS} - set(hparams.OUTER_NAMES)
    return {k: v for k, v in hp.items() if k in names}
