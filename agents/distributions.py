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

# isort: split
import jax
import jax.numpy as jnp
import jax.scipy.stats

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

    def sample(
        self, key: jax.Array, out: jax.Array, mask: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """Returns (raw action int32 [], log-prob [])."""
        logits = self._logits(out, mask)
        a = jax.random.categorical(key, logits).astype(jnp.int32)
        return a, self.log_prob(out, a, mask)

    def env_action(self, raw: jax.Array) -> jax.Array:
        return raw

    def log_prob(self, out: jax.Array, raw: jax.Array, mask: jax.Array) -> jax.Array:
        logp = jax.nn.log_softmax(self._logits(out, mask))
        return jnp.take_along_axis(logp, raw[..., None].astype(jnp.int32), axis=-1)[..., 0]

    def entropy(self, out: jax.Array, mask: jax.Array, key: jax.Array | None = None) -> jax.Array:
        logp = jax.nn.log_softmax(self._logits(out, mask))
        p = jnp.exp(logp)
        return -jnp.sum(jnp.where(mask, p * logp, 0.0), axis=-1)


LOG_PROBS = ("exact", "clipped")
ENTROPIES = ("gaussian", "sampled")
EDGE = 1e-3  # the paper's library's epsilon at the edges of the action range


@dataclass(frozen=True)
class TanhGaussianHead:
    """Diagonal Gaussian squashed by tanh and an affine map into [low, high] per dimension.

    The scale is softplus(raw) + 1e-3, as in the paper's library.

    log_prob_mode 'exact': the log-probability of the pre-tanh sample u: the tanh/affine Jacobian
      depends only on u, not on the parameters, so it cancels in PPO's ratio. 'clipped': as the
      paper's library (Stoix 2024, ``AffineTanhTransformedDistribution``) computes it from the
      squashed action y: y clipped to [low + 1e-3, high - 1e-3], the density of atanh of it plus
      the inverse Jacobian inside, and at the clipped edges the Gaussian's tail mass beyond them
      (its log CDF, or log survival function, less log 1e-3), whose gradient differs.
    entropy_mode 'gaussian': the Gaussian's entropy (the squashed distribution has no closed
      form). 'sampled': as the library, that plus the log-determinant of the tanh/affine Jacobian
      at one sample of u (a one-sample estimate of the squashed entropy; it needs a key), which
      rewards actions away from the edges.
    """

    dim: int
    low: float = -1.0
    high: float = 1.0
    min_scale: float = 1e-3
    log_prob_mode: str = "exact"
    entropy_mode: str = "gaussian"

    def __post_init__(self) -> None:
        if self.log_prob_mode not in LOG_PROBS:
            raise ValueError(
                f"log_prob_mode {self.log_prob_mode!r} is not allowed; allowed: {', '.join(LOG_PROBS)}"
            )
        if self.entropy_mode not in ENTROPIES:
            raise ValueError(
                f"entropy_mode {self.entropy_mode!r} is not allowed; allowed: {', '.join(ENTROPIES)}"
            )

    @property
    def out_size(self) -> int:
        return 2 * self.dim

    def _loc_scale(self, out: jax.Array) -> tuple[jax.Array, jax.Array]:
        loc, raw = jnp.split(out, 2, axis=-1)
        return loc, jax.nn.softplus(raw) + self.min_scale

    def sample(
        self, key: jax.Array, out: jax.Array, mask: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        loc, scale = self._loc_scale(out)
        u = loc + scale * jax.random.normal(key, loc.shape, loc.dtype)
        return u, self.log_prob(out, u, mask)

    def env_action(self, raw: jax.Array) -> jax.Array:
        return self.low + (jnp.tanh(raw) + 1.0) * 0.5 * (self.high - self.low)

    def log_prob(self, out: jax.Array, raw: jax.Array, mask: jax.Array) -> jax.Array:
        loc, scale = self._loc_scale(out)
        if self.log_prob_mode == "clipped":
            return jnp.sum(self._clipped_log_prob(loc, scale, raw), axis=-1)
        z = (raw - loc) / scale
        return jnp.sum(-0.5 * z**2 - jnp.log(scale) - 0.5 * math.log(2 * math.pi), axis=-1)

    def _clipped_log_prob(self, loc: jax.Array, scale: jax.Array, raw: jax.Array) -> jax.Array:
        """Per dimension, the library's log-probability of the squashed action (class docstring)."""
        half, mid = 0.5 * (self.high - self.low), 0.5 * (self.high + self.low)
        y = mid + half * jnp.tanh(raw)
        lo, hi = self.low + EDGE, self.high - EDGE
        yc = jnp.clip(y, lo, hi)
        t = (yc - mid) / half
        u = jnp.arctanh(t)
        inside = jax.scipy.stats.norm.logpdf(u, loc, scale) - math.log(half) - jnp.log1p(-t * t)
        left = jax.scipy.stats.norm.logcdf(
            (math.atanh((lo - mid) / half) - loc) / scale
        ) - math.log(EDGE)
        right = jax.scipy.stats.norm.logsf(
            (math.atanh((hi - mid) / half) - loc) / scale
        ) - math.log(EDGE)
        return jnp.where(yc <= lo, left, jnp.where(yc >= hi, right, inside))

    def entropy(self, out: jax.Array, mask: jax.Array, key: jax.Array | None = None) -> jax.Array:
        loc, scale = self._loc_scale(out)
        gaussian = jnp.sum(0.5 + 0.5 * math.log(2 * math.pi) + jnp.log(scale), axis=-1)
        if self.entropy_mode == "gaussian":
            return gaussian
        if key is None:
            raise ValueError("entropy_mode 'sampled' needs a key")
        u = loc + scale * jax.random.normal(key, loc.shape, loc.dtype)
        # log|d/du (mid + half tanh u)| = log half + log(1 - tanh(u)^2), in the stable form
        log_det = math.log(0.5 * (self.high - self.low)) + 2.0 * (
            math.log(2.0) - u - jax.nn.softplus(-2.0 * u)
        )
        return gaussian + jnp.sum(log_det, axis=-1)


ActionHead = CategoricalHead | TanhGaussianHead
