"""Stratified-bootstrap confidence intervals, evaluated on blocks of replications at once.

rliable's ``library.get_interval_estimates`` resamples and calls the statistic once per
replication, in Python. This module draws the very indices rliable draws (one
``np.random.choice(num_runs, array.shape)`` per replication and score array, from NumPy's global
RNG, each entry within its task column) and takes the same percentiles, but evaluates a
*batched* statistic on a block of replications in one NumPy call; NumPy's legacy generator gives
the same stream drawn in one call or one by one (tests/analysis/test_bootstrap.py checks the
equality against rliable). The interval is arch's ``percentile`` method; the point estimate is
the statistic on the data as given.

Shapes: a statistic takes one array per score array, each with a leading replication axis,
(B x num_runs_i x num_tasks [x ...]), and returns (B x k).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

CONFIDENCE = 0.95
BLOCK_ELEMENTS = 1 << 22
"""Resampled elements per block of replications: 4 Mi float64 = 32 MiB (the statistics here
build a few arrays of that size at most)."""

Statistic = Callable[..., np.ndarray]
"""(B x n_i x ...) arrays, one per score array -> (B x k) values."""


@dataclass(frozen=True)
class Interval:
    """A statistic's point estimate and its confidence interval, each of shape (k,)."""

    point: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@contextmanager
def seeded(seed: int, *keys: str) -> Iterator[None]:
    """Seed NumPy's global RNG from ``seed`` and ``keys`` (CRC32 of each); restore its state on exit."""
    entropy = [int(seed)] + [zlib.crc32(k.encode()) for k in keys]
    state = np.random.get_state()
    np.random.seed(np.random.SeedSequence(entropy).generate_state(1)[0])
    try:
        yield
    finally:
        np.random.set_state(state)


def draw_indices(shapes: Sequence[tuple[int, ...]], count: int) -> list[np.ndarray]:
    """The run indices of ``count`` replications, one (count x *shape) integer array per score
    array shape, drawn from NumPy's global RNG in rliable's order (replication by replication,
    array by array within a replication)."""
    shapes = [tuple(int(d) for d in s) for s in shapes]
    if len(set(shapes)) == 1:  # same range and size: one call gives the interleaved stream
        block = np.random.choice(shapes[0][0], (count, len(shapes)) + shapes[0], replace=True)
        return [block[:, i] for i in range(len(shapes))]
    per_rep = [[np.random.choice(s[0], s, replace=True) for s in shapes] for _ in range(count)]
    return [np.stack([rep[i] for rep in per_rep]) for i in range(len(shapes))]


def resample(values: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(B x *values.shape): entry [b, i, j, ...] is values[indices[b, i, j, ...], j, ...] (one
    gather from the flat array, cheaper than ``np.take_along_axis``)."""
    rest = values.shape[1:]
    offsets = np.arange(math.prod(rest)).reshape(rest)
    return values.reshape(-1)[indices * offsets.size + offsets]


def interval_estimate(
    scores: np.ndarray | tuple[np.ndarray, ...],
    statistic: Statistic,
    reps: int,
    seed: int,
    *keys: str,
    size: float = CONFIDENCE,
) -> Interval:
    """Point and 95% percentile stratified-bootstrap interval of ``statistic`` on ``scores``.

    ``scores``: one (num_runs x num_tasks [x ...]) array, or a tuple of such arrays resampled
    independently (a statistic of two methods, as the probability of improvement). ``seed`` and
    ``keys`` seed the draws (``seeded``). Equal, up to floating-point rounding of the statistic, to
    ``rliable.library.get_interval_estimates(..., method='percentile')`` under the same global seed.
    """
    arrays = tuple(
        np.asarray(a, dtype=float) for a in (scores if isinstance(scores, tuple) else (scores,))
    )
    point = np.atleast_1d(np.asarray(statistic(*(a[None] for a in arrays)), dtype=float)[0])
    per_rep = max(sum(a.size for a in arrays), 1)
    block = max(1, min(int(reps), BLOCK_ELEMENTS // per_rep))
    results = np.empty((int(reps), point.size))
    with seeded(seed, *keys):
        for start in range(0, int(reps), block):
            count = min(block, int(reps) - start)
            indices = draw_indices([a.shape for a in arrays], count)
            resampled = [resample(a, i) for a, i in zip(arrays, indices)]
            results[start : start + count] = np.asarray(statistic(*resampled), dtype=float).reshape(
                count, -1
            )
    alpha = (1.0 - size) / 2
    lower, upper = np.percentile(results, [100 * alpha, 100 * (1.0 - alpha)], axis=0)
    return Interval(point, np.asarray(lower), np.asarray(upper))
