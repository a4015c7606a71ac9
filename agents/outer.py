"""The outer optimizer: one update rule for baseline, outer-LR, outer-Nesterov, biased init,
outer-Adam and outer-RMSProp, as optax transformations of the outer gradient.

theta is the concatenation of actor and critic parameters (any pytree). With the outer gradient
g_k = theta*_k - theta_k (from the behaviour parameters theta_k; an ascent direction, it points to
the inner solution), the outer step is a sum of terms, each an optax ``GradientTransformation`` of
g (``transforms``), added to theta*_k one after another in this order:

  (sigma - 1) g_k                      ``star``      optax.scale(sigma - 1)
  sigma mu m_k,  m_k = mu m_{k-1} + g_k  ``nesterov``  optax.trace(mu), then optax.scale(sigma mu)   (m_0 = 0)
  f_k lr_a adam_k(g)                   ``adam``      optax.scale_by_adam(b1, b2, ADAM_EPS), then optax.scale(lr_a f_k)
  f_k lr_r rms_k(g)                    ``rmsprop``   optax.scale_by_rms(decay, RMSPROP_EPS, eps_in_sqrt=False),
                                                     then optax.scale(lr_r f_k)

  theta_{k+1} = theta*_k + (sigma - 1) g_k + sigma mu m_k + f_k lr_a adam_k + f_k lr_r rms_k
              = theta_k + sigma (g_k + mu m_k) + f_k lr_a adam_k + f_k lr_r rms_k

  bias buffer       b_k = beta * b_{k-1} + (1 - beta) g_k        (b_0 = 0, a damped average)
  inner start       theta_k + alpha * b_{k-1}

sigma = outer_lr, mu = outer_momentum, alpha = bias_lr, beta = bias_momentum, lr_a = adam_lr,
(b1, b2) = (adam_b1, adam_b2), lr_r = rmsprop_lr, decay = rmsprop_decay; f_k is the inner learning
rates' annealed share at iteration k (``agents.trainer.lr_fraction``, 1 -> 1/iterations): the
adaptive steps are about lr per coordinate whatever |g| (Adam and RMSProp normalise g), so they
would not shrink as PPO's own steps (and with them g, and outer-LR's step) anneal to 0; they anneal
with the same schedule instead. The first two terms are ``optax.sgd(sigma, momentum=mu,
nesterov=True)`` applied to the descent gradient -g from theta_k (tests/agents/test_outer.py checks
it to float tolerance): theta_k + sigma (g + mu m) is that step; it is computed from theta*_k as
this rule always was, so outer-LR and outer-Nesterov give the same bits as before.

Baseline values: sigma 1, mu 0, alpha 0, lr_a 0, lr_r 0 (any beta, b1, b2, decay) give
theta_{k+1} = theta*_k and start the inner loop at theta_k: PPO, bit for bit. A term whose
coefficient is 0 (lr_a or lr_r) is not added (a select, so not even -0.0 becomes +0.0, nor a NaN of
a diverging moment leaks in), and sigma = 0 (no SGD step: outer-Adam and outer-RMSProp fix it) starts
the sum at theta_k itself rather than at theta*_k - g_k (which rounds). Outer-Adam (sigma 0, lr_a >
0) is theta_k + f_k lr_a adam_k(g), outer-RMSProp likewise with rms_k: neither has an identity
point, since a normalised step is never g.

Adam is Kingma and Ba's, with bias correction (``m_hat / (sqrt(v_hat) + eps)``), eps ``ADAM_EPS``;
RMSProp is Tieleman and Hinton's (as PyTorch's ``RMSprop``: no bias correction, eps outside the
square root, nu_0 = 0), ``g / (sqrt(nu) + eps)`` with eps ``RMSPROP_EPS``; both eps are fixed
constants, far below a per-coordinate |g| (about 1e-4 to 1e-2 here).

Reset (Asadi et al. 2023, "Resetting the optimizer in deep RL: an empirical study"): with
``outer_reset_every`` N > 0, the Nesterov, Adam and RMSProp states (moments and Adam's step count,
so its bias correction restarts) are set back to their initial values after every N-th outer step;
the bias buffer is not (it is biased init's start, not an outer-step moment). 0: never (default).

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

Every hyperparameter is a traced float32 [] (``OuterHParams``), so all methods train in one
compiled program; every agent carries every state (three extra parameter-sized buffers: Adam's two
moments and RMSProp's one, beside the Nesterov and bias buffers).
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
