"""Action heads: a masked categorical for discrete tasks, a tanh-squashed Gaussian for Brax.

Each head is a frozen dataclass of pure functions over one agent's network output, so the
trainer has a single code path and the action head is the only difference between tasks.

Shapes (per environment, unbatched; the trainer vmaps):
  categorical: out = logits [n], raw action int32 [], mask bool [n]
  tanh-gaussian: out = [2 * dim] (loc, pre-softplus scale), raw action float32 [dim]
    (the pre-tanh sample u); the env action is low + (tanh(u) + 1) / 2 * (high - low).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)
import jax
import jax.numpy as jnp

_NEG = jnp.finfo(jnp.float32).min


@dataclass(frozen=True)
class CategoricalHead:
    """Categorical policy over ``n`` actions; illegal actions (mask False) get probability 0."""

    n: int

    @property
    def out_size(self) -> int:
        return self.n

    def _logits(self, out: jax.Array, mask: jax.Array) -> jax.Array:
        return jnp.where(mask, out, _NEG)

    def sample(self, key: jax.Array, out: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Returns (raw action int32 [], log-prob [])."""
        logits = self._logits(out, mask)
        a = jax.random.categorical(key, logits).astype(jnp.int32)
        return a, self.log_prob(out, a, mask)

    def env_action(self, raw: jax.Array) -> jax.Array:
        return raw

    def log_prob(self, out: jax.Array, raw: jax.Array, mask: jax.Array) -> jax.Array:
        logp = jax.nn.log_softmax(self._logits(out, mask))
        return jnp.take_along_axis(logp, raw[..., None].astype(jnp.int32), axis=-1)[..., 0]

    def entropy(self, out: jax.Array, mask: jax.Array) -> jax.Array:
        logp = jax.nn.log_softmax(self._logits(out, mask))
        p = jnp.exp(logp)
        return -jnp.sum(jnp.where(mask, p * logp, 0.0), axis=-1)


@dataclass(frozen=True)
class TanhGaussianHead:
    """Diagonal Gaussian squashed by tanh and an affine map into [low, high] per dimension.

    The scale is softplus(raw) + 1e-3, as in the paper's library. The log-probability is that of
    the pre-tanh sample u: the tanh/affine Jacobian depends only on u, not on the parameters, so
    it cancels in PPO's ratio. The entropy bonus uses the Gaussian's entropy (the squashed
    distribution has no closed form).
    """

    dim: int
    low: float = -1.0
    high: float = 1.0
    min_scale: float = 1e-3

    @property
    def out_size(self) -> int:
        return 2 * self.dim

    def _loc_scale(self, out: jax.Array) -> tuple[jax.Array, jax.Array]:
        loc, raw = jnp.split(out, 2, axis=-1)
        return loc, jax.nn.softplus(raw) + self.min_scale

    def sample(self, key: jax.Array, out: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
        loc, scale = self._loc_scale(out)
        u = loc + scale * jax.random.normal(key, loc.shape, loc.dtype)
        return u, self.log_prob(out, u, mask)

    def env_action(self, raw: jax.Array) -> jax.Array:
        return self.low + (jnp.tanh(raw) + 1.0) * 0.5 * (self.high - self.low)

    def log_prob(self, out: jax.Array, raw: jax.Array, mask: jax.Array) -> jax.Array:
        loc, scale = self._loc_scale(out)
        z = (raw - loc) / scale
        return jnp.sum(-0.5 * z**2 - jnp.log(scale) - 0.5 * math.log(2 * math.pi), axis=-1)

    def entropy(self, out: jax.Array, mask: jax.Array) -> jax.Array:
        _, scale = self._loc_scale(out)
        return jnp.sum(0.5 + 0.5 * math.log(2 * math.pi) + jnp.log(scale), axis=-1)


ActionHead = CategoricalHead | TanhGaussianHead
