"""gymnax adapter (CartPole sanity task, MinAtar): spaces, shapes, truncation, auto-reset."""

from __future__ import annotations

from functools import cache

import jax
import numpy as np
import pytest

from agents.envs import Discrete
from tests.agents.envs.rollout import check_step_arrays, env_for, episode_lengths, random_rollout

# on one xdist worker (--dist loadgroup), where the rollouts cached below are compiled once
pytestmark = pytest.mark.xdist_group("gymnax-rollouts")


@cache
def _rollout(name: str, num_envs: int, steps: int, time_limit: int | None = None):
    """Uniform random actions; traj stacked [steps, num_envs, ...]: obs acted on, EnvStep returned."""
    env = env_for(name, time_limit)
    first, traj = random_rollout(
        env,
        num_envs,
        steps,
        policy=lambda k, es: jax.random.randint(k, (num_envs,), 0, env.num_actions),
        record=lambda es, a, keys, nxt: {"obs": es.obs, "nxt": nxt._replace(state=())},
        first_view=lambda es: es._replace(state=()),
    )
    return env, first, traj


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,obs_dim,n,limit", [("cartpole", 4, 2, 500), ("breakout", 400, 3, 1000)]
)
def test_spaces_shapes_and_dtypes(name, obs_dim, n, limit):
    env, first, traj = _rollout(name, 4, 30)
    assert env.obs_shape == (obs_dim,)
    assert env.action_space == Discrete(n)
    assert env.time_limit == limit and env.encoder == "flatten"
    nxt = traj["nxt"]
    check_step_arrays(first, nxt, 30, 4, obs_dim, n)
    assert nxt.action_mask.all()


@pytest.mark.slow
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


@pytest.mark.slow
def test_cartpole_terminates_when_the_pole_falls():
    _, _, traj = _rollout("cartpole", 8, 100)
    nxt = traj["nxt"]
    lengths = episode_lengths(nxt.terminated, nxt.truncated)
    assert nxt.terminated.sum() >= 8 and not nxt.truncated.any()
    assert not (nxt.terminated & nxt.truncated).any()
    terminal = nxt.next_obs[nxt.terminated]  # x beyond 2.4 or angle beyond 12 degrees
    assert ((np.abs(terminal[:, 0]) > 2.4) | (np.abs(terminal[:, 2]) > 12 * np.pi / 180)).all()
    assert (lengths[nxt.terminated] < 500).all()
