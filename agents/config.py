"""Static configuration (shapes, budgets, network) and traced hyperparameters of the trainer."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from agents.outer import OuterHParams


@dataclass(frozen=True)
class StaticConfig:
    """Everything that decides shapes: one compiled program per distinct value.

    Budget rounding: iterations = max(1, floor(total_timesteps / (num_envs * rollout_length))),
    split into ``evals = min(num_evals, iterations)`` equal segments of
    floor(iterations / evals) iterations; the transitions actually used are ``used_timesteps``.
    Minibatches: each epoch shuffles the num_envs * rollout_length transitions and splits the first
    num_minibatches * floor(batch / num_minibatches) of them; the remainder (fewer than
    num_minibatches transitions) is left out of that epoch, a different one each epoch. When
    num_minibatches exceeds the batch, minibatches have one transition each.
    """

    num_envs: int
    rollout_length: int
    num_epochs: int
    num_minibatches: int
    total_timesteps: int
    num_evals: int
    eval_episodes: int
    final_eval_episodes: int
    num_layers: int
    hidden_size: int

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.rollout_length

    @property
    def iterations(self) -> int:
        return max(1, self.total_timesteps // self.batch_size)

    @property
    def evals(self) -> int:
        return min(self.num_evals, self.iterations)

    @property
    def iters_per_eval(self) -> int:
        return self.iterations // self.evals

    @property
    def used_timesteps(self) -> int:
        return self.evals * self.iters_per_eval * self.batch_size

    @property
    def minibatches(self) -> int:
        return min(self.num_minibatches, self.batch_size)

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.minibatches

    @property
    def total_updates(self) -> int:
        return self.evals * self.iters_per_eval * self.num_epochs * self.minibatches

    @property
    def hidden(self) -> tuple[int, ...]:
        return (self.hidden_size,) * self.num_layers


class HParams(NamedTuple):
    """Traced float hyperparameters, float32 [] per agent ([A] when batched)."""

    actor_lr: jax.Array
    critic_lr: jax.Array
    gamma: jax.Array
    gae_lambda: jax.Array
    clip_eps: jax.Array
    max_grad_norm: jax.Array
    reward_scale: jax.Array
    ent_coef: jax.Array
    outer_lr: jax.Array
    outer_momentum: jax.Array
    bias_lr: jax.Array
    bias_momentum: jax.Array

    @property
    def outer(self) -> OuterHParams:
        return OuterHParams(self.outer_lr, self.outer_momentum, self.bias_lr, self.bias_momentum)

    @classmethod
    def stack(cls, rows: list[dict]) -> "HParams":
        """Batch ``rows`` (one dict of every traced name per agent) into float32 [A] arrays."""
        return cls(*(jnp.asarray(np.array([r[f] for r in rows], dtype=np.float32)) for f in cls._fields))
