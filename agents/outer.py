"""The outer optimizer: one update rule for baseline, outer-LR, outer-Nesterov, biased init,
outer-Adam and outer-RMSProp, as optax transformations of the outer gradient.

With g_k = theta*_k - theta_k (theta any pytree), each term an optax transform of g (``transforms``):

  theta_{k+1} = theta*_k + (sigma - 1) g_k + sigma mu m_k + f_k lr_a adam_k + f_k lr_r rms_k
  m_k = mu m_{k-1} + g_k;  b_k = beta b_{k-1} + (1 - beta) g_k;  inner start theta_k + alpha b_{k-1}

sigma outer_lr, mu outer_momentum, alpha bias_lr, beta bias_momentum, lr_a adam_lr, lr_r rmsprop_lr;
f_k is the inner rates' annealed share (``agents.trainer.lr_fraction``). Baseline values (sigma 1,
mu 0, alpha 0, lr_a 0, lr_r 0) give PPO bit for bit; a zero-coefficient term is not added (a
select). ``outer_reset_every`` N > 0 zeroes the Nesterov, Adam and RMSProp states every N steps.
All are traced float32 [] (``OuterHParams``), so all methods share one program. The derivation,
Nesterov's form, the eps: docs/decisions/agents.md, "agents/outer.py".
"""

from __future__ import annotations

from typing import Any, NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp
import optax

ADAM_EPS = 1e-8  # outer Adam's eps (Kingma and Ba's and optax's default), fixed
RMSPROP_EPS = 1e-8  # outer RMSProp's eps, outside the square root (PyTorch's default), fixed


class OuterHParams(NamedTuple):
    """Outer hyperparameters, float32 [] each (traced); ``outer_reset_every`` holds a whole number."""

    outer_lr: jax.Array
    outer_momentum: jax.Array
    bias_lr: jax.Array
    bias_momentum: jax.Array
    adam_lr: jax.Array
    adam_b1: jax.Array
    adam_b2: jax.Array
    rmsprop_lr: jax.Array
    rmsprop_decay: jax.Array
    outer_reset_every: jax.Array


class OuterTransforms(NamedTuple):
    """The terms of the outer step, each an optax transformation of the outer gradient g."""

    star: optax.GradientTransformation  # (sigma - 1) g
    nesterov: optax.GradientTransformation  # sigma mu m, m the trace of g
    adam: optax.GradientTransformation  # f lr_a adam(g)
    rmsprop: optax.GradientTransformation  # f lr_r rms(g)


class OuterState(NamedTuple):
    """The outer optimizer's state: its transformations' states (their buffers shaped like theta),
    the bias buffer, and the outer steps done."""

    nesterov: Any  # (optax.TraceState, EmptyState): the Nesterov buffer m
    adam: Any  # (optax.ScaleByAdamState, EmptyState): Adam's step count and moments
    rmsprop: Any  # (optax.ScaleByRmsState, EmptyState): RMSProp's nu
    bias: Any  # biased init's b, shaped like theta
    steps: jax.Array  # int32 [] outer steps done (the reset counts them)


def transforms(hp: OuterHParams, lr_frac: Any = 1.0) -> OuterTransforms:
    """The outer step's terms for ``hp``; ``lr_frac`` (float32 []) scales the adaptive rates."""
    return OuterTransforms(
        star=optax.scale(hp.outer_lr - 1.0),
        nesterov=optax.chain(
            optax.trace(hp.outer_momentum), optax.scale(hp.outer_lr * hp.outer_momentum)
        ),
        adam=optax.chain(
            optax.scale_by_adam(hp.adam_b1, hp.adam_b2, ADAM_EPS), optax.scale(hp.adam_lr * lr_frac)
        ),
        rmsprop=optax.chain(
            optax.scale_by_rms(hp.rmsprop_decay, RMSPROP_EPS, eps_in_sqrt=False),
            optax.scale(hp.rmsprop_lr * lr_frac),
        ),
    )


# the transformations' init ignores their hyperparameters: any values build the initial state
# (Python floats stand in for the arrays, so that importing this module creates none)
_INIT = transforms(OuterHParams._make([1.0] * len(OuterHParams._fields)))


def init(params: Any) -> OuterState:
    zeros = jax.tree.map(jnp.zeros_like, params)
    return OuterState(
        nesterov=_INIT.nesterov.init(params),
        adam=_INIT.adam.init(params),
        rmsprop=_INIT.rmsprop.init(params),
        bias=zeros,
        steps=jnp.zeros((), jnp.int32),
    )


def momentum(state: OuterState) -> Any:
    """The Nesterov buffer m, shaped like theta."""
    return state.nesterov[0].trace


def inner_start(params: Any, state: OuterState, hp: OuterHParams) -> Any:
    """Where the inner loop starts: theta_k + alpha * b_{k-1}."""
    return jax.tree.map(lambda p, b: p + hp.bias_lr * b, params, state.bias)


def _add(params: Any, coef: jax.Array, step: Any) -> Any:
    """params + step, or params itself where ``coef`` (the step's coefficient) is 0."""
    return jax.tree.map(lambda p, s: jnp.where(coef == 0.0, p, p + s), params, step)


def update(
    params: Any, params_star: Any, state: OuterState, hp: OuterHParams, lr_frac: Any = 1.0
) -> tuple[Any, OuterState]:
    """One outer step from behaviour parameters ``params`` and inner solution ``params_star``;
    ``lr_frac`` (float32 []) is the iteration's annealed share of the adaptive rates.

    Returns (theta_{k+1}, new state).
    """
    tx = transforms(hp, lr_frac)
    g = jax.tree.map(lambda s, p: s - p, params_star, params)
    u_star, _ = tx.star.update(g, tx.star.init(params))
    u_nesterov, nesterov = tx.nesterov.update(g, state.nesterov)
    u_adam, adam = tx.adam.update(g, state.adam)
    u_rms, rmsprop = tx.rmsprop.update(g, state.rmsprop)
    # the SGD part, (theta* + (sigma - 1) g) + sigma mu m in this order (the rule's arithmetic as it
    # always was); sigma = 0 is no SGD step: theta_k exactly
    sgd = jax.tree.map(
        lambda p, s, a, b: jnp.where(hp.outer_lr == 0.0, p, s + a + b),
        params,
        params_star,
        u_star,
        u_nesterov,
    )
    new = _add(_add(sgd, hp.adam_lr, u_adam), hp.rmsprop_lr, u_rms)
    b = jax.tree.map(
        lambda b_, g_: hp.bias_momentum * b_ + (1.0 - hp.bias_momentum) * g_, state.bias, g
    )
    steps = state.steps + 1
    every = jnp.asarray(hp.outer_reset_every).astype(jnp.int32)
    reset = (every > 0) & (steps % jnp.maximum(every, 1) == 0)
    fresh = init(params)

    def maybe_reset(now: Any, initial: Any) -> Any:
        return jax.tree.map(lambda x, x0: jnp.where(reset, x0, x), now, initial)

    return new, OuterState(
        nesterov=maybe_reset(nesterov, fresh.nesterov),
        adam=maybe_reset(adam, fresh.adam),
        rmsprop=maybe_reset(rmsprop, fresh.rmsprop),
        bias=b,
        steps=steps,
    )
