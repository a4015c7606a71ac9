"""The baseline search space (the paper's Table "Sweep ranges"), the grid type of the outer methods
(their grids are in ``studies.methods``) and the protocol's constants, as data."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

Scale = Literal["pow2", "int", "log", "uniform"]


@dataclass(frozen=True)
class Dimension:
    """One searched hyperparameter. For 'pow2', low/high are exponents: values 2^low..2^high."""

    name: str
    scale: Scale
    low: float
    high: float


BASELINE_SPACE: tuple[Dimension, ...] = (
    Dimension("num_envs", "pow2", 6, 10),
    Dimension("rollout_length", "pow2", 2, 8),
    Dimension("num_epochs", "int", 1, 16),
    Dimension("num_minibatches", "pow2", 0, 6),
    Dimension("actor_lr", "log", 1e-5, 1e-3),
    Dimension("critic_lr", "log", 1e-5, 1e-3),
    Dimension("gamma", "uniform", 0.9, 1.0),
    Dimension("gae_lambda", "uniform", 0.0, 1.0),
    Dimension("clip_eps", "uniform", 0.1, 0.5),
    Dimension("max_grad_norm", "uniform", 0.1, 5.0),
    Dimension("reward_scale", "log", 0.1, 100.0),
)


def space_signature(space: tuple[Dimension, ...] = BASELINE_SPACE) -> list[dict]:
    """A JSON-able description stored with each study, to refuse resuming with another space."""
    return [asdict(d) for d in space]


def decimals(start_tenths: int, stop_tenths: int) -> tuple[float, ...]:
    """start/10, ..., stop/10 inclusive, as the floats nearest the decimals (0.3, never 0.30000000000000004)."""
    return tuple(round(k / 10, 1) for k in range(start_tenths, stop_tenths + 1))


def one_two_five(mantissa: int, exponent: int, count: int) -> tuple[float, ...]:
    """``count`` values of the 1-2-5 ladder (three per decade, log-spaced) from mantissa x
    10^exponent (mantissa 1, 2 or 5), as the floats nearest the decimals:
    one_two_five(5, -5, 4) = (5e-05, 0.0001, 0.0002, 0.0005)."""
    steps = (1, 2, 5)
    if mantissa not in steps:
        raise ValueError(f"mantissa {mantissa} is not allowed; allowed: 1, 2, 5")
    i = steps.index(mantissa)
    return tuple(float(f"{steps[(i + k) % 3]}e{exponent + (i + k) // 3}") for k in range(count))


ZERO_AXES: tuple[str, ...] = ("outer_momentum", "bias_lr")
"""Axes that ``--with-zero`` starts at 0.0: the paper's table of optima has maze Nesterov mu = 0.0
and breakout biased-init alpha = 0.0, outside the text's grids. (sigma = 0 is no update at all, and
the bias momentum axis starts at 0.0 already.)"""


@dataclass(frozen=True)
class Grid:
    """The outer-PPO grid of one method: the product of ``axes`` (name -> values)."""

    method: str
    axes: tuple[tuple[str, tuple[float, ...]], ...]

    def values(self, name: str, with_zero: bool = False) -> tuple[float, ...]:
        """The values of axis ``name``; with ``with_zero``, 0.0 first on the ZERO_AXES."""
        values = dict(self.axes)[name]
        return (0.0, *values) if with_zero and name in ZERO_AXES and 0.0 not in values else values

    def points(self, stride: int = 1, with_zero: bool = False) -> list[dict[str, float]]:
        """Every grid point (first axis slowest); ``stride`` > 1 keeps every stride-th value per axis."""
        pts: list[dict[str, float]] = [{}]
        for name, _ in self.axes:
            pts = [
                dict(p, **{name: v}) for p in pts for v in self.values(name, with_zero)[::stride]
            ]
        return pts

    def bounds(self, name: str, with_zero: bool = False) -> tuple[float, float]:
        values = self.values(name, with_zero)
        return min(values), max(values)


TUNING_SEED_RANGE = (0, 10_000)  # inclusive, as the paper
FINAL_SEED_START = (
    1_000_000  # final seeds are FINAL_SEED_START + i: disjoint from every tuning seed
)
SEEDS_PER_TRIAL = 4
FINAL_SEEDS = 64
FREEZE_AT = 500
BASELINE_TRIALS = 600
