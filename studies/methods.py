"""The registry of methods: everything the platform knows of each, in one place.

Every other package reads it (the analysis' labels, colours and tables, the database's validation,
the CLI's choices, ``plan`` and the stages' grids); no method name is written out elsewhere. A new
method is an entry here plus its update rule (``agents/outer.py``), docs/DESIGN.md, "Adding a
method".

The four methods are values of the outer hyperparameters (docs/DESIGN.md, "One update rule"). Each
method names the outer hyperparameters it may move away from their baseline values; a run labelled
with a method never uses outer values outside that set, so the method recorded in the database
always describes what ran.

Default outer values for ``sweeper train --method M`` (when not set with ``--set``) are the
paper's suite-level sensitivity peaks (section 5.2): outer-LR sigma 1.6 (Brax and Jumanji),
outer-Nesterov (sigma, mu) = (0.7, 0.5) (Brax and Jumanji), biased init alpha 0.1 (Brax, MinAtar)
with bias momentum 0.5 (the paper finds little sensitivity to it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from studies.hparams import BASELINE_OUTER, OUTER_NAMES
from studies.search_space import Grid, decimals


@dataclass(frozen=True)
class Derived:
    """A value computed from a grid point, shown beside its axes in the optimum table."""

    name: str
    header: str  # the table's column header
    value: Callable[[Mapping[str, float]], float]
    digits: int = 2


@dataclass(frozen=True)
class Method:
    """One method.

    name: its name everywhere (CLI, database, studies ``{task}/{name}``); label: for figures and
      tables; colour: its plot colour (Okabe-Ito, colour-blind safe; the baseline neutral grey).
    outer: the outer hyperparameters it may move from their baseline values.
    defaults: its outer values for ``sweeper train --method`` without ``--set``.
    grid: the grid searched on the frozen base; None for the baseline (then it is no outer method).
    derived: values computed from its grid optimum for the tables (Nesterov's effective rate).
    """

    name: str
    label: str
    colour: str
    outer: tuple[str, ...] = ()
    defaults: Mapping[str, float] = field(default_factory=dict)
    grid: Grid | None = None
    derived: tuple[Derived, ...] = ()

    @property
    def is_outer(self) -> bool:
        return self.grid is not None

    @property
    def axes(self) -> tuple[str, ...]:
        """The hyperparameters its grid varies (x axis, then y), () for the baseline."""
        return tuple(name for name, _ in self.grid.axes) if self.grid is not None else ()



def _grid(name: str, *axes: tuple[str, tuple[float, ...]]) -> Grid:
    return Grid(name, tuple(axes))


REGISTRY: tuple[Method, ...] = (
    Method("baseline", "PPO (baseline)", "#4D4D4D"),
    Method("outer-lr", "Outer-LR", "#0072B2", ("outer_lr",), {"outer_lr": 1.6},
           _grid("outer-lr", ("outer_lr", decimals(1, 40)))),
    Method("outer-nesterov", "Outer-Nesterov", "#D55E00", ("outer_lr", "outer_momentum"),
           {"outer_lr": 0.7, "outer_momentum": 0.5},
           _grid("outer-nesterov", ("outer_lr", decimals(1, 10)), ("outer_momentum", decimals(1, 9))),
           # the paper's section 6: the effective learning rate sigma / (1 - mu)
           (Derived("effective_lr", "σ/(1-μ)", lambda p: p["outer_lr"] / (1.0 - p["outer_momentum"])),)),
    Method("biased-init", "Biased init.", "#009E73", ("bias_lr", "bias_momentum"),
           {"bias_lr": 0.1, "bias_momentum": 0.5},
           _grid("biased-init", ("bias_lr", decimals(1, 10)), ("bias_momentum", decimals(0, 9)))),
)

BY_NAME: dict[str, Method] = {m.name: m for m in REGISTRY}
METHODS: tuple[str, ...] = tuple(m.name for m in REGISTRY)
BASELINE: str = next(m.name for m in REGISTRY if not m.is_outer)
OUTER_METHODS: tuple[str, ...] = tuple(m.name for m in REGISTRY if m.is_outer)
GRIDS: dict[str, Grid] = {m.name: m.grid for m in REGISTRY if m.grid is not None}
FREE_OUTER: dict[str, tuple[str, ...]] = {m.name: m.outer for m in REGISTRY}
DEFAULT_OUTER: dict[str, dict[str, float]] = {m.name: dict(m.defaults) for m in REGISTRY}


def get(name: str) -> Method:
    """The method ``name``; KeyError names the allowed ones."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r}; allowed: {', '.join(METHODS)}") from None


def check(method: str) -> str:
    return get(method).name


def choices(outer_only: bool = False) -> str:
    """The methods as ``a | b | c`` for help texts; with ``outer_only``, the outer methods with their
    grid sizes: ``outer-lr (40 points) | outer-nesterov (90) | biased-init (100)``."""
    if not outer_only:
        return " | ".join(m.name for m in REGISTRY)
    outer = [m for m in REGISTRY if m.is_outer]
    return " | ".join(f"{m.name} ({len(m.grid.points())}{' points' if i == 0 else ''})" for i, m in enumerate(outer))


def outer_values(method: str, overrides: dict[str, float] | None = None) -> dict[str, float]:
    """The four outer values of ``method``: baseline values, the method's defaults, then overrides.

    Raises ValueError when an override moves an outer value the method does not own.
    """
    m = get(method)
    values = dict(BASELINE_OUTER)
    values.update(m.defaults)
    for name, value in (overrides or {}).items():
        if name not in m.outer and value != BASELINE_OUTER[name]:
            owners = [o.name for o in REGISTRY if name in o.outer]
            raise ValueError(
                f"{name}={value:g} does not belong to method {method!r} (baseline value {BASELINE_OUTER[name]:g}); "
                f"use --method {' or '.join(owners)}"
            )
        values[name] = value
    return values


def register(method: Method) -> None:
    """Add ``method`` to the registry (an experiment's own method, or a test's).

    Call it before anything else of the project is imported: the other packages read the registry
    when they are imported. Its outer hyperparameters must be the update rule's
    (``studies.hparams.OUTER_NAMES``); a method with another rule needs that rule in
    ``agents/outer.py`` first (docs/DESIGN.md, "Adding a method")."""
    global REGISTRY, METHODS, OUTER_METHODS
    if method.name in BY_NAME:
        raise ValueError(f"method {method.name!r} exists already; registered: {', '.join(METHODS)}")
    unknown = [n for n in (*method.outer, *method.axes) if n not in OUTER_NAMES]
    if unknown:
        raise ValueError(f"{method.name}: {', '.join(unknown)} are no outer hyperparameters; allowed: "
                         f"{', '.join(OUTER_NAMES)}")
    REGISTRY = (*REGISTRY, method)
    BY_NAME[method.name] = method
    METHODS = tuple(m.name for m in REGISTRY)
    OUTER_METHODS = tuple(m.name for m in REGISTRY if m.is_outer)
    if method.grid is not None:
        GRIDS[method.name] = method.grid
    FREE_OUTER[method.name] = method.outer
    DEFAULT_OUTER[method.name] = dict(method.defaults)
