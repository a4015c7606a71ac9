"""``sweeper train``: train N agents of one configuration in one vmapped program.

``plan_train`` and ``train_agents`` do the work without printing (``sweeper.api.train`` calls them
too); ``run_train`` is the command: they, a progress bar and the printed summary."""

from __future__ import annotations

import contextlib
import json
import math
import os
import statistics
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rich.table import Table

import db
from agents.static import StaticConfig
from studies import methods, reference
from studies.coopt import base_of as coopt_base
from sweeper import limits, trackers
from sweeper.commands import console as progress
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


@contextlib.contextmanager
def training_bar(
    plan: TrainPlan, enabled: bool = True
) -> Iterator[Callable[[runner.SegmentProgress], None]]:
    """A progress bar on stderr over ``plan``'s evaluations (``console.bars``; nothing when not
    ``enabled``), as the ``on_segment`` callback of :func:`train_agents`."""
    with progress.bars(enabled) as bars:
        bar = bars.add_task("compiling", total=plan.static.evals, info="")

        def on_segment(p: runner.SegmentProgress) -> None:
            finite = [r for r in p.mean_returns if r is not None]
            info = (
                f"step {p.step:,}  mean eval return {statistics.fmean(finite):.2f}"
                if finite
                else f"step {p.step:,}"
            )
            bars.update(bar, completed=p.segment, description="training", info=info)

        yield on_segment


def run_train(
    task: str,
    method: str,
    preset: str,
    timesteps: int | None,
    seeds: int,
    seed: int,
    sets: Sequence[str],
    hparams: str,
    json_path: str | None,
    quiet: bool = False,
    storage: str | None = None,
    record: bool = True,
    checkpoint: str | None = None,
    as_json: bool = False,
) -> dict:
    """The command: progress on stderr, the results table on stdout (with ``as_json`` instead the
    ``summary_dict`` as one JSON document); ``json_path`` (``--out``) gets the same JSON file."""
    for path, what in ((json_path, "--out"), (checkpoint, "--checkpoint")):
        if path is None:
            continue
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
            raise UsageError(
                f"{what} {path!r}: directory {parent!r} does not exist or is not writable"
            )
    plan = plan_train(task, method, preset, timesteps, seeds, seed, sets, hparams, storage, record)
    cfg, static = plan.cfg, plan.static
    if plan.note:
        progress.console.print(f"[yellow]warning:[/yellow] {plan.note}")
    progress.console.print(
        f"training {seeds} agent(s) on [bold]{cfg.task.name}[/bold] ({cfg.method}, preset {cfg.preset.name}): "
        f"{static.used_timesteps:,} steps each, {static.evals} evaluations"
    )
    with progress.data_to_stderr(as_json), training_bar(plan, not quiet) as on_segment:
        trained = train_agents(plan, on_segment, checkpoint)
    out = trained.summary
    if trained.recorded_in is not None:
        progress.console.print(
            f"recorded {seeds} agent(s) with phase 'adhoc' in {trained.recorded_in}"
        )
    if json_path is not None:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)
    if as_json:
        progress.document(out)
    else:
        print_summary(out)
    return out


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
    }


def print_summary(out: dict) -> None:
    """The results table and the throughput line, on stdout (three narrow columns: 80 fit)."""
    title = f"{out['task']} / {out['method']}: final absolute returns"
    table = Table(title=title, min_width=min(len(title), 80))  # the title on one line
    table.add_column("seed", justify="right")
    table.add_column("final return", justify="right")
    table.add_column("status")
    for s, r, st in zip(out["seeds"], out["final_returns"], out["status"]):
        table.add_row(str(s), "-" if r is None else f"{r:.2f}", st)
    finite = [r for r in out["final_returns"] if r is not None and math.isfinite(r)]
    mean = f"{statistics.fmean(finite):.2f}" if finite else "-"
    table.add_row("mean", mean, f"{len(finite)}/{len(out['seeds'])} ok", end_section=True)
    progress.table(table)
    progress.data(
        f"{out['total_timesteps']:,} steps per agent; {out['steps_per_second']:,.0f} env steps/s (all agents, "
        f"compilation excluded); compiled in {out['compile_seconds']:.1f} s"
    )
