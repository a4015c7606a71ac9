"""The final stage: each method's chosen configuration trained with fresh seeds, exactly once.

Seeds are ``FINAL_SEED_START + i`` (disjoint from every tuning seed) and leased one by one
(``db.leases``, kind 'final'), so concurrent ``final`` commands split them instead of each
training all of them. The configuration a method's finals use is stored with its study
(``final_config``) by the first command; a later command that would top them up with another
configuration is refused. An outer method's finals wait for a grid that other workers are still
finishing, and refuse a grid with unclaimed points unless ``allow_partial``. A co-optimised
variant (``coopt-{method}``, ``sweeper.stages.coopt``) is chosen as the baseline is: the best of
the first ``baseline_trials`` completed trials of its own study. ``sweeper.stages.paper`` reuses
this machinery for finals at the paper's published rows (their plans from ``studies.reference``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass

import optuna

from studies import coopt, hparams, search_space
from sweeper.config import RunConfig, get_method, get_task, resolve
from sweeper.errors import SweepError, UsageError
from sweeper.execution import runner
from sweeper.execution.chunks import chunk_size
from sweeper.execution.jobs import POLL_SECONDS, CapacityOf, Job, Progress, Unit, noop, store
from sweeper.stages.freeze import baseline_study, settled_best
from sweeper.stages.grids import grid_status, untold_points
from sweeper.stages.settle import release_own, settle
from sweeper.state import studies
from sweeper.state.leases import Worker
from sweeper.state.storage import Storage


@dataclass
class Plan:
    method: str
    study: str
    cfg: RunConfig
    seeds: list[int]
    source: str


def _canon(x: dict) -> str:
    """A configuration as comparable text (a record that predates a setting means its legacy value)."""
    return json.dumps(hparams.with_legacy(json.loads(json.dumps(x))), sort_keys=True)


def _same(a: dict, b: dict) -> bool:
    """Equal configurations, as stored (a record that predates a setting means its legacy value)."""
    return _canon(a) == _canon(b)


def _distinct(rows: list[dict]) -> list[dict]:
    """``rows`` less those equal to an earlier one by ``_same`` (finals recorded before a setting
    existed and their top-up after it are one configuration)."""
    return list({_canon(r): r for r in rows}.values())


def _decided_elsewhere(plan: Plan, decided: str) -> UsageError:
    return UsageError(
        f"{plan.study}: its final agents are trained with the configuration of {decided}; this command would use "
        f"{plan.source}. Top them up with the same choice (the same --trials and grid), or use another --storage"
    )


class FinalStage:
    """Final agents of ``methods`` on ``task`` (a Stage of ``sweeper.execution.jobs``)."""

    def __init__(
        self,
        storage: Storage,
        worker: Worker,
        task: str,
        methods: Sequence[str],
        seeds: int,
        baseline_trials: int,
        preset: str | None = None,
        allow_partial: bool = False,
        chunk: int | None = None,
        progress: Progress = noop,
        capacity: CapacityOf | None = None,
    ) -> None:
        """``chunk``: agents per program; None: as many as fit the devices, measured by ``capacity``
        (an executor's) once per group of equal shapes, or without ``capacity`` the whole group."""
        get_task(task)
        for m in methods:
            get_method(m)
        self._setup(storage, worker, seeds, chunk, progress, capacity)
        self.task, self.allow_partial = task, allow_partial
        base = baseline_study(storage, task)
        base_preset = base.user_attrs["preset"]
        if preset is not None and preset != base_preset:
            raise UsageError(
                f"--preset {preset!r}: the baseline study of {task!r} used preset {base_preset!r}; finals inherit it"
            )
        self.added = {m: 0 for m in methods}
        for m in methods:
            trial, source, study = self._chosen(m, base, baseline_trials)
            hp = studies.recorded_hyperparameters(
                study.study_name, trial
            )  # legacy values for later settings
            cfg = resolve(
                task, m, hp["preset"], {k: v for k, v in hp.items() if k in hparams.BY_NAME}
            )
            self._start(study, Plan(m, study.study_name, cfg, self.wanted, source))

    def _setup(
        self,
        storage: Storage,
        worker: Worker,
        seeds: int,
        chunk: int | None,
        progress: Progress,
        capacity: CapacityOf | None,
    ) -> None:
        """What every kind of finals shares: the checked seeds and chunk, no plans yet."""
        if seeds <= 0:
            raise UsageError(f"--seeds {seeds} is not allowed; allowed: a positive integer")
        if chunk is not None and chunk <= 0:
            raise UsageError(f"--chunk {chunk} is not allowed; allowed: a positive integer")
        self.storage, self.worker, self.chunk = storage, worker, chunk
        self.progress, self.capacity = progress, capacity
        self._fits: dict[tuple, int] = {}  # static key -> agents per program (chunk None)
        self.wanted = [search_space.FINAL_SEED_START + i for i in range(seeds)]
        self.plans: list[Plan] = []

    def _start(self, study: optuna.Study, plan: Plan, label: str | None = None) -> None:
        """Take on ``plan`` (its finals recorded with ``study``): refused before any work if its
        configuration differs from the one its finals were decided with. ``label``: how the
        progress line names it (default: the method)."""
        self._record(study, plan)
        self._adopt(plan)
        self.plans.append(plan)
        have = len(self._done(plan))
        self.progress(
            "plan",
            {
                "method": plan.method,
                "label": label or plan.method,
                "source": plan.source,
                "have": have,
                "todo": len(plan.seeds) - have,
            },
        )

    # -- configurations ---------------------------------------------------------------------
    def _chosen(
        self, method: str, base: optuna.Study, baseline_trials: int
    ) -> tuple[optuna.trial.FrozenTrial, str, optuna.Study]:
        if method == "baseline":
            return self._best_of_first(base, baseline_trials, "baseline")
        if coopt.base_of(method) is not None:
            return self._chosen_coopt(method, base, baseline_trials)
        study = studies.load_study(self.storage, studies.study_name(self.task, method))
        if study is None:
            raise UsageError(
                f"no {method} grid for task {self.task!r}; run `sweeper grid {method} --task {self.task}` first"
            )
        while True:
            done, held, target = grid_status(self.storage, self.task, method)
            untold = untold_points(self.storage, study)
            if not untold and (done >= target or (self.allow_partial and not held)):
                break
            if not untold and not held:
                raise UsageError(
                    f"the {method} grid of {self.task!r} has {done}/{target} points; finish it with "
                    f"`sweeper grid {method} --task {self.task}`, or pass --allow-partial to use what is there"
                )
            why = (
                f"{held} grid points still training"
                if held
                else f"{untold} grid points stored, their trials not told yet"
            )
            self.progress("waiting", {"reason": f"{study.study_name}: {why}"})
            time.sleep(POLL_SECONDS)
            settle(self.storage, self.worker, study, "grid")
        complete = [t for t in studies.complete_trials(study) if "grid_id" in t.user_attrs]
        if not complete:
            raise UsageError(f"the {method} grid of {self.task!r} has no completed point")
        best = max(complete, key=studies.complete_value)
        return best, f"best of {len(complete)}/{target} grid points: trial {best.number}", study

    def _chosen_coopt(
        self, method: str, base: optuna.Study, trials: int
    ) -> tuple[optuna.trial.FrozenTrial, str, optuna.Study]:
        """A co-optimised variant's choice: the best of the first ``trials`` completed trials of
        ``{task}/coopt-{method}``, trained at the baseline study's preset."""
        outer = coopt.base_of(method)
        study = studies.load_study(self.storage, studies.study_name(self.task, method))
        if study is None:
            raise UsageError(
                f"no {method} study for task {self.task!r}; run `sweeper coopt {outer} --task "
                f"{self.task}` first"
            )
        if study.user_attrs.get("preset") != base.user_attrs.get("preset"):
            raise UsageError(
                f"{study.study_name} used preset {study.user_attrs.get('preset')!r}, the baseline "
                f"study {base.user_attrs.get('preset')!r}; their finals would not be comparable"
            )
        return self._best_of_first(study, trials, method)

    def _best_of_first(
        self, study: optuna.Study, trials: int, what: str
    ) -> tuple[optuna.trial.FrozenTrial, str, optuna.Study]:
        """The best of the first ``trials`` completed trials of TPE study ``study`` (the baseline's
        or a co-optimisation's), with the line that says so."""
        best = settled_best(
            self.storage, self.worker, study, trials, strict=False, progress=self.progress
        )
        n = studies.complete_count(self.storage, study)
        return (
            best,
            f"best of the first {min(trials, n)} completed {what} trials: trial {best.number}",
            study,
        )

    def _record(self, study: optuna.Study, plan: Plan) -> None:
        """Refuse, before any work, a command whose choice differs from the finals' decided one.

        The configuration is decided (recorded) only under the lock that claims the seeds
        (:meth:`_claim`), so a command that started earlier but claims later cannot train another
        one beside it; this early check only spares a doomed command its set-up.
        """
        with self.storage.leases.study_lock(study.study_name):
            self._check_decided(self._reloaded(study.study_name), plan)

    def _reloaded(self, name: str) -> optuna.Study:
        """Study ``name``, read again under its lock: one the finals were chosen from (no command
        deletes a study)."""
        study = studies.load_study(self.storage, name)
        if study is None:
            raise SweepError(f"study {name!r} is no longer in the storage; re-run the command")
        return study

    def _check_decided(self, study: optuna.Study, plan: Plan) -> dict | None:
        """The stored record if it is this plan's choice or not yet decided (no final work exists
        for the study); UsageError if finals were started with another configuration."""
        mine = plan.cfg.hyperparameters()
        rows = _distinct(self.storage.results.final_configurations(plan.study))
        if len(rows) > 1:
            raise UsageError(
                f"{plan.study}: its final agents hold {len(rows)} configurations (finals mixed by an earlier version "
                "or an import); `sweeper report` leaves them out of the aggregates. Train the finals again in "
                "another --storage"
            )
        stored = study.user_attrs.get("final_config")
        decided = stored["source"] if stored is not None else "an earlier command's choice"
        if rows and not _same(rows[0], mine):
            raise self._conflict(plan, decided)
        if stored is None or _same(stored["hyperparameters"], mine):
            return stored
        if rows or self.storage.leases.leases(plan.study, "final"):
            raise self._conflict(plan, decided)
        return None  # a record no work was ever claimed under: this command decides

    def _conflict(self, plan: Plan, decided: str) -> UsageError:
        """The refusal of a command whose configuration is not the one ``plan``'s finals hold."""
        return _decided_elsewhere(plan, decided)

    def _claim(self, plan: Plan, seeds: list[int]) -> list[int]:
        """Claim ``seeds`` of ``plan``, deciding the finals' configuration under the same lock:
        the first claim records it, every later claim (any command's) must match it."""
        if not seeds:
            return []
        with self.storage.leases.study_lock(plan.study):
            study = self._reloaded(plan.study)
            if self._check_decided(study, plan) is None:
                study.set_user_attr(
                    "final_config",
                    {"hyperparameters": plan.cfg.hyperparameters(), "source": plan.source},
                )
            return self.storage.leases.claim(plan.study, "final", seeds, self.worker.id)

    def _adopt(self, plan: Plan) -> None:
        """Final rows stored without a lease (version 1 of this code, imports) count as done."""
        leased = {lease.item for lease in self.storage.leases.leases(plan.study, "final")}
        rows = self.storage.results.final_seeds(plan.study) - leased
        if rows:
            self.storage.leases.adopt_done(plan.study, "final", {s: None for s in rows})

    # -- counts -----------------------------------------------------------------------------
    def _leases(self, plan: Plan) -> dict[int, str]:
        return {
            lease.item: lease.state for lease in self.storage.leases.leases(plan.study, "final")
        }

    def _done(self, plan: Plan) -> set[int]:
        return {s for s, state in self._leases(plan).items() if state == "done"} & set(plan.seeds)

    def report(self) -> dict:
        done = sum(len(self._done(p)) for p in self.plans)
        return {"done": done, "target": sum(len(p.seeds) for p in self.plans)}

    def done(self) -> bool:
        return all(len(self._done(p)) == len(p.seeds) for p in self.plans)

    def reclaim(self) -> None:
        for plan in self.plans:
            leases = self.storage.leases.leases(plan.study, "final")
            for owner in self.worker.dead(
                {lease.owner for lease in leases if lease.state == "running"}
            ):
                self.storage.leases.reclaim(plan.study, "final", owner)

    def release_orphans(self) -> int:
        return sum(
            release_own(self.storage, self.worker, None, plan.study, "final") for plan in self.plans
        )

    # -- work -------------------------------------------------------------------------------
    def _chunk(self, cfg: RunConfig, free: int) -> int:
        """Agents per program for ``cfg``'s group: ``chunk``, or as many as the devices hold."""
        if self.chunk is not None:
            return self.chunk
        if self.capacity is None:
            return free
        if (
            not self._fits
        ):  # every group at once, at the stage's first job, while every worker is idle
            for plan in self.plans:
                key = runner.static_key(plan.cfg)
                if key in self._fits:
                    continue
                # asked in trials' worth of agents: that program is compiled already
                got = self.capacity(plan.cfg, search_space.SEEDS_PER_TRIAL)
                self._fits[key] = got.units * search_space.SEEDS_PER_TRIAL
                self.progress(
                    "capacity",
                    {
                        "label": f"{plan.cfg.task.name} finals",
                        "units": self._fits[key],
                        "unit": "agent",
                        "capacity": got,
                    },
                )
        return self._fits.get(runner.static_key(cfg), search_space.SEEDS_PER_TRIAL)

    def next_job(self, slots: int) -> Job | None:
        groups: dict[tuple, list[Plan]] = {}
        for plan in self.plans:
            groups.setdefault(runner.static_key(plan.cfg), []).append(plan)
        for group in groups.values():
            free = []
            for plan in group:
                leased = self._leases(plan)
                free += [(plan, s) for s in plan.seeds if s not in leased]
            if not free:
                continue
            take = free[: chunk_size(len(free), self._chunk(group[0].cfg, len(free)), slots)]
            units: list[Unit] = []
            cfgs: list[RunConfig] = []
            seeds: list[int] = []
            for plan in group:
                mine = self._claim(plan, [s for p, s in take if p is plan])
                for s in mine:
                    units.append(
                        Unit((plan.study, "final", s), None, range(len(seeds), len(seeds) + 1))
                    )
                    cfgs.append(plan.cfg)
                    seeds.append(s)
            if units:
                methods = sorted({u.key[0] for u in units})
                group_agents = sum(
                    len(p.seeds) for p in group
                )  # the group's seeds share its programs
                return Job(
                    "final",
                    cfgs,
                    seeds,
                    units,
                    label=f"{cfgs[0].task.name} finals ({', '.join(methods)}): {len(seeds)} agents",
                    extra={"methods": methods},
                    program_steps=group_agents * runner.used_timesteps(cfgs[0]),
                )
        return None

    def finish(self, job: Job, result: runner.BatchResult) -> None:
        if store(self.storage, self.worker, job, result):
            for unit in job.units:
                self.added[self.cfg_method(unit.key[0])] += 1

    def cfg_method(self, study: str) -> str:
        return next(p.method for p in self.plans if p.study == study)

    def abort(self, job: Job, reason: str) -> None:
        self.worker.release(job.keys, f"{job.label}: releasing its seeds")
