"""Trainer: bit-identity of the methods at baseline values, best-parameter tracking, learning."""

import dataclasses
import functools
import hashlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.config import HParams, StaticConfig
from agents.envs import make_env
from agents.run import train_batch
from agents.trainer import lr_fraction, make_trainer
from studies import tasks

TINY = StaticConfig(
    num_envs=4, rollout_length=8, num_epochs=2, num_minibatches=2, total_timesteps=4 * 8 * 6,
    num_evals=3, eval_episodes=4, final_eval_episodes=8, num_layers=1, hidden_size=8,
)
BASE = dict(actor_lr=1e-3, critic_lr=1e-3, gamma=0.99, gae_lambda=0.95, clip_eps=0.2, max_grad_norm=0.5,
            reward_scale=1.0, ent_coef=0.001, outer_lr=1.0, outer_momentum=0.0, bias_lr=0.0, bias_momentum=0.0)


@functools.lru_cache(maxsize=None)
def tiny_trainer(static=TINY):
    trainer = make_trainer(make_env(tasks.get("cartpole")), static)
    return jax.jit(jax.vmap(trainer.init)), jax.jit(jax.vmap(trainer.advance)), jax.jit(jax.vmap(trainer.final))


def run(rows, seeds, static=TINY):
    init, advance, final = tiny_trainer(static)
    state = init(jnp.stack([jax.random.PRNGKey(s) for s in seeds]), HParams.stack(rows))
    evs, actors = [], []
    for _ in range(static.evals):
        state, ev = advance(state)
        evs.append(ev)
        actors.append(state.params.actor)
    return state, evs, actors, final(state)


def leaves(tree, i):
    return [np.asarray(x[i]) for x in jax.tree.leaves(tree)]


def params_digest(params) -> str:
    h = hashlib.sha256()
    for x in jax.tree.leaves(params):
        h.update(np.ascontiguousarray(np.asarray(x)).tobytes())
    return h.hexdigest()


# The trainer as it was before adv_norm and lr_schedule existed (git af453f8, 2026-12-16): two agents
# of TINY (seeds 3 and 4, BASE and BASE with actor_lr 3e-3) after its 3 segments, under the test
# suite's XLA flags (tests/conftest.py). Its parameters' SHA-256, evaluation returns and finals.
# A jax/jaxlib upgrade may change the low bits and this digest with them: regenerate it from that
# commit, never from the current trainer.
OLD_TRAINER_DIGEST = "114516e6d4fa9cde266fb1b3ea4e5a08198c986d3214d1ca77a537e456950ab5"
OLD_TRAINER_EVALS = [[16.25, 26.5], [20.25, 23.0], [17.5, 24.5]]
OLD_TRAINER_FINALS = [24.125, 28.75]
LEGACY = dataclasses.replace(TINY, adv_norm="minibatch", lr_schedule="update")


def old_rows():
    return [dict(BASE), dict(BASE, actor_lr=3e-3)]


def test_legacy_options_are_the_old_trainer_bit_for_bit():
    state, evs, _, finals = run(old_rows(), [3, 4], LEGACY)
    assert params_digest(state.params) == OLD_TRAINER_DIGEST
    assert [np.asarray(e.mean_return).tolist() for e in evs] == OLD_TRAINER_EVALS
    assert np.asarray(finals).tolist() == OLD_TRAINER_FINALS


@pytest.mark.parametrize("change", [dict(adv_norm="batch"), dict(lr_schedule="iteration"), dict(adv_norm="off")])
def test_each_trainer_option_changes_the_result(change):
    state, _, _, _ = run(old_rows(), [3, 4], dataclasses.replace(LEGACY, **change))
    assert params_digest(state.params) != OLD_TRAINER_DIGEST


def test_defaults_are_the_libraries_batch_standardisation_and_per_iteration_annealing():
    assert (TINY.adv_norm, TINY.lr_schedule) == ("batch", "iteration")
    with pytest.raises(ValueError, match="allowed: batch, minibatch, off"):
        dataclasses.replace(TINY, adv_norm="episode")


def test_lr_fraction_per_iteration_and_per_update():
    # TINY: 6 iterations of 2 epochs x 2 minibatches = 24 updates
    it = dataclasses.replace(TINY, lr_schedule="iteration")
    up = dataclasses.replace(TINY, lr_schedule="update")
    for k, u in [(0, 0), (0, 3), (1, 4), (1, 7), (5, 23)]:
        assert float(lr_fraction(it, jnp.int32(k), jnp.int32(u))) == pytest.approx(1 - k / 6)
        assert float(lr_fraction(up, jnp.int32(k), jnp.int32(u))) == pytest.approx(1 - u / 24)


def test_budget_rounding():
    assert TINY.iterations == 6 and TINY.evals == 3 and TINY.iters_per_eval == 2
    assert TINY.used_timesteps == 6 * 32
    odd = StaticConfig(64, 64, 1, 3, 10_000_000, 20, 128, 1280, 2, 8)
    assert odd.iterations == 2441 and odd.iters_per_eval == 122 and odd.used_timesteps == 20 * 122 * 4096
    assert odd.minibatch_size == 4096 // 3
    tiny = StaticConfig(64, 64, 1, 64, 100, 20, 4, 8, 1, 8)
    assert tiny.iterations == 1 and tiny.evals == 1


def test_all_methods_bit_identical_at_baseline_values_in_one_program():
    # baseline, outer-LR at sigma=1, Nesterov at (1, 0), biased init at alpha=0 (any bias momentum)
    rows = [dict(BASE), dict(BASE, outer_lr=1.0), dict(BASE, outer_lr=1.0, outer_momentum=0.0),
            dict(BASE, bias_lr=0.0, bias_momentum=0.7)]
    state, evs, _, finals = run(rows, [3, 3, 3, 3])
    ref = leaves(state.params, 0)
    for i in range(1, 4):
        assert all(np.array_equal(a, b) for a, b in zip(ref, leaves(state.params, i)))
    returns = np.stack([np.asarray(e.mean_return) for e in evs])
    assert np.all(returns == returns[:, :1])
    assert np.all(np.asarray(finals) == np.asarray(finals)[0])


@pytest.mark.parametrize(
    "outer", [dict(outer_lr=1.5), dict(outer_lr=0.7, outer_momentum=0.5), dict(bias_lr=0.5, bias_momentum=0.5)]
)
def test_non_baseline_values_change_the_result(outer):
    state, _, _, _ = run([dict(BASE), dict(BASE, **outer)], [5, 5])
    a, b = leaves(state.params, 0), leaves(state.params, 1)
    assert not all(np.array_equal(x, y) for x, y in zip(a, b))


def test_best_parameters_are_the_evaluated_ones():
    state, evs, actors, finals = run([dict(BASE, actor_lr=3e-3)] * 3, [0, 1, 2])
    returns = np.stack([np.asarray(e.mean_return) for e in evs])  # [evals, agents]
    for agent in range(3):
        best = int(np.argmax(returns[:, agent]))  # first maximum wins (strict improvement)
        assert float(state.best_return[agent]) == pytest.approx(returns[best, agent])
        kept = leaves(state.best_actor, agent)
        assert all(np.array_equal(k, e) for k, e in zip(kept, leaves(actors[best], agent)))
    assert np.all(np.isfinite(np.asarray(finals)))


def test_agent_that_never_had_a_finite_evaluation_has_no_score():
    init, advance, final = tiny_trainer()
    state = init(jnp.stack([jax.random.PRNGKey(0)] * 2), HParams.stack([dict(BASE)] * 2))
    # poison agent 1's critic: NaN losses and parameters from the first iteration, before any evaluation
    critic = jax.tree.map(lambda x: x.at[1].set(jnp.nan), state.params.critic)
    state = state._replace(params=state.params._replace(critic=critic))
    for _ in range(TINY.evals):
        state, ev = advance(state)
    finals = np.asarray(final(state))
    assert not bool(state.diverged[0]) and bool(state.diverged[1])
    assert int(state.diverged_step[0]) == -1 and int(state.diverged_step[1]) == TINY.batch_size  # after iteration 1
    assert np.isfinite(finals[0]) and np.isnan(finals[1])
    assert np.isfinite(np.asarray(ev.mean_return)[0]) and np.isnan(np.asarray(ev.mean_return)[1])


def test_late_divergence_keeps_the_best_earlier_parameters_and_their_score():
    init, advance, final = tiny_trainer()
    state = init(jnp.stack([jax.random.PRNGKey(4)] * 2), HParams.stack([dict(BASE)] * 2))
    returns = []
    for _ in range(TINY.evals - 1):
        state, ev = advance(state)
        returns.append(np.asarray(ev.mean_return))
    best_before = jax.tree.map(lambda x: np.asarray(x[1]), state.best_actor)
    # agent 1 diverges in the last segment: its actor becomes NaN before that segment's first iteration
    actor = jax.tree.map(lambda x: x.at[1].set(jnp.nan), state.params.actor)
    state = state._replace(params=state.params._replace(actor=actor))
    state, ev = advance(state)
    finals = np.asarray(final(state))
    assert bool(state.diverged[1]) and not bool(state.diverged[0])
    iteration_done = (TINY.evals - 1) * TINY.iters_per_eval + 1  # the first iteration of the last segment
    assert int(state.diverged_step[1]) == iteration_done * TINY.batch_size
    assert np.isnan(np.asarray(ev.mean_return)[1])
    assert float(state.best_return[1]) == pytest.approx(max(r[1] for r in returns))
    kept = jax.tree.map(lambda x: np.asarray(x[1]), state.best_actor)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(kept), jax.tree.leaves(best_before)))
    assert np.all(np.isfinite(finals))  # the final score is that of the best earlier parameters


def test_train_batch_results_and_checkpoint_resume(tmp_path):
    rows = [dict(BASE)] * 2
    full = train_batch("cartpole", TINY, rows, [7, 8])
    assert [a.status for a in full.agents] == ["ok", "ok"]
    assert full.total_timesteps == TINY.used_timesteps
    assert list(full.agents[0].eval_steps) == [64, 128, 192]
    path = str(tmp_path / "ckpt.npz")
    seen = []
    train_batch("cartpole", TINY, rows, [7, 8], checkpoint_path=path, on_segment=lambda p: seen.append(p.segment))
    assert seen == [1, 2, 3]
    # a second call finds the finished checkpoint and only runs the final evaluation
    seen.clear()
    resumed = train_batch("cartpole", TINY, rows, [7, 8], checkpoint_path=path, on_segment=lambda p: seen.append(p.segment))
    assert seen == []
    assert [a.final_return for a in resumed.agents] == [a.final_return for a in full.agents]
    assert [a.eval_returns for a in resumed.agents] == [a.eval_returns for a in full.agents]


@pytest.mark.slow
def test_cartpole_learns():
    t = tasks.get("cartpole")
    static = StaticConfig(16, 64, 4, 4, 200_000, 10, 16, 32, t.num_layers, t.hidden_size)
    row = dict(BASE, actor_lr=1e-3, critic_lr=1e-3, ent_coef=0.01)
    result = train_batch("cartpole", static, [row, row], [0, 1])
    finals = [a.final_return for a in result.agents]
    assert all(f is not None for f in finals)
    assert np.mean(finals) >= 400.0, finals
