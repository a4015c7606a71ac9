"""The sweep protocol: baseline TPE, freeze, outer-PPO grids, 64-seed finals (DESIGN.md).

Durable state lives in storage: every command can be re-run and resumes toward its target.
Trials are Optuna trials of the studies ``{task}/{method}``; every trained agent is one row of the
results table ``runs``, written in one transaction with its evaluations once its batch finished.

Decisions:
* Trial value = mean final absolute return of its 4 agents. If any agent diverged the value
  would be NaN, so the trial is told FAIL (as Optuna does with a NaN objective, as the paper's
  sweeps did); its agents' rows are kept with status 'diverged'/'ok', since they are real agents
  and count for normalisation. ``--trials`` counts COMPLETE trials only.
* Powers of two are searched as integer exponents (Optuna params ``log2_num_envs`` ...); the
  values used are recorded in each trial's user attribute ``hyperparameters``.
* A trial whose worker crashed (RUNNING with a heartbeat older than ``stale_seconds``), or that
  raised, is marked FAIL and its rows, if any, are deleted; baseline continues with new trials,
  grid points are re-enqueued.
* Grid points are enqueued once (user attribute ``grid_id``) and popped from Optuna's queue, which
  RDB storages hand out once; a popped point that is already COMPLETE or RUNNING elsewhere is
  dropped, so each point is evaluated exactly once.
"""

from __future__ import annotations

import datetime as dt
import json
import statistics
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np
import optuna
from optuna.trial import TrialState

import db
from studies import hparams as H
from studies import search_space as S
from studies.methods import OUTER_METHODS
from sweeper import runner
from sweeper.config import RunConfig, get_method, get_preset, get_task, resolve
from sweeper.errors import UsageError
from sweeper.storage import Storage

TPE_ARGS = dict(n_startup_trials=10, n_ei_candidates=24, multivariate=False, constant_liar=False)
STALE_SECONDS = 900.0

Progress = Callable[[str, dict], None]  # event name, fields


def _noop(event: str, fields: dict) -> None:
    pass


def study_name(task: str, method: str) -> str:
    return f"{task}/{method}"


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat()


def _records(cfgs: Sequence[RunConfig], seeds: Sequence[int], result: runner.BatchResult, phase: str,
             studies: Sequence[str | None], numbers: Sequence[int | None]) -> list[db.RunRecord]:
    return [
        db.RunRecord(
            study_name=name, trial_number=num, task=cfg.task.name, suite=cfg.task.suite, method=cfg.method,
            phase=phase, seed=seed, hyperparameters=cfg.hyperparameters(), total_timesteps=result.total_timesteps,
            final_return=agent.final_return, status=agent.status, wall_seconds=result.train_seconds,
            evaluations=tuple(zip(agent.eval_steps, agent.eval_returns)),
        )
        for cfg, seed, agent, name, num in zip(cfgs, seeds, result.agents, studies, numbers)
    ]


def _tuning_seeds(base_seed: int, study: str, number: int) -> list[int]:
    lo, hi = S.TUNING_SEED_RANGE
    entropy = [base_seed, number] + [ord(c) for c in study]
    return [int(s) for s in np.random.default_rng(entropy).integers(lo, hi + 1, S.SEEDS_PER_TRIAL)]


def complete_trials(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    return sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)


# --------------------------------------------------------------------------- study setup
def _check_attrs(study: optuna.Study, expected: dict) -> None:
    attrs = study.user_attrs
    expected = json.loads(json.dumps(expected))  # compare as stored (tuples become lists)
    for key, value in expected.items():
        if key in attrs and attrs[key] != value:
            raise UsageError(
                f"study {study.study_name!r} exists with {key}={attrs[key]!r}, not {value!r}; "
                f"use another --storage or the study's own {key}"
            )


def _open_study(storage: Storage, name: str, sampler: optuna.samplers.BaseSampler, attrs: dict) -> optuna.Study:
    study = optuna.create_study(study_name=name, storage=storage.optuna, sampler=sampler, direction="maximize",
                                load_if_exists=True)
    _check_attrs(study, attrs)
    for key, value in attrs.items():
        if key not in study.user_attrs:
            study.set_user_attr(key, value)
    return study


def load_study(storage: Storage, name: str) -> optuna.Study | None:
    try:
        return optuna.load_study(study_name=name, storage=storage.optuna)
    except KeyError:
        return None


def _heartbeat(trial: optuna.Trial) -> None:
    trial.set_user_attr("heartbeat", time.time())


def reclaim_stale(storage: Storage, study: optuna.Study, stale_seconds: float = STALE_SECONDS) -> int:
    """Mark RUNNING trials whose heartbeat is older than ``stale_seconds`` FAIL; delete their rows."""
    now, stale = time.time(), []
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        beat = t.user_attrs.get("heartbeat", t.datetime_start.timestamp() if t.datetime_start else 0.0)
        if now - beat > stale_seconds:
            stale.append(t)
    study_id = storage.optuna.get_study_id_from_name(study.study_name)
    for t in stale:
        trial_id = storage.optuna.get_trial_id_from_study_id_trial_number(study_id, t.number)
        storage.optuna.set_trial_user_attr(trial_id, "failure", "worker stopped (stale heartbeat)")
        storage.optuna.set_trial_state_values(trial_id, TrialState.FAIL)
    if stale:
        storage.results.delete_runs(study.study_name, [t.number for t in stale])
    return len(stale)


def _fail(storage: Storage, study: optuna.Study, trials: Iterable[optuna.Trial], reason: str) -> None:
    trials = list(trials)
    for t in trials:
        t.set_user_attr("failure", reason)
        study.tell(t, state=TrialState.FAIL)
    storage.results.delete_runs(study.study_name, [t.number for t in trials])


# --------------------------------------------------------------------------- baseline
def searched(fixed: dict) -> tuple[S.Dimension, ...]:
    """The search space less the dimensions fixed with ``--set`` (fixed values are not searched)."""
    return tuple(d for d in S.BASELINE_SPACE if d.name not in fixed)


def suggest_baseline(trial: optuna.Trial, fixed: dict) -> dict:
    """Sample the paper's search space (less ``fixed`` dimensions); returns hyperparameter values."""
    values = {}
    for d in searched(fixed):
        if d.scale == "pow2":
            values[d.name] = 2 ** trial.suggest_int(f"log2_{d.name}", int(d.low), int(d.high))
        elif d.scale == "int":
            values[d.name] = trial.suggest_int(d.name, int(d.low), int(d.high))
        else:
            values[d.name] = trial.suggest_float(d.name, d.low, d.high, log=d.scale == "log")
    return values


@dataclass(frozen=True)
class SweepOptions:
    preset: str
    seed: int = 0
    sets: tuple[tuple[str, object], ...] = ()  # fixed values; a fixed searched dimension is not searched
    stale_seconds: float = STALE_SECONDS


def _base_attrs(task: str, options: SweepOptions) -> dict:
    return {"task": task, "preset": options.preset, "sets": [list(s) for s in options.sets]}


def run_baseline(storage: Storage, task: str, trials: int, options: SweepOptions, progress: Progress = _noop) -> optuna.Study:
    """Run ``{task}/baseline`` until it has ``trials`` COMPLETE trials (never more)."""
    get_task(task)
    get_preset(options.preset)
    if trials <= 0:
        raise UsageError(f"--trials {trials} is not allowed; allowed: a positive integer")
    sampler = optuna.samplers.TPESampler(seed=options.seed, **TPE_ARGS)
    attrs = dict(_base_attrs(task, options), method="baseline", search_space=S.space_signature(searched(dict(options.sets))),
                 sampler={"name": "TPESampler", "seed": options.seed, **TPE_ARGS}, optuna_version=optuna.__version__,
                 seed=options.seed)
    study = _open_study(storage, study_name(task, "baseline"), sampler, attrs)
    study.set_user_attr("target", max(trials, study.user_attrs.get("target", 0)))
    reclaim_stale(storage, study, options.stale_seconds)
    while True:
        done = len(complete_trials(study))
        running = len(study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)))
        progress("trials", {"done": done, "target": trials})
        if done + running >= trials:
            break
        trial = study.ask()
        try:
            values = suggest_baseline(trial, dict(options.sets))
            cfg = resolve(task, "baseline", options.preset, {**dict(options.sets), **values})
            seeds = _tuning_seeds(options.seed, study.study_name, trial.number)
            trial.set_user_attr("hyperparameters", cfg.hyperparameters())
            _train_trials(storage, study, [trial], [cfg], seeds, progress)
        except BaseException:
            _fail(storage, study, [trial], "error or interrupt during training")
            raise
    return study


def _train_trials(storage: Storage, study: optuna.Study, trials: Sequence[optuna.Trial], cfgs: Sequence[RunConfig],
                  seeds_per_trial: Sequence[int] | None, progress: Progress) -> None:
    """Train SEEDS_PER_TRIAL agents for each trial in ONE program, store rows, tell values."""
    all_cfgs, all_seeds, names, numbers = [], [], [], []
    for trial, cfg in zip(trials, cfgs):
        seeds = list(seeds_per_trial) if seeds_per_trial is not None else _tuning_seeds(
            study.user_attrs.get("seed", 0), study.study_name, trial.number)
        trial.set_user_attr("seeds", seeds)
        _heartbeat(trial)
        all_cfgs += [cfg] * len(seeds)
        all_seeds += seeds
        names += [study.study_name] * len(seeds)
        numbers += [trial.number] * len(seeds)

    def on_segment(p: runner.SegmentProgress) -> None:
        for t in trials:
            _heartbeat(t)
        progress("segment", {"segment": p.segment, "segments": p.segments, "step": p.step, "returns": p.mean_returns})

    progress("batch", {"agents": len(all_seeds), "trials": len(trials), "segments": runner.static_of(cfgs[0]).evals})
    result = runner.train(all_cfgs, all_seeds, on_segment)
    storage.results.add_runs(_records(all_cfgs, all_seeds, result, "sweep", names, numbers))
    k = S.SEEDS_PER_TRIAL if seeds_per_trial is None else len(seeds_per_trial)
    for i, trial in enumerate(trials):
        agents = result.agents[i * k:(i + 1) * k]
        finals = [a.final_return for a in agents]
        if any(f is None for f in finals):
            trial.set_user_attr("failure", "diverged")
            study.tell(trial, state=TrialState.FAIL)
        else:
            study.tell(trial, statistics.fmean(finals))
    progress("told", {"trials": len(trials)})


# --------------------------------------------------------------------------- freeze
def frozen_base(storage: Storage, task: str, freeze_at: int) -> tuple[optuna.trial.FrozenTrial, optuna.Study]:
    """The best of the first ``freeze_at`` COMPLETE baseline trials (trial-number order)."""
    study = load_study(storage, study_name(task, "baseline"))
    if study is None:
        raise UsageError(f"no baseline study for task {task!r} in this storage; run `sweeper baseline --task {task}` first")
    if freeze_at <= 0:
        raise UsageError(f"--freeze-at {freeze_at} is not allowed; allowed: a positive integer")
    complete = complete_trials(study)
    if len(complete) < freeze_at:
        raise UsageError(
            f"--freeze-at {freeze_at}: study {study.study_name!r} has only {len(complete)} completed trials; "
            f"allowed: 1..{len(complete)} (or run more baseline trials)"
        )
    best = max(complete[:freeze_at], key=lambda t: t.value)
    return best, study


def base_overrides(trial: optuna.trial.FrozenTrial) -> dict:
    """The base values of a baseline trial (every non-outer, non-budget hyperparameter it used)."""
    hp = trial.user_attrs["hyperparameters"]
    names = {h.name for h in H.HPARAMS} - set(H.OUTER_NAMES)
    return {k: v for k, v in hp.items() if k in names}


# --------------------------------------------------------------------------- grids
def _ensure_enqueued(study: optuna.Study, points: list[dict]) -> None:
    live = {TrialState.COMPLETE, TrialState.WAITING, TrialState.RUNNING}
    covered = {t.user_attrs.get("grid_id") for t in study.get_trials(deepcopy=False) if t.state in live}
    for gid, point in enumerate(points):
        if gid not in covered:
            study.enqueue_trial(point, user_attrs={"grid_id": gid}, skip_if_exists=False)


def run_grid(storage: Storage, task: str, method: str, freeze_at: int, preset: str | None, chunk: int,
             options_seed: int = 0, stale_seconds: float = STALE_SECONDS, progress: Progress = _noop) -> optuna.Study:
    """Evaluate every point of the method's grid on the frozen base, ``chunk`` points per program."""
    get_task(task)
    if method not in S.GRIDS:
        raise UsageError(f"unknown grid method {method!r}; allowed: {', '.join(S.GRIDS)}")
    if chunk <= 0:
        raise UsageError(f"--chunk {chunk} is not allowed; allowed: a positive integer")
    best, base_study = frozen_base(storage, task, freeze_at)
    base_preset = base_study.user_attrs["preset"]
    if preset is not None and preset != base_preset:
        raise UsageError(f"--preset {preset!r}: the baseline study of {task!r} used preset {base_preset!r}; grids inherit it")
    grid = S.GRIDS[method]
    stride = get_preset(base_preset).grid_stride
    points = grid.points(stride)
    attrs = {"task": task, "method": method, "preset": base_preset, "freeze_at": freeze_at, "base_trial": best.number,
             "base": base_overrides(best), "grid": [list(a) for a in grid.axes], "grid_stride": stride,
             "sets": base_study.user_attrs.get("sets", []), "seed": options_seed}
    study = _open_study(storage, study_name(task, method), optuna.samplers.RandomSampler(seed=options_seed), attrs)
    study.set_user_attr("target", len(points))
    reclaim_stale(storage, study, stale_seconds)
    _ensure_enqueued(study, points)
    base = {**dict(tuple(s) for s in attrs["sets"]), **base_overrides(best)}
    while True:
        trials = study.get_trials(deepcopy=False)
        done = sum(t.state == TrialState.COMPLETE for t in trials)
        progress("trials", {"done": done, "target": len(points)})
        waiting = sum(t.state == TrialState.WAITING for t in trials)
        if waiting == 0:
            break
        popped: list[optuna.Trial] = []
        cfgs: list[RunConfig] = []
        n_chunks = -(-waiting // chunk)
        for _ in range(-(-waiting // n_chunks)):  # balanced chunks: fewer distinct program sizes
            trial = study.ask()
            gid = trial.user_attrs.get("grid_id")
            others = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))
                      if t.user_attrs.get("grid_id") == gid and t.number != trial.number]
            if gid is None or others:
                trial.set_user_attr("failure", "not a pending grid point (queue raced)")
                study.tell(trial, state=TrialState.FAIL)
                continue
            values = {name: trial.suggest_float(name, *grid.bounds(name)) for name, _ in grid.axes}
            try:
                cfg = resolve(task, method, base_preset, {**base, **values})
            except UsageError:
                _fail(storage, study, [trial] + popped, "invalid configuration")
                raise
            trial.set_user_attr("hyperparameters", cfg.hyperparameters())
            popped.append(trial)
            cfgs.append(cfg)
        if not popped:
            continue
        try:
            _train_trials(storage, study, popped, cfgs, None, progress)
        except BaseException:
            _fail(storage, study, popped, "error or interrupt during training")
            raise
    return study


# --------------------------------------------------------------------------- finals
def best_config(storage: Storage, task: str, method: str, baseline_trials: int) -> tuple[RunConfig, str]:
    """The configuration a method's finals use, and where it came from."""
    if method == "baseline":
        study = load_study(storage, study_name(task, "baseline"))
        if study is None:
            raise UsageError(f"no baseline study for task {task!r}; run `sweeper baseline --task {task}` first")
        complete = complete_trials(study)[:baseline_trials]
        if not complete:
            raise UsageError(f"study {study.study_name!r} has no completed trials")
        best = max(complete, key=lambda t: t.value)
        source = f"best of the first {len(complete)} completed baseline trials: trial {best.number}"
    else:
        study = load_study(storage, study_name(task, method))
        complete = complete_trials(study) if study is not None else []
        if not complete:
            raise UsageError(f"no completed {method} grid for task {task!r}; run `sweeper grid {method} --task {task}` first")
        target = study.user_attrs.get("target", len(complete))
        best = max(complete, key=lambda t: t.value)
        source = f"best of {len(complete)}/{target} grid points: trial {best.number}"
    hp = best.user_attrs["hyperparameters"]
    sets = {k: v for k, v in hp.items() if k in H.BY_NAME}
    cfg = resolve(task, method, hp["preset"], sets)
    return cfg, source


def run_final(storage: Storage, task: str, methods: Sequence[str], seeds: int, baseline_trials: int,
              preset: str | None = None, progress: Progress = _noop) -> dict[str, int]:
    """Train ``seeds`` fresh agents per method (seeds disjoint from tuning); returns rows added per method."""
    get_task(task)
    for m in methods:
        get_method(m)
    if seeds <= 0:
        raise UsageError(f"--seeds {seeds} is not allowed; allowed: a positive integer")
    base_study = load_study(storage, study_name(task, "baseline"))
    if base_study is None:
        raise UsageError(f"no baseline study for task {task!r}; run `sweeper baseline --task {task}` first")
    base_preset = base_study.user_attrs["preset"]
    if preset is not None and preset != base_preset:
        raise UsageError(f"--preset {preset!r}: the baseline study of {task!r} used preset {base_preset!r}; finals inherit it")
    plans: list[tuple[str, RunConfig, list[int]]] = []
    for m in methods:
        cfg, source = best_config(storage, task, m, baseline_trials)
        have = storage.results.count_runs(study_name=study_name(task, m), phase="final")
        todo = [S.FINAL_SEED_START + i for i in range(have, seeds)]
        progress("plan", {"method": m, "source": source, "have": have, "todo": len(todo)})
        if todo:
            plans.append((m, cfg, todo))
    added = {m: 0 for m in methods}
    groups: dict[tuple, list[tuple[str, RunConfig, list[int]]]] = {}
    for plan in plans:
        groups.setdefault(runner.static_key(plan[1]), []).append(plan)
    for group in groups.values():
        cfgs = [cfg for _, cfg, todo in group for _ in todo]
        all_seeds = [s for _, _, todo in group for s in todo]
        names = [study_name(task, m) for m, _, todo in group for _ in todo]

        def on_segment(p: runner.SegmentProgress) -> None:
            progress("segment", {"segment": p.segment, "segments": p.segments, "step": p.step, "returns": p.mean_returns})

        progress("batch", {"agents": len(all_seeds), "methods": [m for m, _, _ in group], "segments": runner.static_of(cfgs[0]).evals})
        result = runner.train(cfgs, all_seeds, on_segment)
        storage.results.add_runs(_records(cfgs, all_seeds, result, "final", names, [None] * len(cfgs)))
        for m, _, todo in group:
            added[m] += len(todo)
    return added


def methods_arg(method: str) -> list[str]:
    if method == "all":
        return ["baseline", *OUTER_METHODS]
    return [get_method(method)]
