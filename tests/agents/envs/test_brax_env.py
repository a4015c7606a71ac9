"""Brax adapter: spaces, shapes, truncation vs termination, auto-reset with fresh initial states.

Brax programs take 10-20 s to compile on 2 CPU cores, so each task compiles one rollout and the
tests share it.
"""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.envs import Box, make_env
from studies.tasks import SHAPES, TASKS
from tests.agents.envs.rollout import check_step_arrays, check_time_limit, env_for, random_rollout

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

HOPPER_LIMIT = 60
# the hopper tests share one compiled rollout (``_hopper``): on one xdist worker, compiled once
HOPPER_GROUP = pytest.mark.xdist_group("brax-hopper-rollout")


@cache
def _rollout(name: str, num_envs: int, steps: int, time_limit: int | None = None):
    """Uniform random actions in [-1, 1].

    Returns (env, first EnvStep, traj) with traj stacked [steps, num_envs, ...]: the step keys,
    the observation, state and action acted on, and the EnvStep the step returned (its state
    replaced by the adapter's step counter).
    """
    env = env_for(name, time_limit)
    dim = env.action_space.dim
    first, traj = random_rollout(
        env,
        num_envs,
        steps,
        policy=lambda k, es: jax.random.uniform(k, (num_envs, dim), jnp.float32, -1.0, 1.0),
        record=lambda es, a, keys, nxt: {
            "keys": keys,
            "obs": es.obs,
            "state": es.state,
            "action": a,
            "nxt": nxt._replace(state=nxt.state.t),
        },
        first_view=lambda es: es._replace(state=es.state.t),
    )
    return env, first, traj


def _check_shapes(env, first, traj, obs_dim, act_dim, steps, num_envs):
    assert env.obs_shape == (obs_dim,)
    assert env.action_space == Box(act_dim, -1.0, 1.0)
    assert env.num_actions == 1
    nxt = traj["nxt"]
    check_step_arrays(first, nxt, steps, num_envs, obs_dim, 1)
    assert first.action_mask.all() and nxt.action_mask.all()
    assert np.isfinite(nxt.reward).all() and (nxt.reward != 0).any()


def _hopper():
    return _rollout("hopper", 8, 150, HOPPER_LIMIT)


@HOPPER_GROUP
def test_hopper_shapes_and_dtypes():
    env, first, traj = _hopper()
    _check_shapes(env, first, traj, 11, 3, 150, 8)
    assert env.time_limit == HOPPER_LIMIT and env.encoder == "flatten"
    assert make_env(TASKS["hopper"]).time_limit == 1000


# humanoid is humanoidstandup's body and physics (the same MJCF; brax's reward and termination
# differ): stepping it too cost about 2 minutes of one core's compilation. Its construction and
# shapes are checked in tests/studies/test_tasks.py.
@pytest.mark.parametrize("name", ["ant", "halfcheetah", "humanoidstandup", "walker2d"])
def test_other_brax_tasks_step_with_their_shapes(name):
    """The Brax tasks that ``tests/sweeper/commands/test_every_task_trains.py`` does not train: the trainer's path
    is hopper's; what differs is the physics, stepped here."""
    env, first, traj = _rollout(name, 2, 3)
    shape = SHAPES[name]
    _check_shapes(
        env, first, traj, shape.obs_shape[0], int(shape.action.split("(")[1].split(",")[0]), 3, 2
    )
    assert env.time_limit == 1000


@HOPPER_GROUP
def test_hopper_truncates_at_time_limit_and_terminates_when_unhealthy():
    _, _, traj = _hopper()
    nxt = traj["nxt"]
    term, trunc = nxt.terminated, nxt.truncated
    lengths = check_time_limit(term, trunc, HOPPER_LIMIT)
    assert trunc.sum() >= 8 and term.any()  # both kinds of episode end happen
    np.testing.assert_array_equal(nxt.state, np.where(term | trunc, 0, lengths))

    # Hopper terminates when unhealthy: in the terminal observation (next_obs) the torso height
    # obs[0] <= 0.7, or the angle |obs[1]| >= 0.2, or a joint angle (obs[2:5]) or velocity
    # (obs[5:], clipped to +-10 in the observation) is out of range.
    def unhealthy(o):
        return (
            (o[:, 0] <= 0.7)
            | (np.abs(o[:, 1]) >= 0.2)
            | (np.abs(o[:, 2:5]) >= 100).any(-1)
            | (np.abs(o[:, 5:]) >= 10).any(-1)
        )

    assert unhealthy(nxt.next_obs[term]).all()
    assert not unhealthy(nxt.next_obs[~term]).any()


@HOPPER_GROUP
def test_hopper_auto_reset_starts_fresh_episodes():
    env, first, traj = _hopper()
    nxt = traj["nxt"]
    done = nxt.terminated | nxt.truncated
    np.testing.assert_array_equal(nxt.obs[~done], nxt.next_obs[~done])
    assert (nxt.obs[done] != nxt.next_obs[done]).any(-1).all()
    np.testing.assert_array_equal(traj["obs"][1:], nxt.obs[:-1])
    # The new episode is env.reset with the step's key: a fresh random start every episode,
    # not the env's first start replayed.
    expected = jax.jit(jax.vmap(env.reset))(jnp.asarray(traj["keys"][done])).obs
    np.testing.assert_allclose(nxt.obs[done], np.asarray(expected), rtol=1e-6, atol=1e-6)
    env_index = np.nonzero(done)[1]
    assert (nxt.obs[done] != first.obs[env_index]).any(-1).all()


@HOPPER_GROUP
def test_termination_on_the_time_limit_step_is_not_a_truncation():
    env, _, traj = _hopper()
    nxt = traj["nxt"]
    i, j = map(int, np.argwhere(nxt.terminated)[0])
    state = jax.tree.map(lambda x: jnp.asarray(x[i, j]), traj["state"])
    assert int(state.t) < HOPPER_LIMIT - 1  # it terminated before the limit in the rollout
    state = state._replace(t=jnp.int32(HOPPER_LIMIT - 1))  # now the same step is the last one
    key, action = jnp.asarray(traj["keys"][i, j]), jnp.asarray(traj["action"][i, j])
    out = jax.jit(env.step)(key, state, action)
    assert bool(out.terminated) and not bool(out.truncated)
    np.testing.assert_allclose(out.next_obs, nxt.next_obs[i, j], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out.obs, nxt.obs[i, j], rtol=1e-6, atol=1e-6)
    assert int(out.state.t) == 0


@HOPPER_GROUP
def test_the_episode_step_is_the_step_without_its_auto_reset():
    """``episode_step`` (the evaluation's) replayed on the rollout's keys, states and actions: the
    step's reward, flags and reached observation everywhere, its state where the episode goes on
    (to float rounding: one step compiled alone is not the scan's step bit for bit)."""
    env, _, traj = _hopper()
    flat = jax.tree.map(lambda x: x.reshape((-1, *x.shape[2:])), traj)  # [steps * envs, ...]
    out = jax.device_get(
        jax.jit(jax.vmap(env.episode_step))(flat["keys"], flat["state"], flat["action"])
    )
    nxt = flat["nxt"]
    np.testing.assert_array_equal(out.terminated, nxt.terminated)
    np.testing.assert_array_equal(out.truncated, nxt.truncated)
    np.testing.assert_allclose(out.reward, nxt.reward, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out.next_obs, nxt.next_obs, rtol=1e-5, atol=1e-5)
    going_on = ~(nxt.terminated | nxt.truncated)
    assert going_on.any() and (~going_on).any()
    np.testing.assert_allclose(out.obs[going_on], nxt.obs[going_on], rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(out.state.t, nxt.state)  # the step counter


def test_unknown_backend_raises_naming_the_allowed_ones():
    with pytest.raises(ValueError, match="spring, generalized, positional, mjx"):
        make_env(TASKS["hopper"], {"backend": "bullet"})
