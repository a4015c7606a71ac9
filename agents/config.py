"""Traced hyperparameters of the trainer, and its static configuration (``agents.static``)."""

from __future__ import annotations

from typing import NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np

from agents.outer import OuterHParams
from agents.static import StaticConfig

__all__ = ["HParams", "StaticConfig"]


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
    vf_coef: (
        jax.Array
    )  # the value loss's weight (agents.static.StaticConfig.optimizer says where it acts)
    outer_lr: jax.Array
    outer_momentum: jax.Array
    bias_lr: jax.Array
    bias_momentum: jax.Array
    adam_lr: jax.Array
    adam_b1: jax.Array
    adam_b2: jax.Array
    rmsprop_lr: jax.Array
    rmsprop_decay: jax.Array
    outer_reset_every: jax.Array  # a whole number, as float32 (0: never)

    @property
    def outer(self) -> OuterHParams:
        return OuterHParams(*(getattr(self, f) for f in OuterHParams._fields))

    @classmethod
    def stack(cls, rows: list[dict]) -> HParams:
        """Batch ``rows`` (one dict of every traced name per agent) into float32 [A] arrays."""
        return cls(
            *(jnp.asarray(np.array([r[f] for r in rows], dtype=np.float32)) for f in cls._fields)
        )
