"""Names shared by the analysis modules: methods, suites, grid axes and their display labels,
read from the registries (``studies.methods``, ``studies.tasks``)."""

from __future__ import annotations

from collections.abc import Iterable

from studies import methods as M
from studies import tasks as T

METHODS: tuple[str, ...] = M.METHODS
OUTER_METHODS: tuple[str, ...] = M.OUTER_METHODS
BASELINE = M.BASELINE

# Suites that are aggregated with rliable; the others (the sanity task) only appear in per-task views.
AGGREGATE_SUITES: tuple[str, ...] = T.SUITES
SUITE_ORDER: tuple[str, ...] = T.SUITE_ORDER

SUITE_LABELS: dict[str, str] = {s.name: s.label for s in T.SUITE_REGISTRY}
METHOD_LABELS: dict[str, str] = {m.name: m.label for m in M.REGISTRY}

# The hyperparameters each outer method's grid varies, as (x axis, y axis) for the heatmaps.
GRID_AXES: dict[str, tuple[str, ...]] = {m.name: m.axes for m in M.REGISTRY if m.is_outer}
PARAM_SYMBOLS: dict[str, str] = {
    "outer_lr": "σ",
    "outer_momentum": "μ",
    "bias_lr": "α",
    "bias_momentum": "μ",
}
PARAM_LABELS: dict[str, str] = {
    "outer_lr": "Outer learning rate σ",
    "outer_momentum": "Outer momentum μ",
    "bias_lr": "Bias learning rate α",
    "bias_momentum": "Bias momentum μ",
}


def suite_label(suite: str) -> str:
    return SUITE_LABELS.get(suite, str(suite))


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, str(method))


def ordered(values: Iterable[str], order: tuple[str, ...]) -> list[str]:
    """The distinct ``values``: those in ``order`` first (in that order), then the rest sorted."""
    distinct = {str(v) for v in values if v is not None and v == v}
    return [v for v in order if v in distinct] + sorted(distinct - set(order))


def ordered_methods(values: Iterable[str]) -> list[str]:
    return ordered(values, METHODS)


def ordered_suites(values: Iterable[str]) -> list[str]:
    return ordered(values, SUITE_ORDER)
