"""The PPO / outer-PPO trainer: pure functions of one agent, vmapped over agents.

``make_trainer(env, static)`` returns a :class:`Trainer` of three pure per-agent functions:

  init(key, hp) -> TrainState
  advance(state) -> (state, Evaluation)  one evaluation interval: iters_per_eval PPO iterations,
                                         then an absolute evaluation
  final(state) -> final return []        the best finite evaluated parameters on final_eval_episodes,
                                         even after a later divergence (NaN: none was finite)

``advance`` and ``final`` are compositions of smaller pieces that ``agents.run`` compiles
separately, so the evaluation loop is compiled once for the intermediate and final evaluations.
All float hyperparameters are in ``TrainState.hp`` (traced), so one compiled program trains any
batch of (configuration, seed) pairs; the methods differ only in the outer values.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp
import optax

from agents import losses, outer
from agents.config import HParams, StaticConfig
from agents.distributions import ActionHead, CategoricalHead, TanhGaussianHead
from agents.envs.types import Box, Env, EnvStep
from agents.networks import ActorCritic, make_networks


class Transition(NamedTuple):
    """One rollout step, [T, N, ...] once stacked."""

    obs: jax.Array
    raw_action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array  # scaled by reward_scale
    terminated: jax.Array
    done: jax.Array
    next_obs: jax.Array | None  # kept only under truncation 'bootstrap' (see ``iteration``)
    action_mask: jax.Array


class Metrics(NamedTuple):
    """Training metrics of one iteration (means over its minibatch updates)."""

    actor_loss: jax.Array
    value_loss: jax.Array
    entropy: jax.Array
    approx_kl: jax.Array


class TrainState(NamedTuple):
    """The whole state of one agent: a pytree that can be saved and restored."""

    params: ActorCritic
    actor_opt: Any
    critic_opt: Any
    outer: outer.OuterState
    env: EnvStep  # batched over num_envs
    key: jax.Array
    iteration: jax.Array  # int32 [] iterations done
    hp: HParams
    best_actor: Any
    best_return: jax.Array  # float32 [], -inf before the first finite evaluation
    diverged: jax.Array  # bool [], parameters, losses or an evaluation became NaN/inf
    diverged_step: jax.Array  # int32 [], env steps when ``diverged`` was first set; -1 before


class Evaluation(NamedTuple):
    """Result of one segment for one agent."""

    step: jax.Array  # int32 [] env steps so far
    mean_return: jax.Array  # float32 [] mean over eval_episodes (NaN when diverged)
    diverged: jax.Array  # bool []
    metrics: Metrics  # of the segment's last iteration


@dataclass(frozen=True)
class Trainer:
    """Pure per-agent functions. ``advance`` = segment, evaluate_interval, record; ``final`` =
    evaluate_final_chunk of the best parameters over final_keys, averaged. The pieces are exposed
    so a runner can compile the evaluation loop once and reuse it (compile time is dominated by
    the environment's step, which each program containing it compiles again)."""

    init: Callable[[jax.Array, HParams], TrainState]
    advance: Callable[[TrainState], tuple[TrainState, Evaluation]]
    final: Callable[[TrainState], jax.Array]
    static: StaticConfig
    env: Env
    segment: Callable[[TrainState], tuple[TrainState, jax.Array, Metrics]]
    evaluate_interval: Callable[[Any, jax.Array], jax.Array]
    record: Callable[[TrainState, jax.Array, Metrics], tuple[TrainState, Evaluation]]
    final_keys: Callable[[TrainState], jax.Array]
    evaluate_final_chunk: Callable[[Any, jax.Array], jax.Array]


def _head(env: Env, static: StaticConfig) -> ActionHead:
    space = env.action_space
    if isinstance(space, Box):
        return TanhGaussianHead(
            space.dim,
            space.low,
            space.high,
            log_prob_mode=static.tanh_log_prob,
            entropy_mode=static.tanh_entropy,
        )
    return CategoricalHead(space.n)


def _tx(max_grad_norm: jax.Array) -> optax.GradientTransformation:
    # Adam (eps 1e-5) after global-norm clipping; the annealed learning rate is applied after.
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.scale_by_adam(eps=1e-5))


def _joint_updates(a_grad, c_grad, a_opt, c_opt, max_grad_norm: jax.Array):
    """One optimizer over both networks (``optimizer='joint'``): the actor's and critic's gradients
    clipped together by their global norm over both, then Adam. The states keep ``_tx``'s structure
    (an Adam per network is the same as one over both: Adam is per coordinate, with one count), so
    the clip is the only coupling. Returns (actor updates, critic updates, actor state, critic state)."""
    scale = jnp.minimum(1.0, max_grad_norm / optax.global_norm((a_grad, c_grad)))
    a_grad, c_grad = jax.tree.map(lambda g: g * scale, (a_grad, c_grad))
    adam = optax.scale_by_adam(eps=1e-5)
    a_upd, a_adam = adam.update(a_grad, a_opt[1])
    c_upd, c_adam = adam.update(c_grad, c_opt[1])
    return a_upd, c_upd, (a_opt[0], a_adam), (c_opt[0], c_adam)


def _all_finite(tree: Any) -> jax.Array:
    leaves = jax.tree.leaves(tree)
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))


def lr_fraction(static: StaticConfig, iteration: jax.Array, update: jax.Array) -> jax.Array:
    """The annealed share of the learning rates, float32 []: 1 - k / trained_iterations through
    iteration k (``lr_schedule='iteration'``), 1 - u / total_updates at update u counted over
    the whole run (``'update'``), or 1 (``'constant'``). ``iteration`` and ``update`` are int32 [], from 0."""
    if static.lr_schedule == "constant":
        return jnp.ones((), jnp.float32)
    if static.lr_schedule == "update":
        return 1.0 - update.astype(jnp.float32) / static.total_updates
    return 1.0 - iteration.astype(jnp.float32) / static.trained_iterations


def make_trainer(env: Env, static: StaticConfig) -> Trainer:
    """Build the pure per-agent functions for ``env`` and ``static`` (see module docstring)."""
    head = _head(env, static)
    sampled_entropy = isinstance(head, TanhGaussianHead) and head.entropy_mode == "sampled"
    actor_net, critic_net = make_networks(
        static.hidden, head.out_size, static.activation, static.kernel_init, static.bias_init
    )
    n_env, t_len = static.num_envs, static.rollout_length
    n_mb, mb_size = static.minibatches, static.minibatch_size
    obs_dim = env.obs_shape

    def policy(actor_params, obs):
        return actor_net.apply(actor_params, obs)

    def value_fn(critic_params, obs):
        return critic_net.apply(critic_params, obs)[..., 0]

    # ----------------------------------------------------------------- evaluation
    # an episode's return stops counting at its end, so its auto-reset is never needed here
    episode_step = env.episode_step or env.step

    def evaluate(actor_params, key, episodes: int) -> jax.Array:
        """Mean undiscounted return of ``episodes`` episodes with sampled actions."""
        key, k_reset = jax.random.split(key)
        start = jax.vmap(env.reset)(jax.random.split(k_reset, episodes))

        class Carry(NamedTuple):
            env: EnvStep
            key: jax.Array
            ret: jax.Array
            done: jax.Array
            t: jax.Array

        def cond(c: Carry):
            return jnp.logical_and(~jnp.all(c.done), c.t <= env.time_limit)

        def body(c: Carry):
            key, k_act, k_env = jax.random.split(c.key, 3)
            raw, _ = head.sample(k_act, policy(actor_params, c.env.obs), c.env.action_mask)
            nxt = jax.vmap(episode_step)(
                jax.random.split(k_env, episodes), c.env.state, head.env_action(raw)
            )
            ret = c.ret + jnp.where(c.done, 0.0, nxt.reward)
            done = c.done | nxt.terminated | nxt.truncated
            return Carry(nxt, key, ret, done, c.t + 1)

        c0 = Carry(
            start,
            key,
            jnp.zeros((episodes,)),
            jnp.zeros((episodes,), bool),
            jnp.zeros((), jnp.int32),
        )
        return jax.lax.while_loop(cond, body, c0).ret.mean()

    # ----------------------------------------------------------------- init
    def init(key: jax.Array, hp: HParams) -> TrainState:
        key, k_a, k_c, k_env = jax.random.split(key, 4)
        dummy = jnp.zeros(obs_dim, jnp.float32)
        params = ActorCritic(actor_net.init(k_a, dummy), critic_net.init(k_c, dummy))
        env_state = jax.vmap(env.reset)(jax.random.split(k_env, n_env))
        return TrainState(
            params=params,
            actor_opt=_tx(hp.max_grad_norm).init(params.actor),
            critic_opt=_tx(hp.max_grad_norm).init(params.critic),
            outer=outer.init(params),
            env=env_state,
            key=key,
            iteration=jnp.zeros((), jnp.int32),
            hp=hp,
            best_actor=params.actor,
            best_return=jnp.array(-jnp.inf, jnp.float32),
            diverged=jnp.zeros((), bool),
            diverged_step=jnp.array(-1, jnp.int32),
        )

    # ----------------------------------------------------------------- one PPO iteration
    def rollout(params: ActorCritic, env_state: EnvStep, key, hp: HParams):
        def step(carry, _):
            es, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            raw, logp = head.sample(k_act, policy(params.actor, es.obs), es.action_mask)
            value = value_fn(params.critic, es.obs)
            nxt = jax.vmap(env.step)(jax.random.split(k_env, n_env), es.state, head.env_action(raw))
            tr = Transition(
                es.obs,
                raw,
                logp,
                value,
                nxt.reward * hp.reward_scale,
                nxt.terminated,
                nxt.terminated | nxt.truncated,
                nxt.next_obs if env.truncation == "bootstrap" else None,
                es.action_mask,
            )
            return (nxt, key), tr

        (env_state, _), traj = jax.lax.scan(step, (env_state, key), None, length=t_len)
        return env_state, traj

    def actor_loss(actor_params, mb: Transition, adv, hp: HParams, key):
        out = policy(actor_params, mb.obs)
        logp = head.log_prob(out, mb.raw_action, mb.action_mask)
        loss, info = losses.clipped_surrogate(logp, mb.log_prob, adv, hp.clip_eps)
        entropy = head.entropy(out, mb.action_mask, key).mean()
        return loss - hp.ent_coef * entropy, (entropy, info["approx_kl"])

    def critic_loss(critic_params, mb: Transition, targets, hp: HParams):
        """vf_coef x the clipped value loss, and the loss itself (the metric)."""
        loss, _ = losses.clipped_value_loss(
            value_fn(critic_params, mb.obs), mb.value, targets, hp.clip_eps
        )
        return hp.vf_coef * loss, loss

    def iteration(state: TrainState, _) -> tuple[TrainState, Metrics]:
        hp = state.hp
        key, k_roll, k_perm = jax.random.split(state.key, 3)
        theta = state.params
        env_state, traj = rollout(theta, state.env, k_roll, hp)
        if (
            env.truncation == "bootstrap"
        ):  # truncated steps bootstrap with V(next_obs) before the reset
            next_values = value_fn(theta.critic, traj.next_obs)
        else:
            # V(next_obs[t]) only counts where step t did not end its episode (an end is terminal,
            # or dropped), and there next_obs[t] = obs[t + 1]: the rollout's own values, then the
            # value of the observation after the last step. Saves a critic pass over the rollout
            # and the rollout's copy of the next observations.
            next_values = jnp.concatenate(
                [traj.value[1:], value_fn(theta.critic, env_state.obs)[None]]
            )
        # time-limit ends by the env's truncation mode (agents/envs/types.py)
        truncated = traj.done & ~traj.terminated
        no_bootstrap = traj.done if env.truncation == "terminate" else traj.terminated
        dropped = truncated if env.truncation == "drop" else None
        adv, targets = losses.gae(
            traj.reward,
            traj.value,
            next_values,
            no_bootstrap,
            traj.done,
            hp.gamma,
            hp.gae_lambda,
            dropped,
        )

        if static.adv_norm == "batch":
            adv = losses.standardise_batch(adv)
        flat = jax.tree.map(
            lambda x: x.reshape((n_env * t_len,) + x.shape[2:]), (traj, adv, targets)
        )
        tx = _tx(hp.max_grad_norm)
        updates_done = state.iteration * (static.num_epochs * n_mb)

        def epoch(carry, k):
            def minibatch(carry, xs):
                mb_idx, k_ent = xs
                params, a_opt, c_opt, count = carry
                mb, mb_adv, mb_targets = jax.tree.map(lambda x: x[mb_idx], flat)
                if static.adv_norm == "minibatch":
                    mb_adv = losses.standardise(mb_adv)
                frac = lr_fraction(static, state.iteration, count)
                (a_loss, (ent, kl)), a_grad = jax.value_and_grad(actor_loss, has_aux=True)(
                    params.actor, mb, mb_adv, hp, k_ent
                )
                (_, c_loss), c_grad = jax.value_and_grad(critic_loss, has_aux=True)(
                    params.critic, mb, mb_targets, hp
                )
                if static.optimizer == "joint":
                    a_upd, c_upd, a_opt, c_opt = _joint_updates(
                        a_grad, c_grad, a_opt, c_opt, hp.max_grad_norm
                    )
                else:
                    a_upd, a_opt = tx.update(a_grad, a_opt)
                    c_upd, c_opt = tx.update(c_grad, c_opt)
                actor = optax.apply_updates(
                    params.actor, jax.tree.map(lambda u: -hp.actor_lr * frac * u, a_upd)
                )
                critic = optax.apply_updates(
                    params.critic, jax.tree.map(lambda u: -hp.critic_lr * frac * u, c_upd)
                )
                return (ActorCritic(actor, critic), a_opt, c_opt, count + 1), Metrics(
                    a_loss, c_loss, ent, kl
                )

            perm = jax.random.permutation(k, n_env * t_len)[: n_mb * mb_size].reshape(n_mb, mb_size)
            # the sampled entropy's keys come from the epoch key apart from the permutation's use of it
            ent_keys = (
                jax.random.split(jax.random.fold_in(k, 1), n_mb)
                if sampled_entropy
                else jnp.zeros((n_mb,))
            )
            return jax.lax.scan(minibatch, carry, (perm, ent_keys))

        start = outer.inner_start(theta, state.outer, hp.outer)
        carry0 = (start, state.actor_opt, state.critic_opt, updates_done)
        (theta_star, a_opt, c_opt, _), metrics = jax.lax.scan(
            epoch, carry0, jax.random.split(k_perm, static.num_epochs)
        )
        # the adaptive outer rates anneal as the inner ones, by the iteration's share (agents/outer.py)
        new_params, new_outer = outer.update(
            theta,
            theta_star,
            state.outer,
            hp.outer,
            lr_fraction(static, state.iteration, updates_done),
        )
        metrics = jax.tree.map(jnp.mean, metrics)
        finite = _all_finite(new_params) & _all_finite(metrics)
        state = _mark_divergence(
            state._replace(
                params=new_params,
                actor_opt=a_opt,
                critic_opt=c_opt,
                outer=new_outer,
                env=env_state,
                key=key,
                iteration=state.iteration + 1,
            ),
            ~finite,
        )
        return state, metrics

    def _mark_divergence(state: TrainState, bad: jax.Array) -> TrainState:
        """Set ``diverged`` where ``bad``, recording the step (env steps so far) the first time."""
        first = bad & ~state.diverged
        step = state.iteration * static.batch_size
        return state._replace(
            diverged=state.diverged | bad,
            diverged_step=jnp.where(first, step, state.diverged_step).astype(jnp.int32),
        )

    # ----------------------------------------------------------------- segments
    def segment(state: TrainState) -> tuple[TrainState, jax.Array, Metrics]:
        """iters_per_eval iterations; returns the state, the key of the evaluation, last metrics."""
        state, metrics = jax.lax.scan(iteration, state, None, length=static.iters_per_eval)
        key, k_eval = jax.random.split(state.key)
        return state._replace(key=key), k_eval, jax.tree.map(lambda m: m[-1], metrics)

    def evaluate_interval(actor_params, key) -> jax.Array:
        return evaluate(actor_params, key, static.eval_episodes)

    def record(
        state: TrainState, ret: jax.Array, metrics: Metrics
    ) -> tuple[TrainState, Evaluation]:
        """Keep the evaluated parameters if they scored best so far; report the evaluation.

        Parameters evaluated after a divergence are never kept, so ``best_actor`` stays the best
        finite parameters evaluated before it ("the best policy identified").
        """
        state = _mark_divergence(state, ~jnp.isfinite(ret))
        better = (ret > state.best_return) & ~state.diverged
        best_actor = jax.tree.map(
            lambda new, old: jnp.where(better, new, old), state.params.actor, state.best_actor
        )
        state = state._replace(
            best_actor=best_actor, best_return=jnp.where(better, ret, state.best_return)
        )
        step = state.iteration * static.batch_size
        return state, Evaluation(
            step, jnp.where(state.diverged, jnp.nan, ret), state.diverged, metrics
        )

    def advance(state: TrainState) -> tuple[TrainState, Evaluation]:
        state, k_eval, metrics = segment(state)
        return record(state, evaluate_interval(state.params.actor, k_eval), metrics)

    final_chunk = (
        static.eval_episodes
        if static.final_eval_episodes % static.eval_episodes == 0
        else static.final_eval_episodes
    )

    def final_keys(state: TrainState) -> jax.Array:
        """Keys of the final evaluation, one per chunk of ``final_chunk`` episodes."""
        return jax.random.split(
            jax.random.fold_in(state.key, 1), static.final_eval_episodes // final_chunk
        )

    def evaluate_final_chunk(actor_params, key) -> jax.Array:
        return evaluate(actor_params, key, final_chunk)

    def final(state: TrainState) -> jax.Array:
        """The final return of the best finite evaluated parameters; NaN if there never were any."""
        rets = jax.lax.map(lambda k: evaluate_final_chunk(state.best_actor, k), final_keys(state))
        return jnp.where(jnp.isfinite(state.best_return), rets.mean(), jnp.nan)

    return Trainer(
        init,
        advance,
        final,
        static,
        env,
        segment,
        evaluate_interval,
        record,
        final_keys,
        evaluate_final_chunk,
    )
