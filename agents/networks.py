"""Separate actor and critic MLPs, with the activation and initialisation as recorded options.

``activation`` (``StaticConfig.activation``): the hidden layers' nonlinearity, 'relu' (the default,
as gymnax-blines and the paper's library outside one period), 'silu' (the library in that period;
this trainer's earlier default) or 'tanh' (PureJaxRL's default).

``kernel_init`` and ``bias_init`` (``StaticConfig``): kernel 'orthogonal' (the paper's library and
PureJaxRL: gain sqrt(2) in the torso, 0.01 for the policy output, 1.0 for the value output; the
matrices are jax's, computed without LAPACK, ``agents.orthogonal``) or 'lecun_normal' (flax's
``nn.Dense`` default on every layer, no gains: gymnax-blines' PPO); bias 'zeros' (flax's default)
or 'uniform' (in [0, 0.05) on every layer, as gymnax-blines). Why ReLU: docs/decisions/agents.md.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import flax.linen as nn

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp

from agents.orthogonal import orthogonal

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "relu": nn.relu,
    "silu": nn.silu,
    "tanh": jnp.tanh,
}
KERNEL_INITS = ("orthogonal", "lecun_normal")
BIAS_INITS = ("zeros", "uniform")
UNIFORM_BIAS_SCALE = 0.05  # gymnax-blines' ``default_mlp_init(scale=0.05)``


def _kernel_init(kind: str, gain: float | jax.Array):
    if kind == "orthogonal":
        return orthogonal(gain)
    if kind == "lecun_normal":
        return nn.initializers.lecun_normal()
    raise ValueError(f"kernel_init {kind!r} is not allowed; allowed: {', '.join(KERNEL_INITS)}")


def _bias_init(kind: str):
    if kind == "zeros":
        return nn.initializers.zeros_init()
    if kind == "uniform":
        return nn.initializers.uniform(UNIFORM_BIAS_SCALE)
    raise ValueError(f"bias_init {kind!r} is not allowed; allowed: {', '.join(BIAS_INITS)}")


class MLP(nn.Module):
    """``len(hidden)`` layers of ``activation``, then a linear output of ``out_size``; ``out_gain``
    is the output layer's orthogonal gain (unused by the other kernel initialisations)."""

    hidden: Sequence[int]
    out_size: int
    out_gain: float
    activation: str = "relu"
    kernel_init: str = "orthogonal"
    bias_init: str = "zeros"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        bias = _bias_init(self.bias_init)
        for width in self.hidden:
            x = nn.Dense(
                width, kernel_init=_kernel_init(self.kernel_init, jnp.sqrt(2.0)), bias_init=bias
            )(x)
            x = act(x)
        return nn.Dense(
            self.out_size, kernel_init=_kernel_init(self.kernel_init, self.out_gain), bias_init=bias
        )(x)


class ActorCritic(NamedTuple):
    """The parameters theta = (actor, critic); the outer optimizer treats them as one vector."""

    actor: Mapping[str, Any]  # flax variables: {"params": ...}
    critic: Mapping[str, Any]


def make_networks(
    hidden: Sequence[int],
    out_size: int,
    activation: str = "relu",
    kernel_init: str = "orthogonal",
    bias_init: str = "zeros",
) -> tuple[MLP, MLP]:
    """Actor MLP with ``out_size`` outputs (orthogonal gain 0.01) and a scalar critic MLP (gain 1.0)."""
    if activation not in ACTIVATIONS:
        raise ValueError(
            f"activation {activation!r} is not allowed; allowed: {', '.join(ACTIVATIONS)}"
        )
    (
        _kernel_init(kernel_init, 1.0),
        _bias_init(bias_init),
    )  # refuse unknown names here, not at trace time

    def mlp(size: int, gain: float) -> MLP:
        return MLP(
            tuple(hidden),
            size,
            gain,
            activation=activation,
            kernel_init=kernel_init,
            bias_init=bias_init,
        )

    return mlp(out_size, 0.01), mlp(1, 1.0)
