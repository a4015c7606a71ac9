"""The environment interface every adapter implements (pure JAX, single environment).

An adapter turns a library environment (gymnax, Brax, Jumanji) into two pure functions over one
unbatched environment; the trainer vmaps them over parallel environments. Adapters auto-reset:
after a step that ends an episode (terminated or truncated), the returned ``obs``/``state`` are
those of a fresh episode, while ``next_obs`` is the observation the action led to, so GAE can
bootstrap through truncations with V(next_obs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax


class EnvStep(NamedTuple):
    """What ``reset`` and ``step`` return for one environment.

    state: the library's environment state (any pytree).
    obs: float32 [*obs_shape], the encoded observation to act on next.
    reward: float32 [], raw reward of the step (0 after reset).
    terminated: bool [], the episode ended in a terminal state (no bootstrap).
    truncated: bool [], the episode hit its time limit (bootstrap with V(next_obs)).
    next_obs: float32 [*obs_shape], observation reached by the action, before any auto-reset
        (equal to ``obs`` when the episode goes on, and after reset).
    action_mask: bool [num_actions] for discrete actions (legal actions of ``obs``; all True when
        the environment has no mask or masks are disabled); bool [1] (True) for continuous.
    """

    state: Any
    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    next_obs: jax.Array
    action_mask: jax.Array


@dataclass(frozen=True)
class Discrete:
    """A single categorical action with ``n`` values."""

    n: int


@dataclass(frozen=True)
class Box:
    """A continuous action of ``dim`` values, each in [low, high]."""

    dim: int
    low: float = -1.0
    high: float = 1.0


ActionSpace = Discrete | Box


@dataclass(frozen=True)
class Env:
    """A runnable environment: static description plus two pure functions.

    reset(key) -> EnvStep
    step(key, state, action) -> EnvStep   (auto-resets when the episode ends)
    action is int32 [] for Discrete, float32 [dim] (already within bounds) for Box.
    """

    task: str
    env_id: str
    obs_shape: tuple[int, ...]
    action_space: ActionSpace
    time_limit: int
    reset: Callable[[jax.Array], EnvStep]
    step: Callable[[jax.Array, Any, jax.Array], EnvStep]
    encoder: str = "flatten"

    @property
    def num_actions(self) -> int:
        """Width of the action mask: n for Discrete, 1 for Box."""
        return self.action_space.n if isinstance(self.action_space, Discrete) else 1
