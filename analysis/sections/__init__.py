"""The report's sections, one module each, every one a ``build(ctx, w)`` that reads the
``ReportContext`` and writes its figures and tables through the ``Writer``.

``SECTIONS`` is their order in the report; ``name`` is what an unexpected error is listed as.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from analysis.context import ReportContext
from analysis.sections import (
    aggregate,
    baseline,
    bounds,
    card,
    coopt,
    efficiency,
    final_curves,
    hyperparameters,
    profiles,
    sensitivity,
    task_finals,
)
from analysis.writer import Writer

Build = Callable[[ReportContext, Writer], None]


@dataclass(frozen=True)
class SectionStep:
    """One section of the report: its name in error messages and its builder."""

    name: str
    build: Build


SECTIONS: tuple[SectionStep, ...] = (
    SectionStep("aggregate metrics", aggregate.build),
    SectionStep("per-task finals", task_finals.build),
    SectionStep("reproducibility card", card.build),
    SectionStep("normalisation bounds", bounds.build),
    SectionStep("performance profiles", profiles.build),
    SectionStep("sample-efficiency curves", efficiency.build),
    SectionStep("sensitivity plots", sensitivity.build),
    SectionStep("hyperparameter tables", hyperparameters.build),
    SectionStep("baseline sweep plots", baseline.build),
    SectionStep("per-task final curves", final_curves.build),
    SectionStep("co-optimisation", coopt.build),
)
