"""The environment interface every adapter implements (pure JAX, single environment).

An adapter turns a library environment (gymnax, Brax, Jumanji) into two pure functions over one
unbatched environment; the trainer vmaps them over parallel environments. Adapters auto-reset:
after a step that ends an episode (terminated or truncated), the returned ``obs``/``state`` are
those of a fresh episode, while ``next_obs`` is the observation the action led to, so GAE can
bootstrap through truncations with V(next_obs).

Time limits (``Env.truncation``, the static option ``truncation``). Adapters always report a
time-limit end as ``truncated``, never as ``terminated``; the trainer's GAE then treats it by mode:

- ``terminate``: as a terminal state (no bootstrap, the trace stops). The paper's library did this
  on MinAtar and Jumanji: Stoix's gymnax wrapper sets ``discount = 1 - done`` with gymnax's
  ``done`` including the time limit, and Jumanji ends Snake's and Maze's time limits with
  ``termination`` (discount 0); ff_ppo's ``_env_step`` takes ``done = timestep.discount == 0``
  (stoix/systems/ppo/ff_ppo.py, after PR #57 of April 2024). No step-count feature is added to
  observations in this mode (Stoix's networks read ``agent_view`` only).
- ``drop``: the truncated step gets advantage 0 and value target V(obs) (no learning signal, no
  bootstrap), the trace stops there, and earlier steps bootstrap normally from the last state.
  The paper's library did this on Brax: its wrapper keeps discount 1 at a time limit and sets
  ``truncated``, and ff_ppo passes ``truncation_flags`` to
  ``batch_truncated_generalized_advantage_estimation`` (stoix/utils/multistep.py), which
  multiplies both the TD error and the advantage by the truncation mask.
- ``bootstrap``: GAE bootstraps with V(next_obs) at the truncated step (the textbook treatment;
  our own correction, recorded as an option). Jumanji observations then carry the step count.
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

    @property
    def num_actions(self) -> int:
        """Width of the action mask: n for Discrete, 1 for Box."""
        return self.action_space.n if isinstance(self.action_space, Discrete) else 1
