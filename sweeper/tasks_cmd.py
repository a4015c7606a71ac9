"""``sweeper tasks``: the task registry as a table."""

from __future__ import annotations

from rich.table import Table

from studies import reference
from studies.methods import OUTER_METHODS
from studies.tasks import TASKS
from sweeper import progress, runner


def run_tasks() -> None:
    table = Table(title="tasks")
    for col in ("task", "suite", "env id", "observation", "action", "encoder", "network", "time limit", "notes"):
        table.add_column(col)
    for t in TASKS.values():
        info = runner.describe_env(t.name)
        notes = [t.note] if t.note else []
        for m in OUTER_METHODS:
            note = reference.degenerate_note(t.name, m)
            if note:
                notes.append(f"paper {m} optimum is degenerate: {note}")
        table.add_row(
            t.name, t.suite, info["env_id"], "x".join(map(str, info["obs_shape"])), info["action"], info["encoder"],
            f"MLP {t.num_layers}x{t.hidden_size} SiLU", str(info["time_limit"]), "; ".join(notes),
        )
    progress.console.print(table)
