"""The sweep protocol (docs/DESIGN.md, "What the platform does"): baseline TPE, freeze, outer-PPO grids, 64-seed finals.

Durable state lives in storage, so every command can be re-run and resumes toward its target,
alone or beside other workers on the same PostgreSQL storage. Where each piece lives:

* ``sweeper.stages.baseline``, ``sweeper.stages.grids``, ``sweeper.stages.finals``: the three stages; ``sweeper.stages.freeze``:
  the choices made from the baseline; ``sweeper.stages.coopt``: the baseline's stage over the base
  and an outer method's hyperparameters together (issue 26); ``sweeper.stages.paper``: finals at
  the paper's published rows, no tuning (issue 33).
* ``sweeper.state.leases`` (and ``db.leases``): who owns what, heartbeats, liveness; ``sweeper.stages.settle``:
  crash recovery of trials; ``sweeper.state.pending``: results kept locally when the storage is down.
* ``sweeper.execution.jobs``: the loop that runs a stage's work through an executor.

Decisions:
* Trial value = mean final absolute return of its 4 agents, each the score of its best finite
  evaluated parameters (also after a later divergence). Only when an agent never had a finite
  evaluation is the value undefined: the trial is FAIL, its rows are kept (they are real agents
  and count for normalisation), and ``--trials`` counts COMPLETE trials only.
* Powers of two are searched as integer exponents (Optuna params ``log2_num_envs`` ...); the
  values used are recorded in each trial's user attribute ``hyperparameters``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

import optuna

from studies.methods import PROTOCOL_METHODS
from sweeper.config import get_method
from sweeper.execution.jobs import Executor, InlineExecutor, Progress, drive, noop
from sweeper.stages.baseline import (
    BaselineStage,
    SweepOptions,
    searched,
    suggest_baseline,
    tuning_seeds,
)
from sweeper.stages.coopt import coopt_stage
from sweeper.stages.finals import FinalStage
from sweeper.stages.freeze import base_overrides, frozen_base
from sweeper.stages.grids import GridStage
from sweeper.stages.paper import PaperFinalStage
from sweeper.state import pending
from sweeper.state import studies as O
from sweeper.state.leases import Worker, sqlite_file_lock
from sweeper.state.outage import outlast
from sweeper.state.storage import Storage

__all__ = [
    "SweepOptions",
    "base_overrides",
    "complete_count",
    "executor_for",
    "frozen_base",
    "load_study",
    "methods_arg",
    "overview",
    "run_baseline",
    "run_coopt",
    "run_final",
    "run_grid",
    "run_paper_final",
    "searched",
    "session",
    "study_name",
    "suggest_baseline",
    "tuning_seeds",
]

study_name = O.study_name
load_study = O.load_study
complete_count = O.complete_count
overview = O.overview


@contextlib.contextmanager
def session(
    storage: Storage,
    command: str,
    heartbeat_seconds: float | None = None,
    stale_seconds: float | None = None,
) -> Iterator[Worker]:
    """One sweep command's hold on the storage: the SQLite file lock where it applies, this
    process registered as a worker with a heartbeat, and results left pending by an earlier
    command stored first."""
    with (
        sqlite_file_lock(storage.url),
        Worker(storage.leases, command, heartbeat_seconds, stale_seconds) as worker,
    ):
        outlast(
            "storing results left pending by an earlier command",
            lambda: pending.replay(storage.url, storage.leases),
        )
        yield worker


def _worker(
    storage: Storage, worker: Worker | None, command: str
) -> contextlib.AbstractContextManager[Worker]:
    return contextlib.nullcontext(worker) if worker is not None else session(storage, command)


def run_baseline(
    storage: Storage,
    task: str,
    trials: int,
    options: SweepOptions,
    progress: Progress = noop,
    worker: Worker | None = None,
    executor: Executor | None = None,
) -> optuna.Study:
    """Run ``{task}/baseline`` until it has exactly ``trials`` COMPLETE trials.

    ``executor``: where jobs train (default: in this process, one at a time; ``sweeper.execution.pool``
    for ``--workers K``)."""
    with _worker(storage, worker, f"baseline --task {task}") as w:
        stage = outlast(
            f"setting up the {task} baseline",
            lambda: BaselineStage(storage, w, task, trials, options, progress),
        )
        drive(stage, executor or InlineExecutor(), progress)
        return stage.study


def run_coopt(
    storage: Storage,
    task: str,
    method: str,
    trials: int,
    options: SweepOptions,
    progress: Progress = noop,
    worker: Worker | None = None,
    executor: Executor | None = None,
) -> optuna.Study:
    """Run ``{task}/coopt-{method}`` (base and outer hyperparameters searched together, the
    baseline's stage and protocol) until it has exactly ``trials`` COMPLETE trials."""
    with _worker(storage, worker, f"coopt {method} --task {task}") as w:
        stage = outlast(
            f"setting up the {task} {method} co-optimisation",
            lambda: coopt_stage(storage, w, task, method, trials, options, progress),
        )
        drive(stage, executor or InlineExecutor(), progress)
        return stage.study


def run_grid(
    storage: Storage,
    task: str,
    method: str,
    freeze_at: int,
    preset: str | None,
    chunk: int | None,
    seed: int | None = None,
    with_zero: bool = False,
    progress: Progress = noop,
    worker: Worker | None = None,
    executor: Executor | None = None,
) -> optuna.Study:
    """Evaluate every point of the method's grid on the frozen base, ``chunk`` points per program
    (None: as many as fit the executor's devices)."""
    ex = executor or InlineExecutor()
    with _worker(storage, worker, f"grid {method} --task {task}") as w:
        stage = outlast(
            f"setting up the {task} {method} grid",
            lambda: GridStage(
                storage,
                w,
                task,
                method,
                freeze_at,
                preset,
                chunk,
                seed,
                with_zero,
                progress,
                ex.capacity,
            ),
        )
        drive(stage, ex, progress)
        return stage.study


def run_final(
    storage: Storage,
    task: str,
    methods: Sequence[str],
    seeds: int,
    baseline_trials: int,
    preset: str | None = None,
    allow_partial: bool = False,
    progress: Progress = noop,
    worker: Worker | None = None,
    executor: Executor | None = None,
    chunk: int | None = None,
) -> dict[str, int]:
    """Train ``seeds`` fresh agents per method (``chunk``: at most this many agents per compiled
    program; None: as many as fit the executor's devices); returns the agents added per method."""
    ex = executor or InlineExecutor()
    with _worker(storage, worker, f"final --task {task}") as w:
        stage = outlast(
            f"setting up the {task} finals",
            lambda: FinalStage(
                storage,
                w,
                task,
                methods,
                seeds,
                baseline_trials,
                preset,
                allow_partial,
                chunk=chunk,
                progress=progress,
                capacity=ex.capacity,
            ),
        )
        drive(stage, ex, progress)
        return stage.added


def run_paper_final(
    storage: Storage,
    tasks: Sequence[str],
    methods: Sequence[str],
    seeds: int,
    preset: str = "paper",
    progress: Progress = noop,
    worker: Worker | None = None,
    executor: Executor | None = None,
    chunk: int | None = None,
) -> dict[str, dict[str, int]]:
    """Train ``seeds`` fresh agents per task and method at the paper's published rows (one stage
    over every task: ``sweeper.stages.paper``); returns the agents added, task -> method -> count."""
    ex = executor or InlineExecutor()
    with _worker(storage, worker, f"final --task {','.join(tasks)} --hparams paper") as w:
        stage = outlast(
            "setting up the paper-row finals",
            lambda: PaperFinalStage(
                storage,
                w,
                tasks,
                methods,
                seeds,
                preset,
                chunk=chunk,
                progress=progress,
                capacity=ex.capacity,
            ),
        )
        drive(stage, ex, progress)
        return stage.added_by_task()


def executor_for(
    workers: int, prefetch: bool | None = None
) -> contextlib.AbstractContextManager[Executor]:
    """One training process per worker for ``workers`` > 1 (``sweeper.execution.pool``), else this process;
    each compiles its next job while one trains when ``prefetch`` (None: where there is a GPU)."""
    from sweeper.execution.pool import ProcessExecutor, gpu_count

    if prefetch is None:
        prefetch = gpu_count() > 0
    if workers <= 1:
        return contextlib.nullcontext(InlineExecutor(prefetch=prefetch))
    return ProcessExecutor(workers, prefetch=prefetch)


def methods_arg(method: str) -> list[str]:
    """``all``: the paper's protocol's methods (the baseline and its outer methods; the opt-in ones,
    outer-adam and outer-rmsprop, only by name); else the one method named."""
    if method == "all":
        return list(PROTOCOL_METHODS)
    return [get_method(method)]
