"""Units of sweep work and the loop that runs a stage's work to its end.

A :class:`Job` is one compiled program's worth of agents: one baseline trial, a chunk of grid
points, or a batch of final seeds, each *unit* of it (a trial, a point, a seed) under a lease of
this worker. :func:`drive` asks the stage for jobs while an executor has free slots, stores each
job's results as soon as it finishes, and waits, reclaiming dead owners' work, when other workers
hold what is left; it returns when the stage is done.
"""

from __future__ import annotations

import math
import statistics
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import optuna

import db
from sweeper import diagnostics, trackers
from sweeper.config import RunConfig
from sweeper.errors import SweepError
from sweeper.execution import runner
from sweeper.state import pending, retry
from sweeper.state.leases import Worker, stale_seconds
from sweeper.state.outage import out_of_space, outlast, transient
from sweeper.state.storage import Storage

Progress = Callable[[str, dict], None]  # event name, fields
CapacityOf = Callable[
    [RunConfig, int], runner.Capacity
]  # (config, agents per unit) -> units per program
POLL_SECONDS = 2.0
RECLAIM_SECONDS = 30.0
WRITE_RETRIES = retry.BLIP_RETRIES
NO_FINITE_EVALUATION = "an agent never had a finite evaluation"


MAX_LOST_JOBS = (
    3  # per executor slot: workers that die this often mean something is wrong with the work
)


def noop(event: str, fields: dict) -> None:
    pass


class WorkerLost(Exception):
    """A worker process died while training a job (the job goes back to its stage; the command goes on)."""


class Pruned(Exception):
    """A job stopped at an evaluation boundary because its ``watch`` said so (a pruned trial): the
    outcome of such a job, whatever it trained after the decision (``segment``: the last evaluation
    it trained, of ``segments``). Its stage's ``abort`` then tells the trial PRUNED."""

    def __init__(self, label: str, segment: int, segments: int) -> None:
        super().__init__(f"{label}: pruned after evaluation {segment} of {segments}")
        self.segment, self.segments = segment, segments


@dataclass(frozen=True)
class Unit:
    """One leased item of a job and the agents that evaluate it (``agents`` indexes the batch)."""

    key: db.leases.LeaseKey  # (study_name, kind, item)
    trial_number: int | None  # the Optuna trial (baseline, grid), None for finals
    agents: range

    @property
    def trial(self) -> int:
        """The Optuna trial number of a baseline or grid unit (a finals unit has none)."""
        if self.trial_number is None:
            raise ValueError(f"unit {self.key}: a finals unit has no trial")
        return self.trial_number


@dataclass
class Job:
    """Agents that train in one program (they share a static config), and the units they serve."""

    phase: str  # 'sweep' | 'final'
    cfgs: list[RunConfig]
    seeds: list[int]
    units: list[Unit]
    label: str = ""
    extra: dict = field(default_factory=dict)  # stage-specific facts (e.g. methods of a finals job)
    # env steps (all agents) that this job's program trains over the stage, when jobs share it (a
    # grid's chunks, a group's finals): what its compile level is chosen for (``runner.compile_level``)
    program_steps: int | None = None
    # called in this (the coordinating) process after each evaluation of the job, with its progress;
    # True stops the job at an evaluation boundary, its outcome then ``Pruned`` (None: never stops)
    watch: Callable[[runner.SegmentProgress], bool] | None = None

    @property
    def keys(self) -> list[db.leases.LeaseKey]:
        return [u.key for u in self.units]

    def records(self, result: runner.BatchResult) -> list[db.RunRecord]:
        out = []
        for unit in self.units:
            for i in unit.agents:
                cfg, agent = self.cfgs[i], result.agents[i]
                out.append(
                    db.RunRecord(
                        study_name=unit.key[0],
                        trial_number=unit.trial_number,
                        task=cfg.task.name,
                        suite=cfg.task.suite,
                        method=cfg.method,
                        phase=self.phase,
                        seed=self.seeds[i],
                        hyperparameters=cfg.hyperparameters(),
                        total_timesteps=result.total_timesteps,
                        final_return=agent.final_return,
                        status=agent.status,
                        wall_seconds=result.train_seconds,
                        evaluations=tuple(zip(agent.eval_steps, agent.eval_returns)),
                        diverged_step=agent.diverged_step,
                    )
                )
        return out


def trial_value(finals: Sequence[float | None]) -> float | None:
    """A trial's value: the mean of its agents' final returns; None (the trial FAILs) when an agent
    never had a finite evaluation (its final return is None)."""
    known = [f for f in finals if f is not None]
    if not finals or len(known) < len(finals):
        return None
    return statistics.fmean(known)


def store(storage: Storage, worker: Worker, job: Job, result: runner.BatchResult) -> bool:
    """Write a finished job's rows under its leases; False if a lease was reclaimed meanwhile.

    A database that refuses the write is retried with backoff; if it keeps refusing (or is out of
    space, which is not retried), the rows are kept in a local file (``sweeper.state.pending``) that
    the next command on this storage stores, and SweepError says so: trained results are never
    thrown away on a write error.
    """
    records = job.records(result)

    def commit() -> bool:
        return retry.blips(
            lambda: storage.leases.commit(job.keys, worker.id, records),
            errors=(db.StorageError,),
            said=lambda e: f"{job.label}: storing results failed ({e}); retrying",
            passes=lambda e: transient(e) or out_of_space(e),  # outlast / the pending file
            tries=WRITE_RETRIES,
        )

    try:
        ok = outlast(f"{job.label}: storing results", commit)
    except (db.StorageError, SweepError) as e:
        path = pending.save(storage.url, worker.id, job.keys, records)
        raise SweepError(
            f"{job.label}: could not store {len(records)} agents in {storage.results.label} ({e}); "
            f"they are kept in {path}: re-run the command to store them"
        ) from None
    if ok:
        trackers.track(records)
    else:
        diagnostics.warn(
            f"{job.label}: results not stored, its lease was reclaimed (this worker was taken "
            "for dead); the work is done again by whoever holds it now"
        )
    return ok


class Stage(Protocol):
    """One stage of the protocol (baseline, a grid, the finals) as seen by :func:`drive`."""

    def reclaim(self) -> None: ...  # free dead owners' work, heal trials whose rows were stored
    def release_orphans(
        self,
    ) -> int: ...  # with nothing in flight: free this worker's own leftover claims
    def next_job(
        self, slots: int
    ) -> Job | None: ...  # claim new work, or None (done, or others hold it)
    def finish(self, job: Job, result: runner.BatchResult) -> None: ...  # store and tell
    def abort(
        self, job: Job, reason: str
    ) -> None: ...  # release the job's leases and trials (pruned ones: PRUNED)
    def done(self) -> bool: ...
    def report(self) -> dict: ...  # progress fields: done, target


class Executor(Protocol):
    """Runs jobs: ``wait`` returns finished ones with a BatchResult, the training error, or WorkerLost."""

    progress: Progress  # where it reports "batch" and "segment" events; ``drive`` sets it

    def free(self) -> int: ...
    def submit(self, job: Job) -> None: ...
    def wait(self, timeout: float) -> list[tuple[Job, runner.BatchResult | Exception]]: ...
    def running(self) -> list[Job]: ...
    def capacity(
        self, cfg: RunConfig, agents_per_unit: int
    ) -> runner.Capacity: ...  # on the devices that train


class InlineExecutor:
    """Trains one job at a time in this process (``--workers 1``).

    With ``prefetch``, it also takes the next job while one trains and compiles that job's program
    on a background thread (``runner.prepare``), so compilation hides behind training: on an
    accelerator the device no longer idles through each new TPE shape's compile, and on a CPU the
    compile takes a spare core. The next job is claimed early (its trial is asked of TPE while the
    one before it runs, as with two workers; the sampler's constant liar covers it), and it holds
    its lease while it waits, so an interrupt releases it with the running one.
    """

    def __init__(self, progress: Progress = noop, prefetch: bool = False) -> None:
        self._job: Job | None = None
        self._next: Job | None = None
        self._compiling: threading.Thread | None = None
        self.prefetch = prefetch
        self.progress = progress

    def free(self) -> int:
        if self._job is None or (self.prefetch and self._next is None):
            return 1
        return 0

    def submit(self, job: Job) -> None:
        if self._job is None:
            self._job = job
            return
        assert self.prefetch and self._next is None
        self._next = job
        self._compiling = threading.Thread(
            target=_prepare_quietly, args=(job,), daemon=True, name=f"prepare {job.label}"
        )
        self._compiling.start()

    def running(self) -> list[Job]:
        return [j for j in (self._job, self._next) if j is not None]

    def capacity(self, cfg: RunConfig, agents_per_unit: int) -> runner.Capacity:
        return runner.capacity(cfg, agents_per_unit)

    def wait(self, timeout: float) -> list[tuple[Job, runner.BatchResult | Exception]]:
        job = self._job
        if job is None:
            return []

        def on_segment(p: runner.SegmentProgress) -> None:
            self.progress(
                "segment",
                {
                    "slot": 0,
                    "segment": p.segment,
                    "segments": p.segments,
                    "step": p.step,
                    "returns": p.mean_returns,
                },
            )
            if job.watch is not None and job.watch(p):
                raise Pruned(job.label, p.segment, p.segments)  # out of the trainer's segment loop

        self.progress(
            "batch",
            {
                "agents": len(job.seeds),
                "label": job.label,
                "slot": 0,
                "segments": runner.static_of(job.cfgs[0]).evals,
            },
        )
        try:
            outcome: runner.BatchResult | Exception = runner.train(
                job.cfgs, job.seeds, on_segment, program_steps=job.program_steps
            )
        except Exception as e:
            outcome = e
        self._job, self._next = self._next, None
        return [(job, outcome)]


def curve(result: runner.BatchResult, agents: Sequence[int]) -> dict[int, float]:
    """A trial's learning curve for Optuna's intermediate values: {env step per agent: the mean
    evaluation return over ``agents`` with a finite one at that step}; steps with none are left out."""
    out: dict[int, float] = {}
    first = result.agents[agents[0]] if len(agents) else None
    for k, step in enumerate(first.eval_steps if first is not None else ()):
        values = [
            result.agents[i].eval_returns[k]
            for i in agents
            if k < len(result.agents[i].eval_returns)
        ]
        finite = [float(v) for v in values if v is not None and math.isfinite(v)]
        if finite:
            out[int(step)] = sum(finite) / len(finite)
    return out


UNIT_KINDS = {"trial": "trial", "grid": "point", "final": "final"}


def finished_units(job: Job, result: runner.BatchResult, report: dict) -> dict:
    """The "finished" event of a stored job: each unit's study, kind ('trial' | 'point' | 'final'),
    value (mean final return of its agents with one, None if none) and weight (what the stage's
    ``done`` counts of it: 1, or its agents for finals), with the stage's done and total after it.
    A finals job's seeds of one study are one unit here (a chunk of seeds, one log line)."""
    groups: list[
        tuple[str, str, list[int]]
    ] = []  # (study, kind, agents); a finals job's seeds of one study are one
    for unit in job.units:
        kind = UNIT_KINDS.get(unit.key[1], unit.key[1])
        if kind == "final" and groups and groups[-1][:2] == (unit.key[0], kind):
            groups[-1][2].extend(unit.agents)
        else:
            groups.append((unit.key[0], kind, list(unit.agents)))
    units = []
    for study, kind, agents in groups:
        finals = [result.agents[i].final_return for i in agents]
        finite = [float(r) for r in finals if r is not None and math.isfinite(r)]
        units.append(
            {
                "study": study,
                "kind": kind,
                "value": sum(finite) / len(finite) if finite else None,
                "weight": len(agents) if kind == "final" else 1,
            }
        )
    return {
        "units": units,
        "done": int(report.get("done", 0)),
        "total": int(report.get("target", 0)),
    }


def _prepare_quietly(job: Job) -> None:
    """Compile a waiting job's program; an error here is raised again, where it belongs, when the
    job trains (``runner.train`` compiles what is not compiled yet)."""
    try:
        runner.prepare(job.cfgs, len(job.seeds), job.program_steps)
    except Exception:
        pass


def _next_job(stage: Stage, slots: int) -> Job | None:
    """``stage.next_job``, retried through an outage (``sweeper.state.outage``) and through other
    database errors a few times (a failed claim undoes itself); a full storage fails at once."""

    def claim() -> Job | None:
        return retry.blips(
            lambda: stage.next_job(slots),
            errors=(db.StorageError, optuna.exceptions.StorageInternalError),
            said=lambda e: f"claiming work failed ({retry.brief(e)}); retrying",
            passes=lambda e: transient(e) or out_of_space(e),
            tries=WRITE_RETRIES,
        )

    return outlast("claiming work", claim)


def drive(
    stage: Stage,
    executor: Executor,
    progress: Progress = noop,
    poll_seconds: float = POLL_SECONDS,
    reclaim_seconds: float = RECLAIM_SECONDS,
) -> None:
    """Run ``stage`` until it is done (see module docstring). On any exception, including
    SIGINT/SIGTERM, the running jobs are aborted (their leases released) before it propagates."""
    last_reclaim = -float("inf")
    waiting_reclaim = min(reclaim_seconds, stale_seconds() / 4)
    lost = 0
    executor.progress = progress
    try:
        while True:
            if time.monotonic() - last_reclaim >= reclaim_seconds:
                outlast("reclaiming dead workers' work", stage.reclaim)
                last_reclaim = time.monotonic()
            progress("trials", outlast("counting the stage's work", stage.report))
            while executor.free() > 0:
                job = _next_job(stage, executor.free())
                if job is None:
                    break
                executor.submit(job)
            if not executor.running():
                if outlast("counting the stage's work", stage.done):
                    progress("trials", outlast("counting the stage's work", stage.report))
                    return
                # nothing of this worker trains now, so a claim of its own that is still running is a
                # leftover (its undo failed in an outage): free it, or this stage would wait for it forever
                freed = outlast("releasing this command's leftover claims", stage.release_orphans)
                if freed:
                    diagnostics.warn(
                        f"released {freed} claims of this command that nothing was training (left "
                        "behind by a database outage); they are trained again"
                    )
                    continue
                progress(
                    "waiting", outlast("counting the stage's work", stage.report)
                )  # others hold the rest
                time.sleep(poll_seconds)
                # waiting on others' work: look for dead owners' leases more often, but no more often than
                # a lease can go stale (a reclaim reads every lease and trial of the study)
                last_reclaim = min(
                    last_reclaim, time.monotonic() - reclaim_seconds + waiting_reclaim
                )
                continue
            for job, outcome in executor.wait(poll_seconds):
                if isinstance(outcome, WorkerLost):
                    diagnostics.warn(f"{outcome}; its work goes back to the queue")
                    stage.abort(job, "worker process died")
                    lost += 1
                    if lost > MAX_LOST_JOBS * max(1, executor.free() + len(executor.running())):
                        raise SweepError(
                            f"{lost} worker processes died while training; last: {outcome}"
                        )
                    continue
                if isinstance(
                    outcome, Pruned
                ):  # stopped early on the stage's word: it tells the trial
                    stage.abort(job, "pruned")
                    progress(
                        "pruned",
                        {
                            "label": job.label,
                            "segment": outcome.segment,
                            "segments": outcome.segments,
                        },
                    )
                    continue
                if isinstance(outcome, Exception):
                    stage.abort(job, f"training failed: {type(outcome).__name__}")
                    raise outcome
                stage.finish(job, outcome)
                progress("told", {"label": job.label})
                progress(
                    "finished",
                    finished_units(
                        job, outcome, outlast("counting the stage's work", stage.report)
                    ),
                )
    except BaseException as e:
        reason = (
            f"interrupted ({e})"
            if not isinstance(e, Exception)
            else f"stopped ({type(e).__name__})"
        )
        for job in executor.running():
            try:
                stage.abort(job, reason)
            except Exception as abort_error:
                diagnostics.warn(f"could not release {job.label}: {abort_error}")
        raise
