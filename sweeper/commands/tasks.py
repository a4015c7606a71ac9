"""``sweeper tasks``: the task registry as a table that fits 80 columns (on stdout), or JSON.

Builds no environment for a built-in task: shapes come from ``studies.tasks.SHAPES``, which a test
keeps equal to what the adapters build; a registered task's are read from its built env. Long notes go below the table, numbered, instead of into a wrapping column.
"""

from __future__ import annotations

from rich import box
from rich.console import JustifyMethod
from rich.table import Table

from studies import reference
from studies.methods import OUTER_METHODS
from studies.tasks import SHAPES, TASKS, EnvShape, TaskSpec
from sweeper.show import console as progress


def _shape(t: TaskSpec) -> EnvShape:
    """A built-in task's shape from ``SHAPES``; a registered task's from its env (JAX)."""
    if t.name in SHAPES:
        return SHAPES[t.name]
    from sweeper.execution import runner

    built = runner.describe_env(t.name)
    return EnvShape(tuple(built["obs_shape"]), built["action"], built["encoder"])


def _notes(t: TaskSpec) -> list[str]:
    notes = [t.note] if t.note else []
    encoder = _shape(t).encoder
    if encoder != "flatten":
        notes.append(f"observation encoded by {encoder}")
    for m in (m for m in OUTER_METHODS if m in reference.METHODS):  # the paper ran these
        note = reference.degenerate_note(t.name, m)
        if note:
            notes.append(f"paper {m} optimum is degenerate: {note}")
    return notes


def _action(text: str) -> str:
    return text.split(",")[0] + ")" if text.startswith("box(") else text


def task_rows() -> list[dict]:
    """Every task as a dict: ``task, suite, env_id, obs_shape, action, encoder, num_layers,
    hidden_size, time_limit, notes`` (what the table shows, unabbreviated)."""
    rows = []
    for t in TASKS.values():
        shape = _shape(t)
        rows.append(
            {
                "task": t.name,
                "suite": t.suite,
                "env_id": t.env_id,
                "obs_shape": list(shape.obs_shape),
                "action": shape.action,
                "encoder": shape.encoder,
                "num_layers": t.num_layers,
                "hidden_size": t.hidden_size,
                "time_limit": t.time_limit,
                "notes": _notes(t),
            }
        )
    return rows


def run_tasks(as_json: bool = False) -> None:
    """The table (with its legend and numbered notes) on stdout; with ``as_json`` one JSON list
    of ``task_rows`` instead."""
    if as_json:
        progress.document(task_rows())
        return
    table = Table(
        title="tasks",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        padding=(0, 1),
        collapse_padding=True,
        title_justify="left",
    )
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("task", "left"),
        ("env id", "left"),
        ("obs", "right"),
        ("action", "left"),
        ("net", "left"),
        ("limit", "right"),
        ("note", "left"),
    )
    for col, justify in columns:
        table.add_column(col, justify=justify, no_wrap=True)
    footnotes: list[str] = []
    suite = None
    for t in TASKS.values():
        if t.suite != suite:
            suite = t.suite
            table.add_row(f"[bold]{suite}[/bold]", end_section=False)
        shape = _shape(t)
        marks = []
        for note in _notes(t):
            footnotes.append(f"[{len(footnotes) + 1}] {t.name}: {note}")
            marks.append(str(len(footnotes)))
        table.add_row(
            t.name,
            t.env_id,
            "x".join(map(str, shape.obs_shape)),
            _action(shape.action),
            f"{t.num_layers}x{t.hidden_size}",
            str(t.time_limit),
            ",".join(marks),
        )
    progress.table(table)
    progress.out.print(
        "obs: the observation the network sees; box(D): D continuous actions in [-1, 1]; net: "
        "layers x width of the actor's and the critic's MLPs (ReLU unless --set activation); limit: the time limit in steps.",
        highlight=False,
    )
    for line in footnotes:
        progress.out.print(progress.shown(line, limit=400), highlight=False)
