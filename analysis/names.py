"""Names shared by the analysis modules: methods, suites, grid axes and their display labels."""

from __future__ import annotations

from collections.abc import Iterable

from studies.methods import METHODS
from studies.search_space import GRIDS

OUTER_METHODS: tuple[str, ...] = METHODS[1:]
BASELINE = "baseline"

# Suites that are aggregated with rliable; 'sanity' (cartpole) only appears in per-task views.
AGGREGATE_SUITES: tuple[str, ...] = ("brax", "jumanji", "minatar")
SUITE_ORDER: tuple[str, ...] = AGGREGATE_SUITES + ("sanity",)

SUITE_LABELS: dict[str, str] = {
    "brax": "Brax",
    "jumanji": "Jumanji",
    "minatar": "MinAtar",
    "sanity": "Sanity check (CartPole)",
}
METHOD_LABELS: dict[str, str] = {
    "baseline": "PPO (baseline)",
    "outer-lr": "Outer-LR",
    "outer-nesterov": "Outer-Nesterov",
    "biased-init": "Biased init.",
}

# The hyperparameters each outer method's grid varies, as (x axis, y axis) for the heatmaps.
GRID_AXES: dict[str, tuple[str, ...]] = {m: tuple(name for name, _ in g.axes) for m, g in GRIDS.items()}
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
