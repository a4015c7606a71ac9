"""The sweep protocol (docs/DESIGN.md, "What the platform does"): baseline TPE, freeze, outer-PPO
grids, 64-seed finals, in the order written once here (:func:`run_pipeline`).

A request (``sweeper.stages.requests``) goes in, checked first (``check_*``); a summary
(``sweeper.stages.summaries``) comes out. The caller sees the run through :class:`Hooks`: the
storage once opened (the command line prices the work and names the storage there) and each
stage's progress events. Durable state lives in storage, so every run resumes toward its target,
alone or beside other workers on the same PostgreSQL storage. Decisions (a trial's value, the
searched exponents) are in docs/decisions/sweeper-stages.md.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import optuna

from studies import coopt as coopt_names
from studies import methods as method_names
from studies import paper_finals, search_space
from studies import tasks as task_names
from studies.methods import PROTOCOL_METHODS
from sweeper import diagnostics, limits
from sweeper.config import get_method, get_preset, get_task
from sweeper.errors import UsageError
from sweeper.execution.chunks import parse_chunk
from sweeper.execution.jobs import Executor, InlineExecutor, Job, Progress, Stage, drive, noop
from sweeper.execution.pool import parse_workers
from sweeper.stages import requests
from sweeper.stages.baseline import (
    BaselineStage,
    SweepOptions,
    check_target,
    searched,
    suggest_baseline,
    tuning_seeds,
)
from sweeper.stages.coopt import coopt_method, coopt_stage
from sweeper.stages.finals import FinalStage
from sweeper.stages.freeze import base_overrides, frozen_base
from sweeper.stages.grids import GridStage, grid_of
from sweeper.stages.paper import PaperFinalStage, paper_targets
from sweeper.stages.requests import GridSpec, PipelineTargets
from sweeper.stages.summaries import (
    FinalsSummary,
    MethodFinals,
    PaperFinalsSummary,
    PipelineSummary,
    StudySummary,
)
from sweeper.state import pending, studies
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

study_name = studies.study_name
load_study = studies.load_study
complete_count = studies.complete_count
overview = studies.overview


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
        sqlite_file_lock(storage.url, storage.inode),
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
        drive(_bounded(stage), executor or InlineExecutor(), progress)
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
        drive(_bounded(stage), executor or InlineExecutor(), progress)
        return stage.study


def run_grid(
    storage: Storage,
    spec: GridSpec,
    progress: Progress = noop,
    worker: Worker | None = None,
    executor: Executor | None = None,
) -> optuna.Study:
    """Evaluate every point of ``spec``'s grid on the frozen base, ``spec.chunk`` points per
    program (None: as many as fit the executor's devices)."""
    ex = executor or InlineExecutor()
    with _worker(storage, worker, f"grid {spec.method} --task {spec.task}") as w:
        stage = outlast(
            f"setting up the {spec.task} {spec.method} grid",
            lambda: GridStage(storage, w, spec, progress, ex.capacity),
        )
        drive(_bounded(stage), ex, progress)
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
        drive(_bounded(stage), ex, progress)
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
        drive(_bounded(stage), ex, progress)
        return stage.added_by_task()


@dataclass
class TimeLimit:
    """A run's ``--stop-after``: its ``deadline`` (``time.monotonic``), as given (``said``), and
    whether a stage was ``cut`` short by it (it claimed nothing more with work left)."""

    deadline: float
    said: str
    cut: bool = False

    def passed(self) -> bool:
        return time.monotonic() >= self.deadline


_limit: contextvars.ContextVar[TimeLimit | None] = contextvars.ContextVar("limit", default=None)
"""The time limit of the command running in this context (``_opened`` sets it)."""


class _Until:
    """``stage`` claiming nothing new once its command's time limit has passed, and done then,
    so ``drive`` returns as soon as the jobs in flight are stored."""

    def __init__(self, stage: Stage, limit: TimeLimit) -> None:
        self.stage, self.limit = stage, limit

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stage, name)

    def next_job(self, slots: int) -> Job | None:
        return None if self.limit.passed() else self.stage.next_job(slots)

    def done(self) -> bool:
        if self.stage.done():
            return True
        if self.limit.passed():
            self.limit.cut = True
            return True
        return False


def _bounded(stage: Stage) -> Stage:
    """``stage`` under the running command's time limit, if it has one."""
    limit = _limit.get()
    return stage if limit is None else _Until(stage, limit)


def _cut() -> bool:
    """Whether the running command's time limit has cut a stage short."""
    limit = _limit.get()
    return limit is not None and limit.cut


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


# ----------------------------------------------------------------------------- the service

T = TypeVar("T")


class Hooks(Protocol):
    """How a caller sees a run: ``opened`` once the storage is open, before any stage (the
    command line prices the work left there, and may refuse, and names the storage), and
    ``stage(label)`` around each stage, giving the ``Progress`` that receives its events."""

    def opened(self, storage: Storage, workers: int) -> None: ...
    def stage(self, label: str) -> contextlib.AbstractContextManager[Progress]: ...


class Silent:
    """Hooks that show nothing: no pricing, no storage line, progress events dropped."""

    def opened(self, storage: Storage, workers: int) -> None:
        pass

    def stage(self, label: str) -> contextlib.AbstractContextManager[Progress]:
        return contextlib.nullcontext(noop)


SILENT = Silent()


@dataclass(frozen=True)
class CheckedTuning:
    """A checked ``TuningRequest``: ``name`` is the study's method ('baseline' or
    'coopt-METHOD'), ``outer`` the co-optimised outer method (None for the baseline)."""

    request: requests.TuningRequest
    name: str
    outer: str | None
    options: SweepOptions
    command: str


@dataclass(frozen=True)
class CheckedGrid:
    request: requests.GridRequest
    spec: GridSpec
    command: str


@dataclass(frozen=True)
class CheckedFinal:
    """A checked tuned ``FinalRequest``: its ``methods`` and ``seeds``, ``trials`` resolved."""

    request: requests.FinalRequest
    methods: tuple[str, ...]
    seeds: int
    trials: int
    command: str


@dataclass(frozen=True)
class CheckedPaperFinal:
    """A checked ``final --hparams paper``: ``tasks`` and ``methods`` of its target."""

    request: requests.FinalRequest
    tasks: tuple[str, ...]
    methods: tuple[str, ...]
    seeds: int
    preset: str
    command: str


@dataclass(frozen=True)
class CheckedPipeline:
    request: requests.PipelineRequest
    preset: str
    options: SweepOptions
    targets: PipelineTargets
    command: str


def check_tuning(request: requests.TuningRequest) -> CheckedTuning:
    """``baseline`` or ``coopt METHOD`` (``request.outer``), every option checked."""
    r = request
    if r.outer is None:
        name, command = "baseline", f"baseline --task {r.task}"
    else:
        name = coopt_method(limits.text(r.outer, "METHOD", "an outer method"))
        command = f"coopt {r.outer} --task {r.task}"
    options = requests.sweep_options(
        r.task, r.preset or "paper", r.seed, r.sets, r.max_failures, r.pruner, methods=(name,)
    )
    check_target(r.trials)
    requests.check_run(r.storage, r.prefetch)
    return CheckedTuning(r, name, r.outer, options, command)


def check_grid(request: requests.GridRequest) -> CheckedGrid:
    r = request
    get_task(limits.text(r.task, "--task", "a task name (see `sweeper tasks`)"))
    grid_of(limits.text(r.method, "METHOD", "an outer method"))
    limits.optional_text(r.preset, "--preset", "a budget preset, or None for the baseline study's")
    spec = GridSpec(
        task=r.task,
        method=r.method,
        freeze_at=limits.trials(r.freeze_at, "--freeze-at"),
        preset=r.preset,
        seed=limits.optional_seed(r.seed),
        chunk=parse_chunk(r.chunk),
        with_zero=r.with_zero,
    )
    requests.check_run(r.storage, with_zero=r.with_zero)
    return CheckedGrid(r, spec, f"grid {r.method} --task {r.task}")


def check_final(request: requests.FinalRequest) -> CheckedFinal | CheckedPaperFinal:
    """A tuned final, or with ``hparams`` 'paper' the paper-row finals."""
    r = request
    if not isinstance(r.hparams, str) or r.hparams not in requests.HPARAMS:
        raise UsageError(
            f"--hparams {r.hparams!r} is not allowed; allowed: tuned (the configurations this storage's "
            "baseline study and grids chose) | paper (the paper's published rows)"
        )
    limits.text(r.task, "--task", "a task name (see `sweeper tasks`)")
    limits.text(r.method, "--method", "a method name, all or coopt-METHOD")
    limits.optional_text(r.preset, "--preset", "a budget preset")
    requests.check_run(r.storage, allow_partial=r.allow_partial)
    if r.hparams == "paper":
        return _check_paper_final(r)
    if paper_finals.is_target(r.task):
        raise UsageError(
            f"--task {r.task} names several tasks, which only --hparams paper trains in one command; "
            f"allowed here: one task ({', '.join(task_names.TASKS)})"
        )
    trials = (
        search_space.BASELINE_TRIALS if r.trials is None else limits.trials(r.trials, "--trials")
    )
    get_task(r.task)
    methods = tuple(methods_arg(r.method))
    seeds = limits.seeds(r.seeds)
    return CheckedFinal(r, methods, seeds, trials, f"final --task {r.task}")


def _check_paper_final(r: requests.FinalRequest) -> CheckedPaperFinal:
    tasks, methods = paper_targets(r.task, r.method)
    if r.trials is not None:
        raise UsageError(
            f"--trials {r.trials} is not allowed with --hparams paper: it picks a baseline study's trial, "
            "and the paper's rows need no study; allowed: --trials with --hparams tuned"
        )
    if r.allow_partial:
        raise UsageError(
            "--allow-partial is not allowed with --hparams paper: there is no grid to finish; allowed: "
            "--allow-partial with --hparams tuned"
        )
    seeds = limits.seeds(r.seeds)
    preset = r.preset or "paper"
    get_preset(preset)
    command = f"final --task {r.task} --hparams paper"
    return CheckedPaperFinal(r, tuple(tasks), tuple(methods), seeds, preset, command)


def check_pipeline(request: requests.PipelineRequest) -> CheckedPipeline:
    r = request
    preset = r.preset or "paper"
    also = requests.with_methods(
        limits.texts(r.also, "--with", "method names, e.g. ('outer-adam',)")
    )
    extra_grids, coopts = coopt_names.split_extras(also)
    options = requests.sweep_options(
        r.task, preset, r.seed, r.sets, r.max_failures, r.pruner, methods=("baseline", *coopts)
    )
    trials, freeze_at, seeds = requests.pipeline_targets(
        preset, r.trials, r.freeze_at, r.seeds, r.chunk
    )
    chunk = parse_chunk(r.chunk)
    requests.check_run(r.storage, r.prefetch, with_zero=r.with_zero)
    targets = PipelineTargets(
        trials, freeze_at, seeds, chunk, tuple(extra_grids), tuple(coopts), also
    )
    return CheckedPipeline(r, preset, options, targets, f"pipeline --task {r.task}")


@contextlib.contextmanager
def _opened(
    where: requests.Where, command: str, hooks: Hooks
) -> Iterator[tuple[Storage, Worker, Executor]]:
    """Open the storage, tell ``hooks`` (which may price the work left, and refuse), hold it for
    this command (``session``), and start its training processes; with ``stop_after``, the time
    limit of its stages from now on, and one line at the end where it cut one short."""
    from sweeper.state.storage import discard_unused, new_sqlite_file, open_storage

    seconds = requests.stop_after_seconds(where.stop_after)
    limit = (
        None if seconds is None else TimeLimit(time.monotonic() + seconds, str(where.stop_after))
    )
    token = _limit.set(limit)
    made = new_sqlite_file(where.storage)  # a refusal leaves no file where there was none
    refused = False
    try:
        k = parse_workers(where.workers)
        with open_storage(where.storage) as st:
            try:
                hooks.opened(st, k)
            except (UsageError, KeyboardInterrupt):
                refused = True
                raise
            with session(st, command) as worker, executor_for(k, where.prefetch) as executor:
                yield st, worker, executor
        if limit is not None and limit.cut:
            diagnostics.emit(
                f"stopped at its time limit (--stop-after {limit.said}): nothing new claimed after it, "
                "the work in flight stored; run the same command again to resume"
            )
    finally:
        _limit.reset(token)
        if refused and made is not None:
            discard_unused(made)


def study_summary(st: Storage, study: optuna.Study, new: int | None = None) -> StudySummary:
    """What a baseline or grid study holds (``StudySummary``), ``new`` given by the caller. Read
    by counts and the best trial alone (``overview``), through an outage (``outlast``): the
    stage's work is stored by then, and a restart must not turn it into exit 1."""
    return outlast(f"summarising {study.study_name}", lambda: _study_summary(st, study, new))


def _study_summary(st: Storage, study: optuna.Study, new: int | None) -> StudySummary:
    seen = overview(st, study)
    complete, best = seen.counts.get("COMPLETE", 0), seen.best
    try:
        target = int(study.user_attrs.get("target", complete))
    except (TypeError, ValueError):
        target = complete
    return StudySummary(
        study=study.study_name,
        complete=complete,
        target=target,
        failed=seen.counts.get("FAIL", 0),
        pruned=seen.counts.get("PRUNED", 0),
        new=new,
        best_value=None if best is None else best.value,
        best_trial=None if best is None else best.number,
        best_params={} if best is None else dict(best.params),
    )


def _own_complete(st: Storage, name: str, worker: Worker) -> int:
    """COMPLETE trials of study ``name`` that this command (``worker``) trained, not the ones other
    workers completed meanwhile (0 before the study exists), read through an outage."""

    def count() -> int:
        study = load_study(st, name)
        return 0 if study is None else studies.owned_complete(study, worker.id)

    return outlast(f"counting {name}'s trials", count)


def _counted(
    st: Storage, name: str, worker: Worker, run: Callable[[], optuna.Study]
) -> StudySummary:
    """Run the stage of study ``name`` (``run`` returns its study): its summary, ``new`` counting
    the COMPLETE trials (or points) this command trained in it."""
    study = run()
    return study_summary(st, study, _own_complete(st, name, worker))


def finals_summary(
    st: Storage, task: str, methods: Sequence[str], seeds: int, added: Mapping[str, int]
) -> FinalsSummary:
    """The tuned finals of ``methods`` (``FinalsSummary``), read through an outage."""
    frame = outlast(
        f"summarising the {task} finals", lambda: st.results.runs_frame(task=task, phase="final")
    )
    frame = frame[~frame["study_name"].map(paper_finals.is_paper_study).astype(bool)]
    out = {}
    for m in methods:
        rows = frame[frame["method"] == m]
        finite = rows["final_return"].dropna()
        out[m] = MethodFinals(
            added=int(added.get(m, 0)),
            stored=len(rows),
            mean_final_return=float(finite.mean()) if len(finite) else None,
        )
    return FinalsSummary(_final_seeds(seeds), out)


def paper_finals_summary(
    st: Storage,
    tasks: Sequence[str],
    methods: Sequence[str],
    seeds: int,
    preset: str,
    added: Mapping[str, Mapping[str, int]],
) -> PaperFinalsSummary:
    """``final --hparams paper``'s summary, read through an outage."""
    out: dict[str, dict[str, MethodFinals]] = {}
    for task in tasks:
        frame = outlast(
            f"summarising the {task} paper-row finals",
            lambda: st.results.runs_frame(task=task, phase="final"),  # noqa: B023
        )
        out[task] = {}
        for m in methods:
            name = paper_finals.study_name(task, m)
            finite = frame.loc[frame["study_name"] == name, "final_return"].dropna()
            out[task][m] = MethodFinals(
                study=name,
                added=int(added.get(task, {}).get(m, 0)),
                stored=int((frame["study_name"] == name).sum()),
                mean_final_return=float(finite.mean()) if len(finite) else None,
            )
    return PaperFinalsSummary(preset, _final_seeds(seeds), out)


def _final_seeds(seeds: int) -> tuple[int, ...]:
    return tuple(search_space.FINAL_SEED_START + i for i in range(seeds))


def tuning_stage(
    st: Storage, c: CheckedTuning, hooks: Hooks, worker: Worker, ex: Executor, trials: int
) -> StudySummary:
    """The baseline or a co-optimisation toward ``trials``, in an open session."""
    r = c.request
    with hooks.stage(f"{r.task}/{c.name} trials") as on:
        if c.outer is None:
            run = lambda: run_baseline(st, r.task, trials, c.options, on, worker, ex)  # noqa: E731
        else:
            outer = c.outer
            run = lambda: run_coopt(st, r.task, outer, trials, c.options, on, worker, ex)  # noqa: E731
        return _counted(st, study_name(r.task, c.name), worker, run)


def grid_stage(
    st: Storage, spec: GridSpec, hooks: Hooks, worker: Worker, ex: Executor
) -> StudySummary:
    """One grid, in an open session."""
    with hooks.stage(f"{spec.task}/{spec.method} grid points") as on:
        return _counted(
            st,
            study_name(spec.task, spec.method),
            worker,
            lambda: run_grid(st, spec, on, worker, ex),
        )


def run_tuning(c: CheckedTuning, hooks: Hooks = SILENT) -> StudySummary:
    with _opened(c.request, c.command, hooks) as (st, worker, ex):
        return tuning_stage(st, c, hooks, worker, ex, c.request.trials)


def run_grid_request(c: CheckedGrid, hooks: Hooks = SILENT) -> StudySummary:
    with _opened(c.request, c.command, hooks) as (st, worker, ex):
        return grid_stage(st, c.spec, hooks, worker, ex)


def run_finals(c: CheckedFinal | CheckedPaperFinal, hooks: Hooks = SILENT) -> Summary:
    r = c.request
    with _opened(r, c.command, hooks) as (st, worker, ex):
        if isinstance(c, CheckedPaperFinal):
            with hooks.stage(f"{r.task} paper-row finals") as on:
                added = run_paper_final(st, c.tasks, c.methods, c.seeds, c.preset, on, worker, ex)
                return paper_finals_summary(st, c.tasks, c.methods, c.seeds, c.preset, added)
        with hooks.stage(f"{r.task} finals") as on:
            done = run_final(
                st, r.task, c.methods, c.seeds, c.trials, r.preset, r.allow_partial, on, worker, ex
            )
            return finals_summary(st, r.task, c.methods, c.seeds, done)


def run_pipeline(c: CheckedPipeline, hooks: Hooks = SILENT) -> PipelineSummary:
    """The protocol's stage order: the baseline, the protocol's grids (the paper's three) and the
    opt-in ones asked for, the co-optimisations toward the baseline's target, then the finals of
    every method in that order; each stage resumes from what the storage holds."""
    r, t = c.request, c.targets
    summaries: dict[str, StudySummary] = {}
    with _opened(r, c.command, hooks) as (st, worker, ex):
        baseline = CheckedTuning(
            requests.TuningRequest(task=r.task), "baseline", None, c.options, c.command
        )
        summaries["baseline"] = tuning_stage(st, baseline, hooks, worker, ex, t.trials)
        for method in (*method_names.PROTOCOL_GRIDS, *t.extra_grids):
            if _cut():
                break
            spec = GridSpec(
                r.task, method, t.freeze_at, c.preset, t.chunk, c.options.seed, r.with_zero
            )
            summaries[method] = grid_stage(st, spec, hooks, worker, ex)
        for name in t.coopts:
            if _cut():
                break
            tuning = CheckedTuning(
                requests.TuningRequest(task=r.task),
                name,
                coopt_names.base_of(name),
                c.options,
                c.command,
            )
            summaries[name] = tuning_stage(st, tuning, hooks, worker, ex, t.trials)
        methods = [*methods_arg("all"), *t.extra_grids, *t.coopts]
        if _cut():  # the finals need every stage before them: those stored are summarised
            finals = finals_summary(st, r.task, methods, t.seeds, {})
        else:
            with hooks.stage(f"{r.task} finals") as on:
                added = run_final(
                    st,
                    r.task,
                    methods,
                    t.seeds,
                    t.trials,
                    c.preset,
                    progress=on,
                    worker=worker,
                    executor=ex,
                    chunk=None if t.chunk is None else t.chunk * search_space.SEEDS_PER_TRIAL,
                )
                finals = finals_summary(st, r.task, methods, t.seeds, added)
        stopped = f"at its time limit (--stop-after {r.stop_after})" if _cut() else None
        return PipelineSummary(
            r.task,
            c.preset,
            st.results.label,
            t.trials,
            t.freeze_at,
            summaries,
            finals,
            stopped=stopped,
        )


Summary = StudySummary | FinalsSummary | PaperFinalsSummary | PipelineSummary


def baseline(request: requests.TuningRequest, hooks: Hooks = SILENT) -> StudySummary:
    """``sweeper baseline`` (or ``coopt METHOD``): checked, then run."""
    return run_tuning(check_tuning(request), hooks)


def grid(request: requests.GridRequest, hooks: Hooks = SILENT) -> StudySummary:
    return run_grid_request(check_grid(request), hooks)


def final(request: requests.FinalRequest, hooks: Hooks = SILENT) -> Summary:
    return run_finals(check_final(request), hooks)


def pipeline(request: requests.PipelineRequest, hooks: Hooks = SILENT) -> PipelineSummary:
    return run_pipeline(check_pipeline(request), hooks)
