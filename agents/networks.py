"""Separate actor and critic MLPs (SiLU), as in the paper's library.

Initialisation follows the common PPO practice of the paper's library: orthogonal weights with
gain sqrt(2) in the torso, 0.01 for the policy output and 1.0 for the value output; zero biases.
The orthogonal matrices are jax's, computed without LAPACK (``agents.orthogonal`` says why).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import flax.linen as nn
from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)
import jax
import jax.numpy as jnp

from agents.orthogonal import orthogonal


class MLP(nn.Module):
    """``len(hidden)`` SiLU layers, then a linear output of ``out_size`` with ``out_gain``."""

    hidden: Sequence[int]
    out_size: int
    out_gain: float

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.Dense(width, kernel_init=orthogonal(jnp.sqrt(2.0)))(x)
            x = nn.silu(x)
        return nn.Dense(self.out_size, kernel_init=orthogonal(self.out_gain))(x)


class ActorCritic(NamedTuple):
    """The parameters theta = (actor, critic); the outer optimizer treats them as one vector."""

    actor: dict
    critic: dict


def make_networks(hidden: Sequence[int], out_size: int) -> tuple[MLP, MLP]:
    """Actor MLP with ``out_size`` outputs and a scalar critic MLP."""
    return MLP(tuple(hidden), out_size, 0.01), MLP(tuple(hidden), 1, 1.0)
