"""What a sweep command did, as frozen values: a study's counts and best trial, the finals per
method, a pipeline's stages. ``document()`` gives each as the JSON document ``--json`` prints
(and the Python API returns); ``warnings`` holds the diagnostics of the run where they were
collected (the API's), empty where they were printed (the command line's)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class StudySummary:
    """A baseline, coopt or grid study: ``complete`` / ``target`` trials (a grid's target: its
    points), ``failed``, ``pruned``, ``new`` (COMPLETE trials this command trained; None: not
    counted), and the best COMPLETE trial (None before one) with its Optuna parameters."""

    study: str
    complete: int
    target: int
    failed: int
    pruned: int
    new: int | None
    best_value: float | None
    best_trial: int | None
    best_params: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def document(self) -> dict:
        return {
            "study": self.study,
            "complete": self.complete,
            "target": self.target,
            "failed": self.failed,
            "pruned": self.pruned,
            "new": self.new,
            "best_value": self.best_value,
            "best_trial": self.best_trial,
            "best_params": dict(self.best_params),
        }


@dataclass(frozen=True)
class MethodFinals:
    """One method's finals: ``added`` (agents this command trained), ``stored`` (final agents in
    the storage), ``mean_final_return`` (over their finite final returns; None without one);
    ``study`` ({task}/{method}@paper) for the paper-row finals, else None."""

    added: int
    stored: int
    mean_final_return: float | None
    study: str | None = None

    def document(self) -> dict:
        doc: dict[str, Any] = {} if self.study is None else {"study": self.study}
        return {
            **doc,
            "added": self.added,
            "stored": self.stored,
            "mean_final_return": self.mean_final_return,
        }


@dataclass(frozen=True)
class FinalsSummary:
    """The tuned finals: ``seeds`` (the final seeds asked for), ``methods`` in the stages' order."""

    seeds: tuple[int, ...]
    methods: Mapping[str, MethodFinals]
    warnings: tuple[str, ...] = ()

    def document(self) -> dict:
        return {
            "seeds": list(self.seeds),
            "methods": {m: r.document() for m, r in self.methods.items()},
        }


@dataclass(frozen=True)
class PaperFinalsSummary:
    """``final --hparams paper``: the ``preset``, the final ``seeds``, and per task and method its
    finals (``MethodFinals`` with its study); for one task the document also has ``methods``."""

    preset: str
    seeds: tuple[int, ...]
    tasks: Mapping[str, Mapping[str, MethodFinals]]
    warnings: tuple[str, ...] = ()

    def document(self) -> dict:
        tasks = {t: {m: r.document() for m, r in ms.items()} for t, ms in self.tasks.items()}
        doc: dict[str, Any] = {
            "hparams": "paper",
            "preset": self.preset,
            "seeds": list(self.seeds),
            "tasks": tasks,
        }
        if len(tasks) == 1:
            doc["methods"] = next(iter(tasks.values()))
        return doc


@dataclass(frozen=True)
class PipelineSummary:
    """``pipeline``: ``task``, ``preset``, ``storage`` (its label), ``trials`` (the baseline
    target), ``freeze_at``, one ``StudySummary`` per tuning stage in order, then the finals.
    ``stopped``: why it ended before its targets, as a phrase after "stopped" (a run option's
    limit: the stages it did not reach left out, the finals as stored), None where it ran to the
    end."""

    task: str
    preset: str
    storage: str
    trials: int
    freeze_at: int
    studies: Mapping[str, StudySummary]
    finals: FinalsSummary
    warnings: tuple[str, ...] = ()
    stopped: str | None = None

    def document(self) -> dict:
        stages: dict[str, dict] = {name: s.document() for name, s in self.studies.items()}
        stages["finals"] = self.finals.document()
        doc = {
            "task": self.task,
            "preset": self.preset,
            "storage": self.storage,
            "trials": self.trials,
            "freeze_at": self.freeze_at,
            "stages": stages,
        }
        if self.stopped is not None:
            doc["stopped"] = self.stopped
        return doc


Summary = StudySummary | FinalsSummary | PaperFinalsSummary | PipelineSummary
