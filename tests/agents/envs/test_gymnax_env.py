"""gymnax adapter (CartPole sanity task, MinAtar): spaces, shapes, truncation, auto-reset."""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import jax
import numpy as np
import pytest

from agents.envs import Discrete, make_env
from studies.tasks import TASKS


@lru_cache(maxsize=None)
def _rollout(name: str, num_envs: int, steps: int, time_limit: int | None = None):
    """Uniform random actions under jit + vmap + scan; traj stacked [steps, num_envs, ...]."""
    task = TASKS[name]
    if time_limit is not None:
        task = dataclasses.replace(task, time_limit=time_limit)
    env = make_env(task)

    def run(key):
        key, reset_key = jax.random.split(key)
        first = jax.vmap(env.reset)(jax.random.split(reset_key, num_envs))

        def body(carry, _):
            es, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            action = jax.random.randint(k_act, (num_envs,), 0, env.num_actions)
            nxt = jax.vmap(env.step)(jax.random.split(k_env, num_envs), es.state, action)
            return (nxt, key), {"obs": es.obs, "nxt": nxt._replace(state=())}

        _, traj = jax.lax.scan(body, (first, key), None, steps)
        return first._replace(state=()), traj

    first, traj = jax.jit(run)(jax.random.PRNGKey(0))
    return env, jax.device_get(first), jax.device_get(traj)


def _episode_lengths(terminated: np.ndarray, truncated: np.ndarray) -> np.ndarray:
    lengths = np.zeros(terminated.shape, int)
    current = np.zeros(terminated.shape[1], int)
    for t in range(terminated.shape[0]):
        current = current + 1
        lengths[t] = current
        current = np.where(terminated[t] | truncated[t], 0, current)
    return lengths


@pytest.mark.parametrize("name,obs_dim,n,limit", [("cartpole", 4, 2, 500),
                                                  ("breakout", 400, 3, 1000)])
def test_spaces_shapes_and_dtypes(name, obs_dim, n, limit):
    env, first, traj = _rollout(name, 4, 30)
    assert env.obs_shape == (obs_dim,)
    assert env.action_space == Discrete(n)
    assert env.time_limit == limit and env.encoder == "flatten"
    for o in (first.obs, first.next_obs):
        assert o.shape == (4, obs_dim) and o.dtype == np.float32 and np.isfinite(o).all()
    np.testing.assert_array_equal(first.obs, first.next_obs)
    assert first.reward.shape == (4,) and first.reward.dtype == np.float32
    assert not first.reward.any() and not first.terminated.any() and not first.truncated.any()
    nxt = traj["nxt"]
    for o in (nxt.obs, nxt.next_obs):
        assert o.shape == (30, 4, obs_dim) and o.dtype == np.float32 and np.isfinite(o).all()
    assert nxt.reward.shape == (30, 4) and nxt.reward.dtype == np.float32
    for flag in (nxt.terminated, nxt.truncated):
        assert flag.shape == (30, 4) and flag.dtype == np.bool_
    assert nxt.action_mask.shape == (30, 4, n) and nxt.action_mask.all()


def test_cartpole_truncates_at_step_5():
    _, _, traj = _rollout("cartpole", 8, 12, time_limit=5)
    nxt = traj["nxt"]
    assert not nxt.terminated.any()  # a pole cannot fall in 5 steps
    expected = np.zeros((12, 8), bool)
    expected[[4, 9]] = True  # steps 5 and 10
    np.testing.assert_array_equal(nxt.truncated, expected)
    done = nxt.truncated
    np.testing.assert_array_equal(nxt.obs[~done], nxt.next_obs[~done])
    assert (nxt.obs[done] != nxt.next_obs[done]).all(-1).all()  # a fresh start
    assert (np.abs(nxt.obs[done]) <= 0.05).all()  # CartPole starts uniform in [-0.05, 0.05]
    np.testing.assert_array_equal(traj["obs"][1:], nxt.obs[:-1])


def test_cartpole_terminates_when_the_pole_falls():
    _, _, traj = _rollout("cartpole", 8, 100)
    nxt = traj["nxt"]
    lengths = _episode_lengths(nxt.terminated, nxt.truncated)
    assert nxt.terminated.sum() >= 8 and not nxt.truncated.any()
    assert not (nxt.terminated & nxt.truncated).any()
    terminal = nxt.next_obs[nxt.terminated]  # x beyond 2.4 or angle beyond 12 degrees
    assert ((np.abs(terminal[:, 0]) > 2.4) | (np.abs(terminal[:, 2]) > 12 * np.pi / 180)).all()
    assert (lengths[nxt.terminated] < 500).all()
