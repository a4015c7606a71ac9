"""The registry of methods: everything the platform knows of each, in one place.

Every other package reads it (the analysis' labels, colours and tables, the database's validation,
the CLI's choices, ``plan`` and the stages' grids); no method name is written out elsewhere. A new
method is an entry here plus its update rule (``agents/outer.py``), docs/DESIGN.md, "Adding a
method". Each method names the outer hyperparameters it may move from their baseline values
(``outer``) and those it holds at a value of its own (``fixed``: outer-Adam and outer-RMSProp fix
sigma = 0), so the method recorded with a run always describes what ran.

The paper's protocol (``sweeper pipeline``, ``final --method all``, ``plan``) runs the methods with
``protocol`` set; outer-Adam and outer-RMSProp are opt-in (``sweeper grid outer-adam --task T``).
Defaults for ``sweeper train --method M`` are the paper's suite-level sensitivity peaks (section
5.2); outer-Adam's and outer-RMSProp's, which the paper lacks, are lr 5e-3 with optax's b1, decay
0.9 and b2 0.99. Why these values and grids: docs/decisions/studies.md, "studies/methods.py".
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from studies.hparams import BASELINE_OUTER, OUTER_NAMES
from studies.search_space import Grid, decimals, one_two_five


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
    fixed: outer hyperparameters it holds at a value other than the baseline's, not its to move
      (outer-Adam's sigma = 0).
    protocol: whether the paper's protocol runs it (pipeline, ``final --method all``, plan).
    """

    name: str
    label: str
    colour: str
    outer: tuple[str, ...] = ()
    defaults: Mapping[str, float] = field(default_factory=dict)
    grid: Grid | None = None
    derived: tuple[Derived, ...] = ()
    fixed: Mapping[str, float] = field(default_factory=dict)
    protocol: bool = True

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
    Method(
        "outer-lr",
        "Outer-LR",
        "#0072B2",
        ("outer_lr",),
        {"outer_lr": 1.6},
        _grid("outer-lr", ("outer_lr", decimals(1, 40))),
    ),
    Method(
        "outer-nesterov",
        "Outer-Nesterov",
        "#D55E00",
        ("outer_lr", "outer_momentum", "outer_reset_every"),
        {"outer_lr": 0.7, "outer_momentum": 0.5},
        _grid("outer-nesterov", ("outer_lr", decimals(1, 10)), ("outer_momentum", decimals(1, 9))),
        # the paper's section 6: the effective learning rate sigma / (1 - mu)
        (
            Derived(
                "effective_lr", "σ/(1-μ)", lambda p: p["outer_lr"] / (1.0 - p["outer_momentum"])
            ),
        ),
    ),
    Method(
        "biased-init",
        "Biased init.",
        "#009E73",
        ("bias_lr", "bias_momentum"),
        {"bias_lr": 0.1, "bias_momentum": 0.5},
        _grid("biased-init", ("bias_lr", decimals(1, 10)), ("bias_momentum", decimals(0, 9))),
    ),
    # --- adaptive outer optimizers, opt-in: not in the paper's protocol. ---
    # Adam's step is about lr per coordinate whatever |g|, so its lr axis is log-spaced around
    # PPO's own per-coordinate step, about actor_lr x sqrt(epochs x minibatches) over the paper's
    # tuned bases: 5e-5..5e-2, a 1-2-5 ladder of 10 values. b1, the outer gradient's momentum,
    # takes the paper's mu axis 0.1..0.9 (90 points, as outer-Nesterov's); b2 is fixed at 0.99
    # (a normaliser window shorter than a run's annealing), movable with --set.
    # The derivation: docs/decisions/studies.md, "studies/methods.py".
    Method(
        "outer-adam",
        "Outer-Adam",
        "#E69F00",
        ("adam_lr", "adam_b1", "adam_b2", "outer_reset_every"),
        {"adam_lr": 5e-3, "adam_b1": 0.9, "adam_b2": 0.99},
        _grid("outer-adam", ("adam_lr", one_two_five(5, -5, 10)), ("adam_b1", decimals(1, 9))),
        fixed={"outer_lr": 0.0},
        protocol=False,
    ),
    # RMSProp (no momentum, no bias correction: nu starts at 0, so its first step is
    # lr / sqrt(1 - decay) per coordinate) is a step of about lr per coordinate too: the same lr
    # ladder. decay from 0 (sign(g) x lr, signSGD) through 0.5..0.9 to 0.95 and 0.99 (the usual
    # values): 7 values, 70 points.
    Method(
        "outer-rmsprop",
        "Outer-RMSProp",
        "#56B4E9",
        ("rmsprop_lr", "rmsprop_decay", "outer_reset_every"),
        {"rmsprop_lr": 5e-3, "rmsprop_decay": 0.9},
        _grid(
            "outer-rmsprop",
            ("rmsprop_lr", one_two_five(5, -5, 10)),
            ("rmsprop_decay", (0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99)),
        ),
        fixed={"outer_lr": 0.0},
        protocol=False,
    ),
)

BY_NAME: dict[str, Method] = {m.name: m for m in REGISTRY}
METHODS: tuple[str, ...] = tuple(m.name for m in REGISTRY)
BASELINE: str = next(m.name for m in REGISTRY if not m.is_outer)
OUTER_METHODS: tuple[str, ...] = tuple(m.name for m in REGISTRY if m.is_outer)
GRIDS: dict[str, Grid] = {m.name: m.grid for m in REGISTRY if m.grid is not None}
FREE_OUTER: dict[str, tuple[str, ...]] = {m.name: m.outer for m in REGISTRY}
DEFAULT_OUTER: dict[str, dict[str, float]] = {m.name: dict(m.defaults) for m in REGISTRY}
# The paper's protocol: what `sweeper pipeline`, `final --method all` and `plan` run.
PROTOCOL_METHODS: tuple[str, ...] = tuple(m.name for m in REGISTRY if m.protocol)
PROTOCOL_OUTER: tuple[str, ...] = tuple(m.name for m in REGISTRY if m.protocol and m.is_outer)
PROTOCOL_GRIDS: dict[str, Grid] = {
    m.name: m.grid for m in REGISTRY if m.protocol and m.grid is not None
}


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
    grid sizes, the opt-in ones (not in the protocol) marked: ``outer-lr (40 points) |
    outer-nesterov (90) | biased-init (100) | outer-adam (90, opt-in) | ...``."""
    if not outer_only:
        return " | ".join(m.name for m in REGISTRY)
    outer = [m for m in REGISTRY if m.is_outer]
    return " | ".join(
        f"{m.name} ({len(GRIDS[m.name].points())}{' points' if i == 0 else ''}"
        f"{'' if m.protocol else ', opt-in'})"
        for i, m in enumerate(outer)
    )


def outer_values(method: str, overrides: dict[str, float] | None = None) -> dict[str, float]:
    """Every outer value of ``method``: baseline values, the method's fixed values and defaults,
    then overrides.

    Raises ValueError when an override moves an outer value the method does not own, or sets
    sigma = 0 (no SGD step) for a method whose step is the SGD step (outer-LR, outer-Nesterov).
    """
    m = get(method)
    values = dict(BASELINE_OUTER)
    values.update(m.fixed)
    values.update(m.defaults)
    for name, value in (overrides or {}).items():
        own = m.fixed.get(name, BASELINE_OUTER[name])
        if name not in m.outer and value != own:
            owners = [o.name for o in REGISTRY if name in o.outer]
            kind = "its fixed" if name in m.fixed else "baseline"
            raise ValueError(
                f"{name}={value:g} does not belong to method {method!r} ({kind} value {own:g}); "
                f"use --method {' or '.join(owners)}"
            )
        values[name] = value
    if "outer_lr" in m.outer and values["outer_lr"] == 0:
        raise ValueError(
            f"outer_lr=0 is no outer step at all for method {method!r} (its step is sigma times "
            "the outer gradient); allowed: outer_lr in (0, 100]"
        )
    return values


def register(method: Method) -> None:
    """Add ``method`` to the registry (an experiment's own method, or a test's).

    Call it before anything else of the project is imported: the other packages read the registry
    when they are imported. Its outer hyperparameters must be the update rule's
    (``studies.hparams.OUTER_NAMES``); a method with another rule needs that rule in
    ``agents/outer.py`` first (docs/DESIGN.md, "Adding a method")."""
    global REGISTRY, METHODS, OUTER_METHODS, PROTOCOL_METHODS, PROTOCOL_OUTER
    if method.name in BY_NAME:
        raise ValueError(f"method {method.name!r} exists already; registered: {', '.join(METHODS)}")
    unknown = [n for n in (*method.outer, *method.axes, *method.fixed) if n not in OUTER_NAMES]
    if unknown:
        raise ValueError(
            f"{method.name}: {', '.join(unknown)} are no outer hyperparameters; allowed: "
            f"{', '.join(OUTER_NAMES)}"
        )
    both = set(method.fixed) & set(method.outer)
    if both:
        raise ValueError(
            f"{method.name}: {', '.join(sorted(both))} cannot be both fixed and its own to move"
        )
    REGISTRY = (*REGISTRY, method)
    BY_NAME[method.name] = method
    METHODS = tuple(m.name for m in REGISTRY)
    OUTER_METHODS = tuple(m.name for m in REGISTRY if m.is_outer)
    PROTOCOL_METHODS = tuple(m.name for m in REGISTRY if m.protocol)
    PROTOCOL_OUTER = tuple(m.name for m in REGISTRY if m.protocol and m.is_outer)
    if method.grid is not None:
        GRIDS[method.name] = method.grid
        if method.protocol:
            PROTOCOL_GRIDS[method.name] = method.grid
    FREE_OUTER[method.name] = method.outer
    DEFAULT_OUTER[method.name] = dict(method.defaults)
