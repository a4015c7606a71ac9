"""The baseline stage: Optuna TPE over the paper's search space until N trials are COMPLETE.

Exactly N: a worker asks for a new trial only under the study lock and only while COMPLETE plus
RUNNING trials are fewer than the target, so concurrent workers never overshoot it; a trial that
FAILs, or that ``--pruner`` stops early (PRUNED, ``sweeper.state.pruning``), frees its place, and
a worker whose last trials are others' waits for them (reclaiming dead owners) instead of leaving
the target short. Each trial's sampling randomness is derived from
(study seed, trial number) and its 4 agent seeds from (study seed, study, trial number).

The same stage, given another study method and search space, runs a co-optimisation
(``sweeper.stages.coopt``): the sampler, seeds, leases and targets are this stage's.
"""

from __future__ import annotations

import contextlib
import functools
import math
import statistics
from dataclasses import dataclass

import numpy as np
import optuna

from studies import hparams, search_space
from sweeper import diagnostics, limits
from sweeper.config import get_preset, get_task, resolve
from sweeper.errors import SweepError, UsageError
from sweeper.execution import runner
from sweeper.execution.jobs import (
    NO_FINITE_EVALUATION,
    Job,
    Progress,
    Unit,
    curve,
    noop,
    store,
    trial_value,
)
from sweeper.stages.settle import fail, release_own, settle
from sweeper.state import pruning, studies
from sweeper.state.leases import Worker
from sweeper.state.storage import Storage

MAX_TRIALS = limits.MAX_TRIALS


@dataclass(frozen=True)
class SweepOptions:
    preset: str
    seed: int = 0
    sets: tuple[
        tuple[str, object], ...
    ] = ()  # fixed values; a fixed searched dimension is not searched
    max_failures: int | None = (
        None  # FAILed trials (no finite evaluation) before the sweep stops; None: the target
    )
    pruner: str = "none"  # ``--pruner``: one of ``sweeper.state.pruning.PRUNERS`` (the paper: none)


def base_attrs(task: str, options: SweepOptions) -> dict:
    return {"task": task, "preset": options.preset, "sets": [list(s) for s in options.sets]}


def tuning_seeds(base_seed: int, study: str, number: int) -> list[int]:
    """The agent seeds of trial (or grid point) ``number``: SEEDS_PER_TRIAL distinct seeds from the
    tuning range, drawn without replacement from (seed, number, study name)."""
    lo, hi = search_space.TUNING_SEED_RANGE
    rng = np.random.default_rng([base_seed, number] + [ord(c) for c in study])
    return sorted(
        int(s)
        for s in rng.choice(hi - lo + 1, size=search_space.SEEDS_PER_TRIAL, replace=False) + lo
    )


def searched(
    fixed: dict, space: tuple[search_space.Dimension, ...] = search_space.BASELINE_SPACE
) -> tuple[search_space.Dimension, ...]:
    """The search space less the dimensions fixed with ``--set`` (fixed values are not searched)."""
    return tuple(d for d in space if d.name not in fixed)


def suggest_baseline(
    trial: optuna.Trial,
    fixed: dict,
    space: tuple[search_space.Dimension, ...] = search_space.BASELINE_SPACE,
) -> dict:
    """Sample ``space`` (the paper's search space by default; less ``fixed`` dimensions); returns
    hyperparameter values."""
    values = {}
    for d in searched(fixed, space):
        if d.scale == "pow2":
            values[d.name] = 2 ** trial.suggest_int(f"log2_{d.name}", int(d.low), int(d.high))
        elif d.scale == "int":
            values[d.name] = trial.suggest_int(d.name, int(d.low), int(d.high))
        else:
            values[d.name] = trial.suggest_float(d.name, d.low, d.high, log=d.scale == "log")
    return values


def check_target(trials: int, flag: str = "--trials") -> int:
    """A study's target: an int in 1..MAX_TRIALS (``sweeper.limits``: a bool or a float is refused)."""
    return limits.trials(trials, flag)


class BaselineStage:
    """``{task}/{method}`` toward ``target`` COMPLETE trials (a Stage of ``sweeper.execution.jobs``):
    the baseline (``method`` 'baseline' over the paper's space) or, with another registered run
    method and its ``space``, a co-optimisation (``sweeper.stages.coopt``)."""

    def __init__(
        self,
        storage: Storage,
        worker: Worker,
        task: str,
        target: int,
        options: SweepOptions,
        progress: Progress = noop,
        method: str = "baseline",
        space: tuple[search_space.Dimension, ...] = search_space.BASELINE_SPACE,
    ) -> None:
        get_task(task)
        get_preset(options.preset)
        self.storage, self.worker, self.task, self.options = storage, worker, task, options
        self.method, self.space = method, tuple(space)
        self.target = check_target(target)
        self.max_failures = (
            options.max_failures if options.max_failures is not None else self.target
        )
        if self.max_failures <= 0:
            raise UsageError(
                f"--max-failures {self.max_failures} is not allowed; allowed: a positive integer"
            )
        self.fixed = dict(options.sets)
        pruner = pruning.check_pruner(options.pruner)
        name = studies.study_name(task, method)
        existing = studies.load_study(storage, name)
        if (
            existing is not None
            and "pruner" not in existing.user_attrs
            and pruner != "none"
            and existing.get_trials(deepcopy=False)
        ):  # trained before --pruner existed: unpruned
            raise UsageError(
                f"study {name!r} exists with pruner='none' (its trials predate --pruner), not "
                f"{pruner!r}; use another --storage or the study's own pruner"
            )
        tpe_args = studies.recorded_tpe_args(existing)
        self._keep_legacy_trainer(existing)
        attrs = dict(
            base_attrs(task, options),
            method=method,
            search_space=search_space.space_signature(searched(self.fixed, self.space)),
            optuna_version=optuna.__version__,
            seed=options.seed,
            pruner=pruner,
            trainer={k: self.fixed.get(k, hparams.spec(k).default) for k in hparams.LEGACY},
        )
        self.study = studies.open_study(
            storage,
            name,
            studies.tpe_sampler(options.seed, tpe_args),
            dict(attrs, sampler=studies.sampler_record(options.seed, tpe_args))
            if existing is None
            else attrs,
        )
        self.study.set_user_attr(
            "target", self.target
        )  # the latest command's: a target can be lowered
        self.progress = progress
        self.pruner = (
            None
            if pruner == "none"
            else pruning.TrialPruner(pruner, get_preset(options.preset).num_evals)
        )
        self._curves: dict[
            int, dict[int, float]
        ] = {}  # trial number -> {env step: mean evaluation return}
        self._pruned: set[int] = (
            set()
        )  # trials whose watch said stop (told PRUNED when their job ends)

    def _keep_legacy_trainer(self, existing: optuna.Study | None) -> None:
        """A study with trials goes on training its new trials as those were trained: with the
        trainer options its ``trainer`` record holds (the defaults of its time, whatever today's
        are), and with the ``hparams.LEGACY`` value of each option the record predates (no record at all:
        every one). A ``--set`` of another value is refused."""
        if existing is None or not existing.get_trials(deepcopy=False):
            return
        recorded = existing.user_attrs.get("trainer", {})
        trained = {**{k: v for k, v in hparams.LEGACY.items() if k not in recorded}, **recorded}
        clash = {k: v for k, v in self.fixed.items() if k in trained and v != trained[k]}
        if clash:
            k, v = next(iter(clash.items()))
            why = "it predates the setting" if k not in recorded else "its trainer record"
            raise UsageError(
                f"study {existing.study_name!r} was trained with {k}={trained[k]} ({why}), not {v}; "
                f"use another --storage or leave {k} unset"
            )
        for k, v in trained.items():
            self.fixed.setdefault(k, v)

    # -- counts -----------------------------------------------------------------------------
    def _counts(self) -> dict[str, int]:
        counts = studies.state_counts(self.storage, self.study, NO_FINITE_EVALUATION)
        return {
            "done": counts.get("COMPLETE", 0),
            "running": counts.get("RUNNING", 0),
            "pruned": counts.get("PRUNED", 0),
            "diverged": counts["FAIL:" + NO_FINITE_EVALUATION],
        }

    def report(self) -> dict:
        return dict(self._counts(), target=self.target)

    def done(self) -> bool:
        return self._counts()["done"] >= self.target

    def reclaim(self) -> None:
        settle(self.storage, self.worker, self.study, "trial")

    def release_orphans(self) -> int:
        return release_own(self.storage, self.worker, self.study, self.study.study_name, "trial")

    # -- work -------------------------------------------------------------------------------
    def next_job(self, slots: int) -> Job | None:
        name = self.study.study_name
        with self.storage.leases.study_lock(name):
            counts = self._counts()
            if counts["done"] + counts["running"] >= self.target:
                return None
            if counts["diverged"] >= self.max_failures:
                raise SweepError(
                    f"{name}: {counts['diverged']} trials failed (an agent never had a finite evaluation), the cap "
                    f"(--max-failures {self.max_failures}); {counts['done']}/{self.target} complete. Check the "
                    "search space and the --set values, or raise --max-failures"
                )
            trial = studies.with_retries("asking for a trial", self.study.ask)
            try:
                self.storage.leases.claim(
                    name, "trial", [trial.number], self.worker.id, {trial.number: trial.number}
                )
                values = suggest_baseline(trial, self.fixed, self.space)
                cfg = resolve(self.task, self.method, self.options.preset, {**self.fixed, **values})
                seeds = tuning_seeds(self.options.seed, name, trial.number)
                studies.set_trial_attrs(
                    self.storage,
                    self.study,
                    trial.number,
                    {
                        "hyperparameters": cfg.hyperparameters(),
                        "seeds": seeds,
                        "owner": self.worker.id,
                    },
                )
            except (
                BaseException
            ) as e:  # half made: undo it (what cannot be undone now, ``settle`` does later)
                with contextlib.suppress(Exception):
                    self.storage.leases.release([(name, "trial", trial.number)], self.worker.id)
                with contextlib.suppress(Exception):
                    fail(
                        self.storage,
                        self.study,
                        trial.number,
                        "invalid configuration"
                        if isinstance(e, UsageError)
                        else f"not started: {type(e).__name__}",
                    )
                raise
        unit = Unit((name, "trial", trial.number), trial.number, range(len(seeds)))
        watch = None if self.pruner is None else functools.partial(self._watch, trial.number)
        return Job(
            "sweep",
            [cfg] * len(seeds),
            seeds,
            [unit],
            label=f"{name} trial {trial.number}",
            watch=watch,
        )

    def _watch(self, number: int, p: runner.SegmentProgress) -> bool:
        """``Job.watch`` of trial ``number`` (``--pruner``): record the evaluation, then ask the
        pruner; True (stop) from the first time it says so on. A trial's last evaluation is never
        pruned (nothing is left to save: a trial that trained it is COMPLETE with its agents, even
        when a stop came too late), and a check that fails (the storage) lets it train on."""
        finite = [float(r) for r in p.mean_returns if r is not None and math.isfinite(r)]
        curve = self._curves.setdefault(number, {})
        if finite:
            curve[int(p.step)] = statistics.fmean(finite)
        if p.segment >= p.segments:
            return False
        if number in self._pruned:
            return True
        if not finite:
            return False
        assert self.pruner is not None  # (``next_job`` gives a job a watch only with a pruner)
        try:
            stop = self.pruner.should_prune(self.storage, self.study, number, curve)
        except Exception as e:
            diagnostics.warn(
                f"{self.study.study_name} trial {number}: pruning check failed "
                f"({type(e).__name__}: {' '.join(str(e).split())[:160]}); it trains on"
            )
            return False
        if stop:
            self._pruned.add(number)
        return stop

    def finish(self, job: Job, result: runner.BatchResult) -> None:
        (unit,) = job.units
        self._curves.pop(unit.trial, None)
        # a job whose stop came after its last evaluation (``--workers K``) ends here, trained in full
        self._pruned.discard(unit.trial)
        if store(self.storage, self.worker, job, result):
            value = trial_value([a.final_return for a in result.agents])
            studies.tell(
                self.storage,
                self.study,
                unit.trial,
                value,
                None if value is not None else NO_FINITE_EVALUATION,
                intermediate=curve(result, unit.agents),
            )

    def abort(self, job: Job, reason: str) -> None:
        """Release the job's lease and FAIL its trial; a trial that its watch pruned is told PRUNED
        with the evaluations it trained instead (no rows are stored: its agents have no final
        evaluation, and the report's agents are the trained ones), before its lease goes, so that
        no reclaim takes the leaseless RUNNING trial for an orphan meanwhile. Every storage call
        here waits out an outage (``sweeper.state.outage``), as the rest of the command does."""
        for unit in job.units:  # a lease already done (rows stored) is left for ``settle`` to heal
            trained = self._curves.pop(unit.trial, None) or {}
            what = f"{job.label}: releasing its lease"
            if unit.trial in self._pruned:
                self._pruned.discard(unit.trial)
                studies.tell_pruned(self.storage, self.study, unit.trial, trained)
                self.worker.release([unit.key], what)
            elif self.worker.release([unit.key], what):
                fail(self.storage, self.study, unit.trial, reason)
