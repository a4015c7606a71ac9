"""Trainer: bit-identity of the methods at baseline values, best-parameter tracking, learning."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.config import HParams, StaticConfig
from agents.envs import make_env
from agents.run import train_batch
from agents.trainer import lr_fraction, make_trainer
from studies import tasks
from studies.hparams import BASELINE_OUTER
from tests.agents import old_trainer
from tests.agents.old_trainer import case_rows, params_digest
from tests.unavailable import unavailable

TINY = StaticConfig(
    num_envs=4,
    rollout_length=8,
    num_epochs=2,
    num_minibatches=2,
    total_timesteps=4 * 8 * 6,
    num_evals=3,
    eval_episodes=4,
    final_eval_episodes=8,
    num_layers=1,
    hidden_size=8,
)
BASE = dict(
    actor_lr=1e-3,
    critic_lr=1e-3,
    gamma=0.99,
    gae_lambda=0.95,
    clip_eps=0.2,
    max_grad_norm=0.5,
    reward_scale=1.0,
    ent_coef=0.001,
    vf_coef=1.0,
    **BASELINE_OUTER,
)  # outer_lr 1, every other outer value 0 or inert


@functools.cache
def tiny_trainer(static=TINY):
    trainer = make_trainer(make_env(tasks.get("cartpole")), static)
    return (
        jax.jit(jax.vmap(trainer.init)),
        jax.jit(jax.vmap(trainer.advance)),
        jax.jit(jax.vmap(trainer.final)),
    )


def _compiled_with(f, options):
    """``f`` (vmapped) compiled ahead of time with XLA ``options``, on its first call's arguments."""
    compiled = {}

    def call(*args):
        if "f" not in compiled:
            compiled["f"] = (
                jax.jit(jax.vmap(f)).lower(*args).compile(compiler_options=dict(options))
            )
        return compiled["f"](*args)

    return call


@functools.cache
def trainer_with(static, options):
    trainer = make_trainer(make_env(tasks.get("cartpole")), static)
    return tuple(_compiled_with(f, options) for f in (trainer.init, trainer.advance, trainer.final))


def run(rows, seeds, static=TINY, options=None):
    """Train ``rows`` x ``seeds`` in one program; ``options``: XLA options of its compile (None: the suite's)."""
    init, advance, final = (
        trainer_with(static, tuple(sorted(options.items()))) if options else tiny_trainer(static)
    )
    state = init(jnp.stack([jax.random.PRNGKey(s) for s in seeds]), HParams.stack(rows))
    evs, actors = [], []
    for _ in range(static.evals):
        state, ev = advance(state)
        evs.append(ev)
        actors.append(state.params.actor)
    return state, evs, actors, final(state)


# Tests that train the same program run on one xdist worker (--dist loadgroup), where the caches
# above compile it once: TINY's (BEFORE_32 with ReLU is TINY) and BEFORE_32's, or LEGACY's.
TINY_PROGRAM = pytest.mark.xdist_group("trainer-tiny")
LEGACY_PROGRAM = pytest.mark.xdist_group("trainer-legacy")


def leaves(tree, i):
    return [np.asarray(x[i]) for x in jax.tree.leaves(tree)]


# The trainer as it was before adv_norm and lr_schedule existed (git af453f8, 2026-12-16): two agents
# of TINY (seeds 3 and 4, BASE and BASE with actor_lr 3e-3) after its 3 segments, under the test
# suite's XLA flags (tests/conftest.py), compiled as one module (ONE_MODULE): its parameters'
# SHA-256, evaluation returns and finals, as that commit gives them on this machine (the low bits
# depend on the CPU and jaxlib: tests/agents/old_trainer.py records or recomputes them).
# The network and optimizer as they were before issue 32 (SiLU, orthogonal, zero biases, an Adam per
# network): the old trainers below ran them; today's default activation is ReLU.
BEFORE_32 = dataclasses.replace(
    TINY, activation="silu", kernel_init="orthogonal", bias_init="zeros", optimizer="separate"
)
LEGACY = dataclasses.replace(BEFORE_32, adv_norm="minibatch", lr_schedule="update")


def old_rows():
    return case_rows("legacy", BASE)


@functools.cache
def old_rows_digest(static: StaticConfig) -> str:
    """The parameters' digest of ``old_rows()`` x seeds 3 and 4 trained with ``static``: each
    option test's reference arm is trained once per process."""
    state, _, _, _ = run(old_rows(), [3, 4], static)
    return params_digest(state.params)


@pytest.mark.integration
def test_legacy_options_are_the_old_trainer_bit_for_bit():
    ref = old_reference("legacy-one-module")
    state, evs, _, finals = run(old_rows(), [3, 4], LEGACY, options=old_trainer.ONE_MODULE)
    assert (params_digest(state.params),) == ref.digests
    assert tuple(tuple(np.asarray(e.mean_return).tolist()) for e in evs) == ref.evals
    assert tuple(np.asarray(finals).tolist()) == ref.finals


@pytest.mark.slow
@LEGACY_PROGRAM
@pytest.mark.parametrize(
    "change", [dict(adv_norm="batch"), dict(lr_schedule="iteration"), dict(adv_norm="off")]
)
def test_each_trainer_option_changes_the_result(change):
    assert old_rows_digest(dataclasses.replace(LEGACY, **change)) != old_rows_digest(LEGACY)


# issue 32's options: each moves the result away from the trainer as it was (vf_coef under 'separate'
# too: TINY's gradients exceed max_grad_norm 0.5, so the critic's clipping binds)
@pytest.mark.slow
@pytest.mark.parametrize(
    "change",
    [
        dict(activation="relu"),
        dict(activation="tanh"),
        dict(kernel_init="lecun_normal"),
        dict(bias_init="uniform"),
        dict(optimizer="joint"),
        dict(lr_schedule="constant"),
    ],
    ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()),
)
@TINY_PROGRAM
def test_each_network_and_optimizer_option_changes_the_result(change):
    assert old_rows_digest(dataclasses.replace(BEFORE_32, **change)) != old_rows_digest(BEFORE_32)


@pytest.mark.slow
@TINY_PROGRAM
@pytest.mark.parametrize("optimizer, max_grad_norm", [("joint", 0.5), ("separate", 1000.0)])
def test_the_value_coefficient_changes_the_result(optimizer, max_grad_norm):
    # under 'joint' through the clip over both networks; under 'separate' (where Adam is invariant to
    # the gradient's scale but for its eps, and so is a clip that binds) through Adam's eps
    static = dataclasses.replace(TINY, optimizer=optimizer)
    base = dict(BASE, max_grad_norm=max_grad_norm)
    state, _, _, _ = run([base, dict(base, vf_coef=0.3)], [3, 3], static)
    assert not all(
        np.array_equal(a, b) for a, b in zip(leaves(state.params, 0), leaves(state.params, 1))
    )


@pytest.mark.slow
def test_the_joint_optimizer_is_one_clipped_adam_over_both_networks():
    from agents.trainer import _joint_updates, _tx

    k = jax.random.split(jax.random.PRNGKey(0), 4)
    actor = {"w": jax.random.normal(k[0], (5, 3)), "b": jax.random.normal(k[1], (3,))}
    critic = {"w": jax.random.normal(k[2], (5, 1)), "b": jax.random.normal(k[3], (1,))}
    one = _tx(jnp.float32(0.5))
    both = {"actor": actor, "critic": critic}
    state, a_opt, c_opt = one.init(both), one.init(actor), one.init(critic)
    for step in range(3):  # the Adam moments and count carry over the steps
        grads = jax.tree.map(lambda x: (step + 1.0) * jnp.sin(x + step), both)  # noqa: B023
        upd, state = one.update(grads, state)
        a_upd, c_upd, a_opt, c_opt = _joint_updates(
            grads["actor"], grads["critic"], a_opt, c_opt, jnp.float32(0.5)
        )
        for ours, ref in ((a_upd, upd["actor"]), (c_upd, upd["critic"])):
            for x, y in zip(jax.tree.leaves(ours), jax.tree.leaves(ref)):
                np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-7)
    # clipping by the norm over both networks, not each network's own: the separate ones differ
    sep, _ = one.update(grads["actor"], one.init(actor))
    joint, _, _, _ = _joint_updates(
        grads["actor"], grads["critic"], one.init(actor), one.init(critic), jnp.float32(0.5)
    )
    assert not np.allclose(np.asarray(sep["w"]), np.asarray(joint["w"]))


def test_defaults_are_the_libraries_batch_standardisation_and_per_iteration_annealing():
    assert (TINY.adv_norm, TINY.lr_schedule) == ("batch", "iteration")
    # and the paper's library's network and optimizer but for the activation, which the evidence chose
    # (issue 32: benchmarks/README.md, "Breakout against gymnax-blines")
    assert (TINY.activation, TINY.kernel_init, TINY.bias_init, TINY.optimizer) == (
        "relu",
        "orthogonal",
        "zeros",
        "separate",
    )
    with pytest.raises(ValueError, match="allowed: batch, minibatch, off"):
        dataclasses.replace(TINY, adv_norm="episode")


def test_lr_fraction_per_iteration_and_per_update():
    # TINY: 6 iterations of 2 epochs x 2 minibatches = 24 updates
    it = dataclasses.replace(TINY, lr_schedule="iteration")
    up = dataclasses.replace(TINY, lr_schedule="update")
    constant = dataclasses.replace(TINY, lr_schedule="constant")
    for k, u in [(0, 0), (0, 3), (1, 4), (1, 7), (5, 23)]:
        assert float(lr_fraction(it, jnp.int32(k), jnp.int32(u))) == pytest.approx(1 - k / 6)
        assert float(lr_fraction(up, jnp.int32(k), jnp.int32(u))) == pytest.approx(1 - u / 24)
        assert float(lr_fraction(constant, jnp.int32(k), jnp.int32(u))) == 1.0


def test_budget_rounding():
    assert TINY.iterations == 6 and TINY.evals == 3 and TINY.iters_per_eval == 2
    assert TINY.used_timesteps == 6 * 32
    odd = StaticConfig(64, 64, 1, 3, 10_000_000, 20, 128, 1280, 2, 8)
    assert (
        odd.iterations == 2441
        and odd.iters_per_eval == 122
        and odd.used_timesteps == 20 * 122 * 4096
    )
    assert odd.minibatch_size == 4096 // 3
    tiny = StaticConfig(64, 64, 1, 64, 100, 20, 4, 8, 1, 8)
    assert tiny.iterations == 1 and tiny.evals == 1


@pytest.mark.slow
@TINY_PROGRAM
def test_all_methods_bit_identical_at_baseline_values_in_one_program():
    # baseline, outer-LR at sigma=1, Nesterov at (1, 0), biased init at alpha=0 (any bias momentum);
    # the adaptive rates at 0 with other decays; the outer optimizer's reset every step
    rows = [
        dict(BASE),
        dict(BASE, outer_lr=1.0),
        dict(BASE, outer_lr=1.0, outer_momentum=0.0),
        dict(BASE, bias_lr=0.0, bias_momentum=0.7),
        dict(BASE, adam_lr=0.0, adam_b1=0.3, adam_b2=0.5, rmsprop_lr=0.0, rmsprop_decay=0.2),
        dict(BASE, outer_reset_every=1),
    ]
    state, evs, _, finals = run(rows, [3] * len(rows))
    ref = leaves(state.params, 0)
    for i in range(1, len(rows)):
        assert all(np.array_equal(a, b) for a, b in zip(ref, leaves(state.params, i)))
    returns = np.stack([np.asarray(e.mean_return) for e in evs])
    assert np.all(returns == returns[:, :1])
    assert np.all(np.asarray(finals) == np.asarray(finals)[0])


# The four methods as this trainer ran them before the adaptive outer optimizers (git 7ccd3b6): TINY
# with the network of then (BEFORE_32), rows baseline, outer-LR 1.5, outer-Nesterov (0.7, 0.5), biased init (0.5, 0.5), seeds 5-8 in one
# program, after its 3 segments: each agent's parameters' SHA-256, the evaluation returns and the
# finals, as that commit gives them on this machine (tests/agents/old_trainer.py), under the test
# suite's flags as one module (ONE_MODULE) and at XLA's default level (agents.run's level 'default',
# how the platform trains unless a program is short), where the bits hold whatever the module split.
@pytest.mark.integration
@pytest.mark.parametrize(
    "case", ["outer-one-module", "outer-default"], ids=["level-0-one-module", "default-level"]
)
def test_the_paper_methods_are_the_trainer_before_the_adaptive_optimizers_bit_for_bit(case):
    ref = old_reference(case)
    c = old_trainer.CASES[case]
    state, evs, _, finals = run(
        case_rows(c.rows, BASE), list(c.seeds), BEFORE_32, options=c.options
    )
    assert (
        tuple(params_digest(jax.tree.map(lambda x: x[i], state.params)) for i in range(4))  # noqa: B023
        == ref.digests
    )
    assert tuple(tuple(np.asarray(e.mean_return).tolist()) for e in evs) == ref.evals
    assert tuple(np.asarray(finals).tolist()) == ref.finals


def old_reference(case: str) -> old_trainer.Reference:
    """The old commit's output for ``case`` on this machine; in a clone without that commit and no
    recorded reference for this machine, a skip with the reason (a failure under CI)."""
    try:
        return old_trainer.reference(case)
    except LookupError as e:
        unavailable(str(e))


@pytest.mark.slow
@TINY_PROGRAM
@pytest.mark.parametrize(
    "outer",
    [
        dict(outer_lr=1.5),
        dict(outer_lr=0.7, outer_momentum=0.5),
        dict(bias_lr=0.5, bias_momentum=0.5),
        dict(outer_lr=0.0, adam_lr=1e-3),
        dict(outer_lr=0.0, rmsprop_lr=1e-3),
    ],
)
def test_non_baseline_values_change_the_result(outer):
    state, _, _, _ = run([dict(BASE), dict(BASE, **outer)], [5, 5])
    a, b = leaves(state.params, 0), leaves(state.params, 1)
    assert not all(np.array_equal(x, y) for x, y in zip(a, b))


@pytest.mark.slow
@TINY_PROGRAM
def test_the_outer_reset_changes_the_methods_with_buffers():
    nesterov, adam = (
        dict(BASE, outer_lr=0.7, outer_momentum=0.5),
        dict(BASE, outer_lr=0.0, adam_lr=1e-3),
    )
    rows = [nesterov, dict(nesterov, outer_reset_every=2), adam, dict(adam, outer_reset_every=2)]
    state, _, _, _ = run(rows, [5] * 4)
    for kept, reset in ((0, 1), (2, 3)):
        assert not all(
            np.array_equal(x, y)
            for x, y in zip(leaves(state.params, kept), leaves(state.params, reset))
        )
    # TINY trains 6 iterations: reset after the 2nd, 4th and 6th, so the buffers are fresh again
    assert np.asarray(state.outer.adam[0].count).tolist() == [6, 0, 6, 0]
    assert int(np.asarray(state.outer.steps)[1]) == 6


@pytest.mark.slow
@TINY_PROGRAM
def test_best_parameters_are_the_evaluated_ones():
    state, evs, actors, finals = run([dict(BASE, actor_lr=3e-3)] * 3, [0, 1, 2])
    returns = np.stack([np.asarray(e.mean_return) for e in evs])  # [evals, agents]
    for agent in range(3):
        best = int(np.argmax(returns[:, agent]))  # first maximum wins (strict improvement)
        assert float(state.best_return[agent]) == pytest.approx(returns[best, agent])
        kept = leaves(state.best_actor, agent)
        assert all(np.array_equal(k, e) for k, e in zip(kept, leaves(actors[best], agent)))
    assert np.all(np.isfinite(np.asarray(finals)))


@pytest.mark.slow
@TINY_PROGRAM
def test_agent_that_never_had_a_finite_evaluation_has_no_score():
    init, advance, final = tiny_trainer(TINY)
    state = init(jnp.stack([jax.random.PRNGKey(0)] * 2), HParams.stack([dict(BASE)] * 2))
    # poison agent 1's critic: NaN losses and parameters from the first iteration, before any evaluation
    critic = jax.tree.map(lambda x: x.at[1].set(jnp.nan), state.params.critic)
    state = state._replace(params=state.params._replace(critic=critic))
    for _ in range(TINY.evals):
        state, ev = advance(state)
    finals = np.asarray(final(state))
    assert not bool(state.diverged[0]) and bool(state.diverged[1])
    assert (
        int(state.diverged_step[0]) == -1 and int(state.diverged_step[1]) == TINY.batch_size
    )  # after iteration 1
    assert np.isfinite(finals[0]) and np.isnan(finals[1])
    assert np.isfinite(np.asarray(ev.mean_return)[0]) and np.isnan(np.asarray(ev.mean_return)[1])


@pytest.mark.slow
@TINY_PROGRAM
def test_late_divergence_keeps_the_best_earlier_parameters_and_their_score():
    init, advance, final = tiny_trainer(TINY)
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
    iteration_done = (
        TINY.evals - 1
    ) * TINY.iters_per_eval + 1  # the first iteration of the last segment
    assert int(state.diverged_step[1]) == iteration_done * TINY.batch_size
    assert np.isnan(np.asarray(ev.mean_return)[1])
    assert float(state.best_return[1]) == pytest.approx(max(r[1] for r in returns))
    kept = jax.tree.map(lambda x: np.asarray(x[1]), state.best_actor)
    assert all(
        np.array_equal(a, b) for a, b in zip(jax.tree.leaves(kept), jax.tree.leaves(best_before))
    )
    assert np.all(np.isfinite(finals))  # the final score is that of the best earlier parameters


@pytest.mark.slow
def test_train_batch_results_and_checkpoint_resume(tmp_path):
    rows = [dict(BASE)] * 2
    full = train_batch("cartpole", TINY, rows, [7, 8])
    assert [a.status for a in full.agents] == ["ok", "ok"]
    assert full.total_timesteps == TINY.used_timesteps
    assert list(full.agents[0].eval_steps) == [64, 128, 192]
    path = str(tmp_path / "ckpt.npz")
    seen = []
    train_batch(
        "cartpole",
        TINY,
        rows,
        [7, 8],
        checkpoint_path=path,
        on_segment=lambda p: seen.append(p.segment),
    )
    assert seen == [1, 2, 3]
    # a second call finds the finished checkpoint and only runs the final evaluation
    seen.clear()
    resumed = train_batch(
        "cartpole",
        TINY,
        rows,
        [7, 8],
        checkpoint_path=path,
        on_segment=lambda p: seen.append(p.segment),
    )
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


@pytest.mark.slow
def test_the_adaptive_outer_optimizers_learn_cartpole_at_the_quick_preset():
    # their registry defaults (lr 5e-3; at 1e-3 neither reaches 400 in this budget), both methods in one program
    from sweeper.config import resolve
    from sweeper.execution import runner

    configs = [
        resolve("cartpole", m, "quick") for m in ("outer-adam", "outer-rmsprop") for _ in range(2)
    ]
    assert [c.values["outer_lr"] for c in configs] == [
        0.0
    ] * 4  # no SGD step: the normalised step alone
    result = runner.train(configs, [0, 1, 0, 1])
    finals = np.array([a.final_return for a in result.agents], dtype=float).reshape(2, 2)
    assert np.all(finals.mean(axis=1) >= 400.0), finals


# The evaluation steps its episodes with the adapters' ``episode_step`` (no auto-reset: an episode's
# return stops counting at its end). A gymnax and a Jumanji adapter, at a short time limit that some
# episodes reach and others end before: the returns of the auto-resetting ``step``, bit for bit.
# Brax's episode_step is checked against its step in tests/agents/envs/test_brax_env.py.
@pytest.mark.slow
@pytest.mark.parametrize("task, time_limit", [("cartpole", 40), ("maze", 30)])
def test_the_evaluation_returns_are_those_of_the_auto_resetting_step(task, time_limit):
    from tests.agents.envs.rollout import env_for

    env = env_for(task, time_limit)
    assert env.episode_step is not None
    static = dataclasses.replace(TINY, eval_episodes=16)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in (3, 4)])
    hp = HParams.stack([BASE, BASE])

    def returns(e):
        tr = make_trainer(e, static)
        actor = jax.jit(jax.vmap(tr.init))(keys, hp).params.actor
        return np.asarray(jax.jit(jax.vmap(tr.evaluate_interval))(actor, keys))

    with_reset = returns(dataclasses.replace(env, episode_step=None))
    assert np.all(np.isfinite(with_reset)) and np.all(with_reset != 0)
    np.testing.assert_array_equal(returns(env).view(np.uint32), with_reset.view(np.uint32))
