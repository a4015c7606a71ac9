"""The environment interface every adapter implements (pure JAX, single environment).

An adapter turns a library environment (gymnax, Brax, Jumanji) into two pure functions over one
unbatched environment; the trainer vmaps them. Adapters auto-reset: after a step that ends an
episode, ``obs``/``state`` are a fresh episode's, while ``next_obs`` is the observation the action
led to, so GAE can bootstrap through truncations with V(next_obs). ``Env.episode_step`` is the same
step without the auto-reset, for the evaluation, which stops counting an episode at its end (under
``vmap`` the reset would run at every step of every episode).

Time limits are always reported as ``truncated``; the trainer's GAE treats them by
``Env.truncation``: ``terminate`` as a terminal state (the paper's library on MinAtar and Jumanji;
no step-count feature is then added to observations), ``drop`` with advantage 0 and no bootstrap
at the truncated step (the library on Brax), ``bootstrap`` with V(next_obs) (the textbook
treatment, our own option; Jumanji observations then carry the step count). Where in the
library's code each comes from: docs/decisions/agents.md, "agents/envs/types.py".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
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
    truncation: str = "terminate"  # 'terminate' | 'drop' | 'bootstrap' (module docstring)
    # ``step`` without its auto-reset, for loops that stop counting an episode where it ends (the
    # evaluation): the same EnvStep until the episode's end, after it anything. None: ``step``.
    episode_step: Callable[[jax.Array, Any, jax.Array], EnvStep] | None = None

    @property
    def num_actions(self) -> int:
        """Width of the action mask: n for Discrete, 1 for Box."""
        return self.action_space.n if isinstance(self.action_space, Discrete) else 1
