"""Names shared by the analysis modules: methods, suites, grid axes and their display labels,
read from the registries (``studies.methods``, ``studies.tasks``; the co-optimised variants of the
outer methods from ``studies.coopt``)."""

from __future__ import annotations

from collections.abc import Iterable

from studies import coopt as C
from studies import methods as M
from studies import tasks as T

METHODS: tuple[str, ...] = (
    M.PROTOCOL_METHODS
)  # the protocol's methods: those of the suite aggregates
# The protocol's outer methods: always in the report's sensitivity plots, tables and probability
# of improvement (a missing one is named). The opt-in ones (outer-adam, outer-rmsprop, or one
# registered by an experiment: studies.methods) join those sections, and the suite aggregates,
# where the storage has their runs (``outer_with_data``).
OUTER_METHODS: tuple[str, ...] = M.PROTOCOL_OUTER
ALL_OUTER: tuple[str, ...] = (
    M.OUTER_METHODS
)  # every registered outer method, the protocol's first as registered
BASELINE = M.BASELINE
COOPT_METHODS: tuple[str, ...] = C.names()  # co-optimised variants: beside their method per task
METHOD_ORDER: tuple[str, ...] = C.order()  # every method, each variant right after its outer method

# Suites that are aggregated with rliable; the others (the sanity task) only appear in per-task views.
AGGREGATE_SUITES: tuple[str, ...] = T.SUITES
SUITE_ORDER: tuple[str, ...] = T.SUITE_ORDER

SUITE_LABELS: dict[str, str] = {s.name: s.label for s in T.SUITE_REGISTRY}
METHOD_LABELS: dict[str, str] = {m.name: m.label for m in (*M.REGISTRY, *C.variants())}

# The hyperparameters each outer method's grid varies, as (x axis, y axis) for the heatmaps.
GRID_AXES: dict[str, tuple[str, ...]] = {m.name: m.axes for m in M.REGISTRY if m.is_outer}
PARAM_SYMBOLS: dict[str, str] = {
    "outer_lr": "σ",
    "outer_momentum": "μ",
    "bias_lr": "α",
    "bias_momentum": "μ",
    "adam_lr": "η",
    "adam_b1": "β₁",
    "adam_b2": "β₂",
    "rmsprop_lr": "η",
    "rmsprop_decay": "ρ",
}
PARAM_LABELS: dict[str, str] = {
    "outer_lr": "Outer learning rate σ",
    "outer_momentum": "Outer momentum μ",
    "bias_lr": "Bias learning rate α",
    "bias_momentum": "Bias momentum μ",
    "adam_lr": "Outer Adam learning rate η",
    "adam_b1": "Outer Adam β₁",
    "adam_b2": "Outer Adam β₂",
    "rmsprop_lr": "Outer RMSProp learning rate η",
    "rmsprop_decay": "Outer RMSProp decay ρ",
}


def outer_with_data(present: Iterable[object]) -> tuple[str, ...]:
    """The outer methods the report compares: the protocol's, then every other registered outer
    method among ``present`` (the methods of the storage's runs), in the registry's order."""
    have = {str(m) for m in present}
    return OUTER_METHODS + tuple(m for m in ALL_OUTER if m not in OUTER_METHODS and m in have)


def suite_label(suite: str) -> str:
    """A suite's label; a registered task's suite (``studies.custom_tasks``) is known only where its
    module was loaded, else its name stands."""
    if suite in SUITE_LABELS:
        return SUITE_LABELS[suite]
    registered = T.SUITE_BY_NAME.get(suite)
    return registered.label if registered is not None else str(suite)


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, str(method))


def ordered(values: Iterable[str], order: tuple[str, ...]) -> list[str]:
    """The distinct ``values``: those in ``order`` first (in that order), then the rest sorted."""
    distinct = {str(v) for v in values if v is not None and v == v}
    return [v for v in order if v in distinct] + sorted(distinct - set(order))


def ordered_methods(values: Iterable[str]) -> list[str]:
    return ordered(values, METHOD_ORDER)


def ordered_suites(values: Iterable[str]) -> list[str]:
    return ordered(values, SUITE_ORDER)
