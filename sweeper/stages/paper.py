"""Finals at the paper's published rows (``sweeper final --hparams paper``): each method trained at
the paper's base row plus its published optimum, with no tuning in the storage.

The configuration of (task, method) is what ``sweeper train --task T --method M --hparams paper``
resolves (``sweeper.config.resolve(..., source="paper")``) at the chosen preset. The agents are
phase 'final' rows of their own study, ``{task}/{method}@paper`` (``studies.paper_finals``), made
here with the attributes every study of this platform records, so that they never mix with a
storage's tuned finals of ``{task}/{method}``. Everything else is the tuned finals' machinery
(``FinalStage``): seeds 1,000,000 + i leased one by one, the configuration decided by the first
claim and checked at every claim, resumption, any number of workers. One stage takes every task
asked for (a suite, or all 14), so the workers of one or many commands share all of it.
"""

from __future__ import annotations

from collections.abc import Sequence

import optuna

from studies import paper_finals, reference
from sweeper.config import get_preset, resolve
from sweeper.errors import UsageError
from sweeper.execution import runner
from sweeper.execution.jobs import CapacityOf, Job, Progress, noop, store
from sweeper.stages.finals import FinalStage, Plan
from sweeper.state import studies
from sweeper.state.leases import Worker
from sweeper.state.storage import Storage

SOURCE = "the paper's published row (studies/reference.py: its trial-500 base row and the method's optimum)"


def paper_targets(task: str, method: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The tasks and methods of ``final --task task --method method --hparams paper``; UsageError
    (one line, naming the allowed) for what the paper has no row for."""
    try:
        return paper_finals.tasks_of(task), paper_finals.methods_of(method)
    except ValueError as e:
        raise UsageError(str(e)) from None


def paper_config(task: str, method: str, preset: str):
    """The ``RunConfig`` of ``method``'s paper-row finals on ``task`` at ``preset``: the values of
    ``sweeper train --task task --method method --hparams paper --preset preset``."""
    return resolve(task, method, preset, (), None, "paper")


def study_attrs(task: str, method: str, preset: str) -> dict:
    """What a paper-row finals study records (``sweeper.state.studies.open_study`` checks them on
    every later command: another preset is refused)."""
    return {
        "task": task,
        "method": method,
        "preset": preset,
        "hparams": "paper",
        "kind": paper_finals.PAPER,
        "reference": "studies/reference.py (PAPER_BASE, PAPER_OUTER)",
    }


class PaperFinalStage(FinalStage):
    """Paper-row final agents of ``methods`` on each of ``tasks`` (a Stage of ``sweeper.execution.jobs``)."""

    def __init__(
        self,
        storage: Storage,
        worker: Worker,
        tasks: Sequence[str],
        methods: Sequence[str],
        seeds: int,
        preset: str = "paper",
        chunk: int | None = None,
        progress: Progress = noop,
        capacity: CapacityOf | None = None,
    ) -> None:
        for task in tasks:
            if task not in paper_finals.TASKS:
                paper_targets(task, "all")  # refuses a task without a row
                raise UsageError(
                    f"{task!r} names several tasks; allowed here: one of {', '.join(paper_finals.TASKS)}"
                )
        for method in methods:
            paper_targets(paper_finals.TASKS[0], method)
        get_preset(preset)
        self._setup(storage, worker, seeds, chunk, progress, capacity)
        self.tasks, self.preset = tuple(tasks), preset
        self.added: dict[str, int] = {}
        self._methods: dict[str, tuple[str, str]] = {}  # study -> (task, method)
        for task in tasks:
            for method in methods:
                name = paper_finals.study_name(task, method)
                study = studies.open_study(
                    storage,
                    name,
                    optuna.samplers.RandomSampler(seed=0),
                    study_attrs(task, method, preset),
                )
                note = reference.degenerate_note(task, method)
                if note is not None:
                    progress("note", {"text": f"{task} {method}: {note}"})
                self._methods[name] = (task, method)
                self.added[name] = 0
                self._start(
                    study,
                    Plan(method, name, paper_config(task, method, preset), self.wanted, SOURCE),
                    name,
                )

    def _conflict(self, plan: Plan, decided: str) -> UsageError:
        return UsageError(
            f"{plan.study}: its final agents were trained with another configuration than the paper's row resolves "
            f"to now at preset {self.preset} (the trainer's defaults or studies/reference.py changed since); a top-up "
            "would mix the two: use another --storage"
        )

    def added_by_task(self) -> dict[str, dict[str, int]]:
        """Agents this stage trained: task -> method -> count."""
        out: dict[str, dict[str, int]] = {}
        for name, n in self.added.items():
            task, method = self._methods[name]
            out.setdefault(task, {})[method] = n
        return out

    def finish(self, job: Job, result: runner.BatchResult) -> None:
        if store(self.storage, self.worker, job, result):
            for unit in job.units:
                self.added[unit.key[0]] += 1
