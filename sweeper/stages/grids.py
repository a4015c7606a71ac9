"""The grid stage: every point of an outer method's grid on the frozen base, exactly once.

Points are leased by grid id (``db.leases``, kind 'grid'), never queued: a worker claims free
points, creates one RUNNING Optuna trial per point (params fixed to the point), trains them
together, and stores rows and 'done' leases in one transaction. A point whose agents never had a
finite evaluation is FAIL in Optuna but done all the same, so a resume never trains it again.
A worker with nothing left to claim waits for the points others hold, reclaiming dead owners, so
the command returns only on a complete grid. Points that share the base's static config train
together, ``chunk`` points (x 4 seeds) per compiled program.
"""

from __future__ import annotations

import optuna
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState

from studies import methods, search_space
from sweeper.config import RunConfig, get_preset, get_task, resolve
from sweeper.errors import UsageError
from sweeper.execution import runner
from sweeper.execution.chunks import chunk_size
from sweeper.execution.jobs import (
    NO_FINITE_EVALUATION,
    CapacityOf,
    Job,
    Progress,
    Unit,
    curve,
    noop,
    store,
    trial_value,
)
from sweeper.stages.baseline import tuning_seeds
from sweeper.stages.freeze import base_overrides, frozen_base
from sweeper.stages.requests import GridSpec
from sweeper.stages.settle import fail, release_own, settle
from sweeper.state import studies
from sweeper.state.leases import Worker
from sweeper.state.storage import Storage

LEGACY_DONE_FAILURES = (
    NO_FINITE_EVALUATION,
    "diverged",
)  # "diverged": how version 1 marked such points


def grid_of(method: str) -> search_space.Grid:
    if method not in methods.GRIDS:
        raise UsageError(f"unknown grid method {method!r}; allowed: {', '.join(methods.GRIDS)}")
    return methods.GRIDS[method]


class GridStage:
    """``{task}/{method}`` on the frozen base (a Stage of ``sweeper.execution.jobs``)."""

    def __init__(
        self,
        storage: Storage,
        worker: Worker,
        spec: GridSpec,
        progress: Progress = noop,
        capacity: CapacityOf | None = None,
    ) -> None:
        """``spec.chunk``: points per program; None: as many as fit the devices, measured by
        ``capacity`` (an executor's, so a worker's devices answer) when the first job is claimed."""
        task, method, freeze_at, preset, chunk = (
            spec.task,
            spec.method,
            spec.freeze_at,
            spec.preset,
            spec.chunk,
        )
        seed, with_zero = spec.seed, spec.with_zero
        get_task(task)
        self.grid = grid_of(method)
        if chunk is not None and chunk <= 0:
            raise UsageError(f"--chunk {chunk} is not allowed; allowed: a positive integer or auto")
        if chunk is None and capacity is None:
            raise ValueError("chunk=None (auto) needs a capacity function")
        self.storage, self.worker, self.task, self.method, self.chunk = (
            storage,
            worker,
            task,
            method,
            chunk,
        )
        self.capacity, self.progress = capacity, progress
        best, base_study = frozen_base(storage, worker, task, freeze_at, progress)
        self.preset = base_study.user_attrs["preset"]
        if preset is not None and preset != self.preset:
            raise UsageError(
                f"--preset {preset!r}: the baseline study of {task!r} used preset {self.preset!r}; grids inherit it"
            )
        self.seed = int(base_study.user_attrs.get("seed", 0)) if seed is None else seed
        stride = get_preset(self.preset).grid_stride
        self.points = self.grid.points(stride, with_zero)
        self.with_zero = with_zero
        attrs = {
            "task": task,
            "method": method,
            "preset": self.preset,
            "freeze_at": freeze_at,
            "base_trial": best.number,
            "base": base_overrides(best, base_study.study_name),
            "grid": [list(a) for a in self.grid.axes],
            "grid_stride": stride,
            "with_zero": with_zero,
            "sets": base_study.user_attrs.get("sets", []),
            "seed": self.seed,
        }
        self.study = studies.open_study(
            storage,
            studies.study_name(task, method),
            optuna.samplers.RandomSampler(seed=self.seed),
            attrs,
        )
        self.study.set_user_attr("target", len(self.points))
        self.base = {
            **dict(tuple(s) for s in attrs["sets"]),
            **base_overrides(best, base_study.study_name),
        }
        self.distributions = {
            name: FloatDistribution(*self.grid.bounds(name, with_zero))
            for name, _ in self.grid.axes
        }
        self._adopt()

    def _adopt(self) -> None:
        """Points evaluated without a lease (by version 1 of this code, or imported) count as done;
        version 1's queued points are retired (points are leased now, not queued)."""
        name = self.study.study_name
        with self.storage.leases.study_lock(name):
            leased = {lease.item for lease in self.storage.leases.leases(name, "grid")}
            done: dict[int, int | None] = {}  # grid id -> its trial number
            for t in self.study.get_trials(deepcopy=False):
                gid = t.user_attrs.get("grid_id")
                finished = t.state == TrialState.COMPLETE or (
                    t.state == TrialState.FAIL
                    and t.user_attrs.get("failure") in LEGACY_DONE_FAILURES
                )
                if gid is not None and gid not in leased and finished:
                    done.setdefault(int(gid), t.number)
                if t.state == TrialState.WAITING:
                    studies.tell(
                        self.storage,
                        self.study,
                        t.number,
                        None,
                        "superseded: grid points are leased, not queued",
                    )
            if done:
                self.storage.leases.adopt_done(name, "grid", done)

    # -- counts -----------------------------------------------------------------------------
    def report(self) -> dict:
        leases = self.storage.leases.leases(self.study.study_name, "grid")
        return {
            "done": sum(lease.state == "done" for lease in leases),
            "running": sum(lease.state == "running" for lease in leases),
            "target": len(self.points),
        }

    def done(self) -> bool:
        leases = self.storage.leases.leases(self.study.study_name, "grid")
        return {lease.item for lease in leases if lease.state == "done"} >= set(
            range(len(self.points))
        )

    def reclaim(self) -> None:
        settle(self.storage, self.worker, self.study, "grid")

    def release_orphans(self) -> int:
        return release_own(self.storage, self.worker, self.study, self.study.study_name, "grid")

    # -- work -------------------------------------------------------------------------------
    def _chunk(self) -> int:
        """Points per program: ``--chunk``, or (auto) as many as the devices hold, asked once."""
        if self.chunk is None:
            assert self.capacity is not None  # (the constructor requires one for chunk=None)
            cfg = resolve(self.task, self.method, self.preset, {**self.base, **self.points[0]})
            got = self.capacity(cfg, search_space.SEEDS_PER_TRIAL)
            self.chunk = min(got.units, len(self.points))
            self.progress(
                "capacity",
                {
                    "label": self.study.study_name,
                    "units": self.chunk,
                    "unit": "point",
                    "capacity": got,
                },
            )
        return self.chunk

    def next_job(self, slots: int) -> Job | None:
        name = self.study.study_name
        units: list[Unit] = []
        cfgs: list[RunConfig] = []
        seeds: list[int] = []
        if self.chunk is None and not self.done():
            self._chunk()  # outside the study lock: it may compile
        with self.storage.leases.study_lock(name):
            leased = {lease.item for lease in self.storage.leases.leases(name, "grid")}
            free = [gid for gid in range(len(self.points)) if gid not in leased]
            if not free:
                return None
            # (measured above: a done lease is never deleted, so a free point means not done())
            assert self.chunk is not None
            got = self.storage.leases.claim(
                name, "grid", free[: chunk_size(len(free), self.chunk, slots)], self.worker.id
            )
            try:
                made = []  # (grid id, its configuration, its seeds)
                for gid in got:
                    point = self.points[gid]
                    made.append(
                        (
                            gid,
                            resolve(self.task, self.method, self.preset, {**self.base, **point}),
                            tuning_seeds(self.seed, name, gid),
                        )
                    )
                numbers = studies.create_running_trials(
                    self.storage,
                    self.study,
                    [
                        (
                            self.points[gid],
                            {
                                "grid_id": gid,
                                "hyperparameters": cfg.hyperparameters(),
                                "seeds": point_seeds,
                                "owner": self.worker.id,
                            },
                        )
                        for gid, cfg, point_seeds in made
                    ],
                    self.distributions,
                )
                self.storage.leases.set_trial_numbers(
                    name, "grid", {gid: n for (gid, _, _), n in zip(made, numbers)}, self.worker.id
                )
                for (gid, cfg, point_seeds), number in zip(made, numbers):
                    units.append(
                        Unit(
                            (name, "grid", gid),
                            number,
                            range(len(seeds), len(seeds) + len(point_seeds)),
                        )
                    )
                    cfgs += [cfg] * len(point_seeds)
                    seeds += point_seeds
            except BaseException:
                self.storage.leases.release([(name, "grid", gid) for gid in got], self.worker.id)
                for unit in units:
                    fail(self.storage, self.study, unit.trial, "invalid configuration")
                raise
        if not units:
            return None
        program_steps = (
            len(self.points) * search_space.SEEDS_PER_TRIAL * runner.used_timesteps(cfgs[0])
        )  # all chunks' program
        return Job(
            "sweep",
            cfgs,
            seeds,
            units,
            label=f"{name}: {len(units)} point(s)",
            program_steps=program_steps,
        )

    def finish(self, job: Job, result: runner.BatchResult) -> None:
        if store(self.storage, self.worker, job, result):
            for unit in job.units:
                value = trial_value([result.agents[i].final_return for i in unit.agents])
                studies.tell(
                    self.storage,
                    self.study,
                    unit.trial,
                    value,
                    None if value is not None else NO_FINITE_EVALUATION,
                    intermediate=curve(result, unit.agents),
                )

    def abort(self, job: Job, reason: str) -> None:
        for unit in job.units:  # a lease already done (rows stored) is left for ``settle`` to heal
            if self.worker.release([unit.key], f"{job.label}: releasing its point"):
                fail(self.storage, self.study, unit.trial, reason)


def grid_status(storage: Storage, task: str, method: str) -> tuple[int, int, int]:
    """(points done, points held by workers, points in the grid) of a stored grid study."""
    study = studies.load_study(storage, studies.study_name(task, method))
    if study is None:
        return 0, 0, 0
    leases = storage.leases.leases(study.study_name, "grid")
    target = int(study.user_attrs.get("target", 0))
    return (
        sum(lease.state == "done" for lease in leases),
        sum(lease.state == "running" for lease in leases),
        target,
    )


def untold_points(storage: Storage, study: optuna.Study) -> int:
    """Grid points whose rows are stored (lease done) while their trial is still RUNNING: the
    moment between a worker's store and its tell, or a worker that died in it (``settle`` heals
    those). A choice of the best point must wait for them, or it is made from part of the grid."""
    running = {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
    return sum(
        lease.state == "done" and lease.trial_number in running
        for lease in storage.leases.leases(study.study_name, "grid")
    )
