"""PPO losses and GAE as pure functions.

Shapes: T = rollout length, B = parallel environments, M = minibatch size.
"""

from __future__ import annotations

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp


def gae(
    rewards: jax.Array,
    values: jax.Array,
    next_values: jax.Array,
    terminated: jax.Array,
    done: jax.Array,
    gamma: jax.Array,
    gae_lambda: jax.Array,
    dropped: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Generalized advantage estimation over one rollout.

    rewards, values, next_values: float32 [T, B]. ``next_values[t]`` is V(next_obs[t]), the value
      of the observation the action of step t led to (before any auto-reset).
    terminated: bool [T, B], episode ended in a terminal state: no bootstrap.
    done: bool [T, B], episode ended by termination or truncation: the GAE trace stops there, but
      a truncated step still bootstraps with next_values[t].
    gamma, gae_lambda: float32 [].
    dropped: bool [T, B] or None, steps whose TD error and advantage are set to 0 (their value
      target is then their own value): the truncated steps under truncation 'drop', as Stoix's
      ``batch_truncated_generalized_advantage_estimation`` does with its truncation mask.
    Returns (advantages [T, B], value targets [T, B] = advantages + values).
    """
    not_term = 1.0 - terminated.astype(jnp.float32)
    not_done = 1.0 - done.astype(jnp.float32)
    deltas = rewards + gamma * next_values * not_term - values
    keep = None if dropped is None else 1.0 - dropped.astype(jnp.float32)
    if keep is not None:
        deltas = deltas * keep

    def back(carry, xs):
        delta, cont = xs
        adv = delta + gamma * gae_lambda * cont * carry
        return adv, adv

    _, adv = jax.lax.scan(back, jnp.zeros_like(deltas[0]), (deltas, not_done), reverse=True)
    if keep is not None:
        adv = adv * keep
    return adv, adv + values


def standardise(x: jax.Array, eps: float = 1e-8) -> jax.Array:
    """(x - mean) / (std + eps) over all elements (the per-minibatch form, ``adv_norm='minibatch'``)."""
    return (x - x.mean()) / (x.std() + eps)


def standardise_batch(x: jax.Array, eps: float = 1e-5) -> jax.Array:
    """(x - mean) / sqrt(var + eps) over all elements: ``jax.nn.standardize`` over a rollout's
    [T, N] advantages, as the paper's library does once per batch (``adv_norm='batch'``)."""
    return jax.nn.standardize(x, axis=tuple(range(x.ndim)), epsilon=eps)


def clipped_surrogate(
    log_prob: jax.Array, old_log_prob: jax.Array, advantages: jax.Array, clip_eps: jax.Array
) -> tuple[jax.Array, dict]:
    """Negative clipped PPO objective. Inputs [M]; returns (loss [], metrics).

    loss = -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A)), rho = exp(log_prob - old_log_prob).
    """
    ratio = jnp.exp(log_prob - old_log_prob)
    unclipped = ratio * advantages
    clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantages
    loss = -jnp.mean(jnp.minimum(unclipped, clipped))
    clip_frac = jnp.mean((jnp.abs(ratio - 1.0) > clip_eps).astype(jnp.float32))
    return loss, {
        "clip_fraction": clip_frac,
        "approx_kl": jnp.mean((ratio - 1.0) - (log_prob - old_log_prob)),
    }


def clipped_value_loss(
    values: jax.Array, old_values: jax.Array, targets: jax.Array, clip_eps: jax.Array
) -> tuple[jax.Array, dict]:
    """Clipped value loss. Inputs [M]; returns (loss [], metrics).

    V_clip = V_old + clip(V - V_old, -eps, eps); loss = 0.5 * mean(max((V - R)^2, (V_clip - R)^2)).
    """
    v_clip = old_values + jnp.clip(values - old_values, -clip_eps, clip_eps)
    loss = 0.5 * jnp.mean(jnp.maximum((values - targets) ** 2, (v_clip - targets) ** 2))
    return loss, {"value_error": jnp.mean((values - targets) ** 2)}
