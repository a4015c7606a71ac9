"""Save and restore a batched TrainState (any pytree) with its evaluation history, as .npz.

The file is written to a temporary name and renamed, so a preempted write never leaves a half
checkpoint. ``load`` checks that the stored tree matches the current one (same config and agents)
and returns None otherwise.
"""

from __future__ import annotations

import os
from typing import Any

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import numpy as np


def save(
    path: str, state: Any, segments_done: int, steps: list[int], returns: list[np.ndarray]
) -> None:
    leaves, treedef = jax.tree.flatten(state)
    arrays = {f"leaf_{i}": np.asarray(x) for i, x in enumerate(jax.device_get(leaves))}
    tmp = f"{path}.tmp.npz"
    np.savez(
        tmp,
        **arrays,  # type: ignore[arg-type]  # mypy matches it to allow_pickle too: no key is that
        __treedef__=np.array(str(treedef)),
        __segments__=np.array(segments_done),
        __steps__=np.array(steps, dtype=np.int64),
        __returns__=np.array(returns, dtype=np.float64).reshape(len(steps), -1),
    )
    os.replace(tmp, path)


def load(path: str, like: Any) -> tuple[Any, int, list[int], list[np.ndarray]] | None:
    """Restore a state saved by :func:`save` if it matches ``like``; None if absent or different."""
    if not os.path.exists(path):
        return None
    leaves, treedef = jax.tree.flatten(like)
    with np.load(path) as data:
        if str(data["__treedef__"]) != str(treedef) or len(data.files) - 4 != len(leaves):
            return None
        stored = [data[f"leaf_{i}"] for i in range(len(leaves))]
        if any(
            s.shape != np.shape(x) or s.dtype != np.asarray(x).dtype for s, x in zip(stored, leaves)
        ):
            return None
        steps = [int(s) for s in data["__steps__"]]
        returns = [r for r in data["__returns__"]]
        segments = int(data["__segments__"])
    restored = jax.tree.unflatten(treedef, [jax.numpy.asarray(s) for s in stored])
    return restored, segments, steps, returns
