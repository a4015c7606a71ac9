"""Co-optimisation of the base and outer hyperparameters (the paper's "most immediate direction
for future work"): data only, derived from the registry of methods.

A co-optimisation study ``{task}/coopt-{method}`` searches the baseline's 11 dimensions
(``search_space.BASELINE_SPACE``) and the outer method's grid axes together, each axis as the
continuous interval its grid spans (``Grid.bounds``): log-scaled where the grid's values are
log-spaced, uniform otherwise (``axis_scale``). Its agents, and its finals, carry the method name
``coopt-{method}``: a variant of the outer method derived here (same outer hyperparameters and
update rule, its own label and colour), never an entry of ``methods.REGISTRY`` (whose
``METHODS`` are the methods with a grid of their own or the baseline, and whose
``PROTOCOL_METHODS`` the pipeline's), while every run of a co-optimisation still names its
method. Everything is computed from the registry when asked, so a method added with
``methods.register`` has its variant too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from studies import methods as M
from studies.search_space import BASELINE_SPACE, Dimension, Scale

PREFIX = "coopt-"
TINT = 0.45  # a variant's colour: its method's, this fraction of the way to white
LOG_RATIO_SPREAD = 1.5  # log-spaced: neighbours' ratios within this factor of each other (a 1-2-5 ladder: 1.25) ...
LINEAR_DIFF_SPREAD = 1.5  # ... and their differences not (arithmetic grids are uniform)


def name(method: str) -> str:
    """The co-optimised variant of outer method ``method``: ``coopt-{method}`` (also its study's suffix)."""
    return f"{PREFIX}{method}"


def base_of(method: str) -> str | None:
    """The outer method whose co-optimised variant ``method`` is; None for any other name."""
    if not isinstance(method, str) or not method.startswith(PREFIX):
        return None
    rest = method[len(PREFIX) :]
    return rest if rest in M.OUTER_METHODS else None


def names() -> tuple[str, ...]:
    """Every outer method's co-optimised variant, in registry order."""
    return tuple(name(m) for m in M.OUTER_METHODS)


def pipeline_extras() -> tuple[str, ...]:
    """What ``sweeper pipeline --with`` may run beside the protocol: the opt-in outer methods (a
    grid of their own outside the protocol's), then every co-optimised variant."""
    return (*(m for m in M.GRIDS if m not in M.PROTOCOL_GRIDS), *names())


def split_extras(extras: Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``extras`` (of ``pipeline_extras``) as (the grid methods, the co-optimised variants), each
    in the order given."""
    return (
        tuple(m for m in extras if base_of(m) is None),
        tuple(m for m in extras if base_of(m) is not None),
    )


def run_methods() -> tuple[str, ...]:
    """Every method a run may carry: the registry's, then the co-optimised variants."""
    return (*M.METHODS, *names())


def order() -> tuple[str, ...]:
    """Every method a run may carry, each variant right after its outer method (for tables and legends)."""
    out: list[str] = []
    for m in M.METHODS:
        out.append(m)
        if m in M.OUTER_METHODS:
            out.append(name(m))
    return tuple(out)


def tint(colour: str, amount: float = TINT) -> str:
    """``colour`` (``#RRGGBB``) moved ``amount`` of the way to white."""
    rgb = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    return "#" + "".join(f"{round(c + (255 - c) * amount):02X}" for c in rgb)


def variant(method: str) -> M.Method:
    """The co-optimised variant of outer method ``method`` as a ``Method``: the method's entry (its
    outer hyperparameters, defaults and fixed values: its update rule) with its own name, label and
    colour, and no grid (it is tuned by TPE, not gridded)."""
    m = M.get(check_outer(method))
    return replace(
        m,
        name=name(m.name),
        label=f"{m.label} (co-opt.)",
        colour=tint(m.colour),
        grid=None,
        derived=(),
    )


def variants() -> tuple[M.Method, ...]:
    return tuple(variant(m) for m in M.OUTER_METHODS)


def get(method: str) -> M.Method:
    """A method of the registry or a co-optimised variant; KeyError names every allowed one."""
    if method in M.BY_NAME:
        return M.BY_NAME[method]
    base = base_of(method)
    if base is None:
        raise KeyError(f"unknown method {method!r}; allowed: {', '.join(run_methods())}")
    return variant(base)


def rule_of(method: str) -> str:
    """The registry method whose outer hyperparameters ``method`` uses (a variant's outer method)."""
    return base_of(method) or method


def check_outer(method: str) -> str:
    """``method`` if it is an outer method of the registry (one that can be co-optimised); else a
    ValueError naming the allowed ones."""
    if method in M.OUTER_METHODS:
        return method
    allowed = ", ".join(M.OUTER_METHODS)
    if method == M.BASELINE:
        raise ValueError(
            f"{method!r} has no outer hyperparameters to co-optimise (its own TPE study is "
            f"`sweeper baseline`); allowed: {allowed}"
        )
    if base_of(method) is not None:
        raise ValueError(f"{method!r} is a co-optimised variant already; allowed: {allowed}")
    raise ValueError(f"unknown outer method {method!r}; allowed: {allowed}")


def axis_scale(values: Sequence[float]) -> Scale:
    """'log' where a grid axis' values are log-spaced (positive, at least 3, the ratios of
    neighbours about equal while their differences are not), else 'uniform' (the paper's grids
    are arithmetic: 0.1, 0.2, ...)."""
    v = sorted({float(x) for x in values})
    if len(v) < 3 or v[0] <= 0 or not all(math.isfinite(x) for x in v):
        return "uniform"
    ratios = [b / a for a, b in zip(v, v[1:])]
    diffs = [b - a for a, b in zip(v, v[1:])]
    if (
        max(ratios) / min(ratios) <= LOG_RATIO_SPREAD
        and max(diffs) / min(diffs) > LINEAR_DIFF_SPREAD
    ):
        return "log"
    return "uniform"


def outer_dimensions(method: str) -> tuple[Dimension, ...]:
    """The method's grid axes as searched intervals: [min, max] of each axis' values (``Grid.bounds``)."""
    grid = M.GRIDS[check_outer(method)]
    return tuple(
        Dimension(axis, axis_scale(grid.values(axis)), *grid.bounds(axis)) for axis, _ in grid.axes
    )


def space(method: str) -> tuple[Dimension, ...]:
    """What ``{task}/coopt-{method}`` searches: the baseline's space, then the method's axes."""
    return (*BASELINE_SPACE, *outer_dimensions(method))
