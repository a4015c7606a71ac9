"""Orthogonal weight initialisation without LAPACK: the same matrices as ``jax.nn.initializers.orthogonal``.

Why not jax's own: its ``jnp.linalg.qr`` runs on XLA:CPU as batched LAPACK custom calls that block
their own intra-op pool thread until the batch's tasks finish; with as many such calls at once as
the pool has threads, the process hangs for ever (docs/decisions/agents.md, "agents/orthogonal.py";
a reproduction in ``benchmarks/repro/xla_cpu_deadlock/``).

Here the Q factor comes from Householder reflections in plain ``jax.lax`` (no custom call), with
the signs fixed so that R has a positive diagonal. That factorisation is unique, so the result is
jax's matrix up to float rounding (``tests/agents/test_orthogonal.py``): a Haar-distributed
orthogonal matrix (Mezzadri 2007). It costs O(rows x cols^2) flops once per layer at init.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np


def q_factor(a: jax.Array) -> jax.Array:
    """The Q of ``a = Q R`` with R's diagonal positive: ``a`` is [n, m] with n >= m, Q is [n, m]
    with orthonormal columns (float32, Householder reflections, no LAPACK)."""
    n, m = a.shape
    if n < m:
        raise ValueError(f"q_factor needs rows >= columns, got {a.shape}")
    rows = jnp.arange(n)

    def reflect(j: jax.Array, carry: tuple) -> tuple:
        r, vs, signs = carry
        x = jnp.where(rows >= j, r[:, j], 0.0)
        sign = jnp.where(x[j] >= 0, 1.0, -1.0)
        alpha = -sign * jnp.sqrt(jnp.sum(x * x))  # R[j, j] after this reflection
        v = x.at[j].add(-alpha)
        v_norm = jnp.sqrt(jnp.sum(v * v))
        v = jnp.where(v_norm > 0, v / jnp.where(v_norm > 0, v_norm, 1.0), 0.0)
        r = r - 2.0 * jnp.outer(v, v @ r)
        return r, vs.at[:, j].set(v), signs.at[j].set(jnp.where(alpha >= 0, 1.0, -1.0))

    init = (a, jnp.zeros((n, m), a.dtype), jnp.zeros((m,), a.dtype))
    _, vs, signs = jax.lax.fori_loop(0, m, reflect, init)

    def apply(i: jax.Array, q: jax.Array) -> jax.Array:  # Q = H_0 H_1 ... H_{m-1} [I_m; 0]
        v = vs[:, m - 1 - i]
        return q - 2.0 * jnp.outer(v, v @ q)

    q = jax.lax.fori_loop(0, m, apply, jnp.eye(n, m, dtype=a.dtype))
    return q * signs[None, :]


def orthogonal(scale: float | jax.Array = 1.0) -> Callable:
    """A flax kernel initializer: ``scale`` times a uniformly random (semi-)orthogonal matrix of
    the requested 2-D-or-more shape, columns on the last axis, drawn exactly as
    ``jax.nn.initializers.orthogonal(scale)`` draws it from the same key."""

    def init(key: jax.Array, shape: tuple[int, ...], dtype: jnp.dtype = jnp.float32) -> jax.Array:
        if len(shape) < 2:
            raise ValueError("orthogonal initializer requires at least a 2D shape")
        n_cols = shape[-1]
        n_rows = math.prod(shape) // n_cols
        z = jax.random.normal(key, (max(n_rows, n_cols), min(n_rows, n_cols)), dtype)
        q = q_factor(z)
        q = q.T if n_rows < n_cols else q
        return jnp.asarray(scale, dtype) * jnp.reshape(q, tuple(np.delete(shape, -1)) + (n_cols,))

    return init
