"""The four methods as values of the outer hyperparameters (DESIGN.md, "One update rule").

Each method names the outer hyperparameters it may move away from their baseline values; a run
labelled with a method never uses outer values outside that set, so the method recorded in the
database always describes what ran.

Default outer values for ``sweeper train --method M`` (when not set with ``--set``) are the
paper's suite-level sensitivity peaks (section 5.2): outer-LR sigma 1.6 (Brax and Jumanji),
outer-Nesterov (sigma, mu) = (0.7, 0.5) (Brax and Jumanji), biased init alpha 0.1 (Brax,
MinAtar) with bias momentum 0.5 (the paper finds little sensitivity to it).
"""

from __future__ import annotations

from studies.hparams import BASELINE_OUTER

METHODS: tuple[str, ...] = ("baseline", "outer-lr", "outer-nesterov", "biased-init")
OUTER_METHODS: tuple[str, ...] = METHODS[1:]

FREE_OUTER: dict[str, tuple[str, ...]] = {
    "baseline": (),
    "outer-lr": ("outer_lr",),
    "outer-nesterov": ("outer_lr", "outer_momentum"),
    "biased-init": ("bias_lr", "bias_momentum"),
}

DEFAULT_OUTER: dict[str, dict[str, float]] = {
    "baseline": {},
    "outer-lr": {"outer_lr": 1.6},
    "outer-nesterov": {"outer_lr": 0.7, "outer_momentum": 0.5},
    "biased-init": {"bias_lr": 0.1, "bias_momentum": 0.5},
}


def check(method: str) -> str:
    if method not in METHODS:
        raise KeyError(f"unknown method {method!r}; allowed: {', '.join(METHODS)}")
    return method


def outer_values(method: str, overrides: dict[str, float] | None = None) -> dict[str, float]:
    """The four outer values of ``method``: baseline values, the method's defaults, then overrides.

    Raises ValueError when an override moves an outer value the method does not own.
    """
    check(method)
    values = dict(BASELINE_OUTER)
    values.update(DEFAULT_OUTER[method])
    for name, value in (overrides or {}).items():
        if name not in FREE_OUTER[method] and value != BASELINE_OUTER[name]:
            owners = [m for m in OUTER_METHODS if name in FREE_OUTER[m]]
            raise ValueError(
                f"{name}={value:g} does not belong to method {method!r} (baseline value {BASELINE_OUTER[name]:g}); "
                f"use --method {' or '.join(owners)}"
            )
        values[name] = value
    return values
