"""Train N agents of one configuration in one vmapped program, without printing: ``plan_train``
checks a ``train`` before anything is trained, ``train_agents`` trains and records it. Both
``sweeper train`` and ``sweeper.api.train`` call them."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import db
from agents.static import StaticConfig
from studies import methods, reference
from studies.coopt import base_of as coopt_base
from sweeper import limits, trackers
from sweeper.config import RunConfig, check_sets, get_task, resolve
from sweeper.errors import UsageError
from sweeper.execution import runner
from sweeper.state.storage import open_storage


def derive_seeds(seed: int, n: int) -> list[int]:
    """Agent seeds for ``--seed S --seeds N``: S, S+1, ..., S+N-1."""
    return [seed + i for i in range(n)]


@dataclass(frozen=True)
class TrainPlan:
    """A validated ``train``: what :func:`train_agents` will train, nothing trained or printed yet.

    seeds: the agents' seeds (``derive_seeds``). static: the compiled program's shapes and budget
    (``static.evals`` evaluations of ``static.used_timesteps`` env steps each). note: the paper
    row's caveat for ``--hparams paper`` (``studies.reference.degenerate_note``), else None.
    storage: the resolved URL the agents are recorded in (phase 'adhoc'); None: not recorded.
    """

    cfg: RunConfig
    seeds: list[int]
    static: StaticConfig
    note: str | None
    storage: str | None


@dataclass(frozen=True)
class Trained:
    """What :func:`train_agents` did: the batch's results, the ``--json`` document
    (``summary_dict``) and the label of the storage the agents were recorded in (None: not recorded)."""

    plan: TrainPlan
    result: runner.BatchResult
    summary: dict
    recorded_in: str | None


def plan_train(
    task: str,
    method: str = "baseline",
    preset: str = "quick",
    timesteps: int | None = None,
    seeds: int = 1,
    seed: int = 0,
    sets: Sequence[str] | Mapping[str, Any] = (),
    hparams: str = "default",
    storage: str | None = None,
    record: bool = True,
) -> TrainPlan:
    """Validate a ``train`` (``UsageError``, one line, before anything is trained): ``sets`` is
    ``--set``'s ``name=value`` strings or a mapping name -> value (``config.check_sets``). A
    ``record``ed storage is opened here, so a bad URL costs no training. Prints nothing."""
    seeds = limits.seeds(seeds)
    seed = limits.seed(seed)
    rule = coopt_base(method)
    if rule is not None:  # it would train the outer method's defaults under another name
        raise UsageError(
            f"--method {method} is not allowed here: it names a co-optimisation study's best trial, "
            f"which `sweeper final --task {task} --method {method}` trains; allowed: "
            f"{' | '.join(methods.METHODS)} (e.g. --method {rule} with --set for a configuration of your own)"
        )
    if isinstance(sets, Mapping):
        sets = check_sets(sets, get_task(task))
    cfg = resolve(task, method, preset, sets, timesteps, hparams)
    trackers.directory()  # $SWEEPER_TENSORBOARD checked before training
    url = None
    if record:
        with open_storage(storage) as store:  # validated before training: a bad URL costs nothing
            url = store.url
    note = (
        reference.degenerate_note(cfg.task.name, cfg.method)
        if hparams == "paper" and cfg.method in reference.METHODS
        else None
    )
    return TrainPlan(cfg, derive_seeds(seed, seeds), runner.static_of(cfg), note, url)


def train_agents(
    plan: TrainPlan,
    on_segment: Callable[[runner.SegmentProgress], None] | None = None,
    checkpoint: str | None = None,
) -> Trained:
    """Train ``plan``'s agents in one program and record them where it says. Prints nothing (but
    the runner's own warnings on stderr); ``on_segment`` is called after each evaluation interval."""
    result = runner.train([plan.cfg] * len(plan.seeds), plan.seeds, on_segment, checkpoint)
    label = None
    records = adhoc_records(plan.cfg, plan.seeds, result)
    if plan.storage is not None:
        with open_storage(plan.storage) as store:
            store.results.add_runs(records)
            label = store.results.label
    trackers.track(records, trackers.adhoc_group(plan.cfg.task.name, plan.cfg.method))
    return Trained(plan, result, summary_dict(plan.cfg, plan.seeds, result), label)


def adhoc_records(
    cfg: RunConfig, seeds: list[int], result: runner.BatchResult
) -> list[db.RunRecord]:
    return [
        db.RunRecord(
            task=cfg.task.name,
            suite=cfg.task.suite,
            method=cfg.method,
            phase="adhoc",
            seed=seed,
            hyperparameters=cfg.hyperparameters(),
            total_timesteps=result.total_timesteps,
            final_return=a.final_return,
            status=a.status,
            wall_seconds=result.train_seconds,
            evaluations=tuple(zip(a.eval_steps, a.eval_returns)),
        )
        for seed, a in zip(seeds, result.agents)
    ]


def summary_dict(cfg: RunConfig, seeds: list[int], result: runner.BatchResult) -> dict:
    return {
        "task": cfg.task.name,
        "method": cfg.method,
        "hyperparameters": cfg.hyperparameters(),
        "seeds": seeds,
        "final_returns": [a.final_return for a in result.agents],
        "status": [a.status for a in result.agents],
        "eval_steps": list(result.agents[0].eval_steps),
        "eval_returns": [list(a.eval_returns) for a in result.agents],
        "total_timesteps": result.total_timesteps,
        "steps_per_second": result.steps_per_second,
        "compile_seconds": result.compile_seconds,
        # wall seconds of the program's run: training, the evaluations and the final one within it
        "program_seconds": result.train_seconds,
        "eval_seconds": result.eval_seconds - result.final_eval_seconds,
        "final_eval_seconds": result.final_eval_seconds,
    }
