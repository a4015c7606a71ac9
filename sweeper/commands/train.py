"""``sweeper train``: train N agents of one configuration in one vmapped program."""

from __future__ import annotations

import json
import math
import os
import statistics
from typing import Sequence

from rich.table import Table

import db
from studies import reference
from sweeper.state.storage import open_storage
from sweeper.commands import console as progress
from sweeper.execution import runner
from sweeper.config import RunConfig, resolve
from sweeper.errors import UsageError


def derive_seeds(seed: int, n: int) -> list[int]:
    """Agent seeds for ``--seed S --seeds N``: S, S+1, ..., S+N-1."""
    return [seed + i for i in range(n)]


def run_train(
    task: str, method: str, preset: str, timesteps: int | None, seeds: int, seed: int,
    sets: Sequence[str], hparams: str, json_path: str | None, quiet: bool = False,
    storage: str | None = None, record: bool = True, checkpoint: str | None = None,
) -> dict:
    if seeds <= 0:
        raise UsageError(f"--seeds {seeds} is not allowed; allowed: a positive integer")
    if seed < 0:
        raise UsageError(f"--seed {seed} is not allowed; allowed: a non-negative integer")
    for path, what in ((json_path, "--json"), (checkpoint, "--checkpoint")):
        if path is None:
            continue
        parent = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
            raise UsageError(f"{what} {path!r}: directory {parent!r} does not exist or is not writable")
    cfg = resolve(task, method, preset, sets, timesteps, hparams)
    store = open_storage(storage) if record else None  # validated before training: a bad URL costs nothing
    note = reference.degenerate_note(cfg.task.name, cfg.method) if hparams == "paper" else None
    if note:
        progress.console.print(f"[yellow]warning:[/yellow] {note}")
    agent_seeds = derive_seeds(seed, seeds)
    static = runner.static_of(cfg)
    progress.console.print(
        f"training {seeds} agent(s) on [bold]{cfg.task.name}[/bold] ({cfg.method}, preset {cfg.preset.name}): "
        f"{static.used_timesteps:,} steps each, {static.evals} evaluations"
    )
    with progress.bars(not quiet) as bars:
        bar = bars.add_task("compiling", total=static.evals, info="")

        def on_segment(p: runner.SegmentProgress) -> None:
            finite = [r for r in p.mean_returns if r is not None]
            info = f"step {p.step:,}  mean eval return {statistics.fmean(finite):.2f}" if finite else f"step {p.step:,}"
            bars.update(bar, completed=p.segment, description="training", info=info)

        result = runner.train([cfg] * seeds, agent_seeds, on_segment, checkpoint)
    out = summary_dict(cfg, agent_seeds, result)
    print_summary(out)
    if store is not None:
        with store:
            store.results.add_runs(adhoc_records(cfg, agent_seeds, result))
            progress.console.print(f"recorded {seeds} agent(s) with phase 'adhoc' in {store.results.label}")
    if json_path is not None:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)
    return out


def adhoc_records(cfg: RunConfig, seeds: list[int], result: runner.BatchResult) -> list[db.RunRecord]:
    return [
        db.RunRecord(
            task=cfg.task.name, suite=cfg.task.suite, method=cfg.method, phase="adhoc", seed=seed,
            hyperparameters=cfg.hyperparameters(), total_timesteps=result.total_timesteps,
            final_return=a.final_return, status=a.status, wall_seconds=result.train_seconds,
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
    table = Table(title=f"{out['task']} / {out['method']}: final absolute returns")
    table.add_column("seed", justify="right")
    table.add_column("final return", justify="right")
    table.add_column("status")
    for s, r, st in zip(out["seeds"], out["final_returns"], out["status"]):
        table.add_row(str(s), "-" if r is None else f"{r:.2f}", st)
    finite = [r for r in out["final_returns"] if r is not None and math.isfinite(r)]
    mean = f"{statistics.fmean(finite):.2f}" if finite else "-"
    table.add_row("mean", mean, f"{len(finite)}/{len(out['seeds'])} ok", end_section=True)
    progress.console.print(table)
    progress.console.print(
        f"{out['total_timesteps']:,} steps per agent; {out['steps_per_second']:,.0f} env steps/s (all agents, "
        f"compilation excluded); compiled in {out['compile_seconds']:.1f} s"
    )
