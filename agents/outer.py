"""The outer optimizer: one update rule for baseline, outer-LR, outer-Nesterov and biased init.

theta is the concatenation of actor and critic parameters (any pytree). With
g_k = theta*_k - theta_k (from the behaviour parameters theta_k):

  Nesterov buffer   m_k = mu * m_{k-1} + g_k                     (m_0 = 0)
  outer step        theta_{k+1} = theta*_k + (sigma - 1) g_k + sigma * mu * m_k
                               = theta_k + sigma * (g_k + mu * m_k)
  bias buffer       b_k = beta * b_{k-1} + (1 - beta) g_k        (b_0 = 0, a damped average)
  inner start       theta_k + alpha * b_{k-1}

sigma = outer_lr, mu = outer_momentum, alpha = bias_lr, beta = bias_momentum. Baseline values
(1, 0, 0, any) give theta_{k+1} = theta*_k and start the inner loop at theta_k: PPO, bit for bit.

Nesterov form: the paper's Algorithm 4 writes ``m_k + mu g_k`` but its Figure 2a writes
``g_k + mu m_k``. We use the figure's, standard form (as optax's ``trace(nesterov=True)``). The
paper's section 6 quotes effective learning rates sigma / (1 - mu) of 0.7 to 2.3 for the table's
optima; sigma / (1 - mu) is the steady-state step of the Figure 2a form under a constant outer
gradient g (m -> g / (1 - mu), step -> sigma (g + mu m) = sigma g / (1 - mu)), so the authors'
formula is that form's steady state. The numbers are not a test of which form the experiments
ran: they are computed from the table's (sigma, mu), whatever the code did (Algorithm 4's form has
steady state sigma (1 / (1 - mu) + mu) g instead).

Biased init (Algorithm 5): the rollout and advantages use theta_k, the inner loop starts at
theta_k + alpha b_{k-1}, g_k is measured from theta_k, and theta_{k+1} = theta*_k (sigma = 1).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)
import jax
import jax.numpy as jnp


class OuterHParams(NamedTuple):
    """Outer hyperparameters, float32 [] each (traced)."""

    outer_lr: jax.Array
    outer_momentum: jax.Array
    bias_lr: jax.Array
    bias_momentum: jax.Array


class OuterState(NamedTuple):
    """Momentum buffers, each shaped like theta."""

    nesterov: Any
    bias: Any


def init(params: Any) -> OuterState:
    zeros = jax.tree.map(jnp.zeros_like, params)
    return OuterState(nesterov=zeros, bias=zeros)


def inner_start(params: Any, state: OuterState, hp: OuterHParams) -> Any:
    """Where the inner loop starts: theta_k + alpha * b_{k-1}."""
    return jax.tree.map(lambda p, b: p + hp.bias_lr * b, params, state.bias)


def update(params: Any, params_star: Any, state: OuterState, hp: OuterHParams) -> tuple[Any, OuterState]:
    """One outer step from behaviour parameters ``params`` and inner solution ``params_star``.

    Returns (theta_{k+1}, new state).
    """
    g = jax.tree.map(lambda s, p: s - p, params_star, params)
    m = jax.tree.map(lambda m_, g_: hp.outer_momentum * m_ + g_, state.nesterov, g)
    new = jax.tree.map(
        lambda s, g_, m_: s + (hp.outer_lr - 1.0) * g_ + hp.outer_lr * hp.outer_momentum * m_,
        params_star, g, m,
    )
    b = jax.tree.map(lambda b_, g_: hp.bias_momentum * b_ + (1.0 - hp.bias_momentum) * g_, state.bias, g)
    return new, OuterState(nesterov=m, bias=b)
