"""Finals at the paper's published rows (``sweeper final --hparams paper``): their study names and
the tasks and methods the paper has rows for.

Declarative only (no I/O). Such finals train each method at the paper's base row plus the method's
published optimum (``studies.reference.paper_hparams``, as ``sweeper train --hparams paper``), with
no tuning in the storage. They live in studies of their own, ``{task}/{method}@paper``, so that they
never mix with the finals a storage tuned itself (``{task}/{method}``): the two kinds share seeds
(1,000,000 + i) and methods, and only the study name tells them apart (``kind_of``).
"""

from __future__ import annotations

from studies import reference
from studies import tasks as T

TUNED = "tuned"
PAPER = "paper"
KINDS: tuple[str, ...] = (TUNED, PAPER)
"""The kinds of finals: ``tuned`` (the storage's own baseline study and grids chose the
configuration) | ``paper`` (the paper's published rows, ``studies.reference``)."""
KIND_LABELS: dict[str, str] = {TUNED: "tuned", PAPER: "paper-row"}
SHOWN: tuple[str, ...] = ("auto", *KINDS)
"""``report --finals`` and ``export --format marl-eval --finals``: the kind of finals read (auto: the
tuned ones, or the paper-row ones where a storage holds only those; ``analysis.finals_kind``)."""

SUFFIX = "@" + PAPER
METHODS: tuple[str, ...] = (
    reference.METHODS
)  # the methods with a published row (the paper's protocol)
TASKS: tuple[str, ...] = reference.PAPER_TASKS
SUITES: tuple[str, ...] = tuple(s for s in T.SUITES if any(T.TASKS[t].suite == s for t in TASKS))
ALL = "paper"
"""``--task paper``: every task of the paper (14)."""


def study_name(task: str, method: str) -> str:
    """The study of ``method``'s paper-row finals on ``task``: ``{task}/{method}@paper``."""
    return f"{task}/{method}{SUFFIX}"


def parse(name: str) -> tuple[str, str] | None:
    """(task, method) of a paper-row finals study name; None for any other name."""
    if not isinstance(name, str) or not name.endswith(SUFFIX):
        return None
    task, slash, method = name[: -len(SUFFIX)].partition("/")
    if not slash or task not in TASKS or method not in METHODS:
        return None
    return task, method


def is_paper_study(name: object) -> bool:
    return isinstance(name, str) and parse(name) is not None


def kind_of(study: object) -> str:
    """The kind of finals stored under study name ``study`` (``TUNED`` for any other name, None too)."""
    return PAPER if is_paper_study(study) else TUNED


def _targets() -> str:
    return f"a paper task ({', '.join(TASKS)}), a suite ({', '.join(SUITES)}) or {ALL} (all {len(TASKS)})"


def tasks_of(target: str) -> tuple[str, ...]:
    """The tasks ``--task target`` names with ``--hparams paper``: one paper task, every paper task
    of a suite, or all of them (``paper``). ValueError (one line, naming the allowed) otherwise."""
    if target == ALL:
        return TASKS
    if target in SUITES:
        return tuple(t for t in TASKS if T.TASKS[t].suite == target)
    if target in TASKS:
        return (target,)
    if target in T.TASKS:
        why = (
            "a sanity task outside the paper"
            if T.TASKS[target].suite == "sanity"
            else "none published"
        )
        raise ValueError(
            f"--task {target} is not allowed with --hparams paper: the paper has no row for it ({why}); "
            f"allowed: {_targets()}"
        )
    raise ValueError(
        f"--task {target!r} is not allowed with --hparams paper; allowed: {_targets()}"
    )


def methods_of(method: str) -> tuple[str, ...]:
    """The methods ``--method method`` names with ``--hparams paper``: ``all`` (the four with a
    published row) or one of them. ValueError (one line, naming the allowed) otherwise."""
    if method == "all":
        return METHODS
    if method in METHODS:
        return (method,)
    raise ValueError(
        f"--method {method} is not allowed with --hparams paper: the paper publishes no row for it; "
        f"allowed: {' | '.join(METHODS)} | all"
    )


def is_target(name: str) -> bool:
    """A ``--task`` that names several tasks (a suite or ``paper``), only meaningful with ``--hparams paper``."""
    return name == ALL or name in SUITES
