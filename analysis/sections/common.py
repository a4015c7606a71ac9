"""Helpers shared by the report's sections: counted nouns and the suites' figure titles."""

from __future__ import annotations

from analysis import normalise as norm
from analysis.context import ReportContext
from analysis.names import suite_label
from analysis.scores import SuiteScores
from studies import paper_finals as PF


def count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def suite_title(ctx: ReportContext, ss: SuiteScores, short: bool = False) -> str:
    """A suite's figure title: its tasks, the kind and number of final seeds, how they were normalised."""
    label = norm.normalisation_label(ctx.bounds, ss.tasks, ctx.fallback)
    n = len(ss.tasks)
    tasks = count(n, "task")
    seeds = f"{ss.num_runs} {PF.KIND_LABELS[ctx.kind]} final seeds"
    if short:
        return f"{suite_label(ss.suite)}: {tasks} × {seeds}\n{label}"
    head = f"{suite_label(ss.suite)}: {tasks} ({', '.join(ss.tasks)}) × {seeds}"
    return f"{head}{', ' if len(head) + len(label) <= 110 else chr(10)}{label}"  # a long one on two lines
