"""``sweeper train``: train N agents of one configuration in one vmapped program.

The work is ``sweeper.stages.training`` (``sweeper.api.train`` calls it too); ``run_train`` is
the command: it, a progress bar and the printed summary."""

from __future__ import annotations

import json
import math
import os
import statistics
from collections.abc import Sequence

from rich.table import Table

from sweeper.errors import UsageError
from sweeper.show import console as progress
from sweeper.show.display import training_bar, training_log
from sweeper.stages.training import plan_train, train_agents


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
    log_format: str = "text",
) -> dict:
    """The command: progress on stderr (a bar on a terminal, else a line or, with ``log_format``
    'json', a JSON object per evaluation), the results table on stdout (with ``as_json`` instead
    the ``summary_dict`` as one JSON document); ``json_path`` (``--out``) gets the same JSON file."""
    view = progress.View(quiet, log_format)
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
    with progress.json_lines(log_format == "json"):
        if plan.note:
            progress.line(f"[yellow]warning:[/yellow] {plan.note}")
        progress.line(
            f"training {seeds} agent(s) on [bold]{cfg.task.name}[/bold] ({cfg.method}, preset "
            f"{cfg.preset.name}): {static.used_timesteps:,} steps each, {static.evals} evaluations"
        )
        shown = (
            training_bar(static.evals, view.bars)
            if not view.lines
            else training_log(cfg.task.name, cfg.method, log_format)
        )
        with progress.data_to_stderr(as_json), shown as on_segment:
            trained = train_agents(plan, on_segment, checkpoint)
        if trained.recorded_in is not None:
            progress.line(f"recorded {seeds} agent(s) with phase 'adhoc' in {trained.recorded_in}")
    out = trained.summary
    if json_path is not None:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)
    if as_json:
        progress.document(out)
    else:
        print_summary(out)
    return out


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
