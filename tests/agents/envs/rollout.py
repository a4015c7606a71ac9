"""Shared by the adapter tests: a jitted random rollout and episode-length bookkeeping."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from agents.envs import Env, EnvStep, make_env
from studies.tasks import TASKS

# policy(key, env_step) -> actions [num_envs, ...] for the batched EnvStep acted on.
Policy = Callable[[jax.Array, EnvStep], jax.Array]
# record(env_step, actions, step_keys, next_env_step) -> the pytree stored for the step.
Record = Callable[[EnvStep, jax.Array, jax.Array, EnvStep], Any]


def env_for(name: str, time_limit: int | None = None, options: dict | None = None) -> Env:
    """The adapter of task ``name``, with its time limit replaced when ``time_limit`` is given."""
    task = TASKS[name]
    if time_limit is not None:
        task = dataclasses.replace(task, time_limit=time_limit)
    return make_env(task, options or {})


def random_rollout(
    env: Env,
    num_envs: int,
    steps: int,
    policy: Policy,
    record: Record,
    first_view: Callable[[EnvStep], Any] = lambda es: es,
    seed: int = 0,
):
    """Run ``policy`` for ``steps`` steps of ``num_envs`` environments under jit + vmap + scan.

    Returns (first_view(first EnvStep), traj) on the host, traj = ``record``'s pytree stacked
    [steps, num_envs, ...].
    """

    def run(key):
        key, reset_key = jax.random.split(key)
        first = jax.vmap(env.reset)(jax.random.split(reset_key, num_envs))

        def body(carry, _):
            es, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            action = policy(k_act, es)
            step_keys = jax.random.split(k_env, num_envs)
            nxt = jax.vmap(env.step)(step_keys, es.state, action)
            return (nxt, key), record(es, action, step_keys, nxt)

        _, traj = jax.lax.scan(body, (first, key), None, steps)
        return first_view(first), traj

    first, traj = jax.jit(run)(jax.random.PRNGKey(seed))
    return jax.device_get(first), jax.device_get(traj)


def episode_lengths(terminated: np.ndarray, truncated: np.ndarray) -> np.ndarray:
    """[T, N] length of the episode so far after each step (counting the step itself)."""
    lengths = np.zeros(terminated.shape, int)
    current = np.zeros(terminated.shape[1], int)
    for t in range(terminated.shape[0]):
        current = current + 1
        lengths[t] = current
        current = np.where(terminated[t] | truncated[t], 0, current)
    return lengths


def check_step_arrays(
    first: EnvStep, nxt: EnvStep, steps: int, num_envs: int, obs_dim: int, mask_dim: int
) -> None:
    """Shapes and dtypes every adapter shares: the reset EnvStep ``first`` (batched [num_envs])
    and the stacked step outputs ``nxt`` ([steps, num_envs, ...]); finite observations."""
    for o in (first.obs, first.next_obs):
        assert o.shape == (num_envs, obs_dim) and o.dtype == np.float32 and np.isfinite(o).all()
    np.testing.assert_array_equal(first.obs, first.next_obs)
    assert first.reward.shape == (num_envs,) and first.reward.dtype == np.float32
    assert not first.reward.any() and not first.terminated.any() and not first.truncated.any()
    assert first.action_mask.shape == (num_envs, mask_dim)
    for o in (nxt.obs, nxt.next_obs):
        assert o.shape == (steps, num_envs, obs_dim) and o.dtype == np.float32
        assert np.isfinite(o).all()
    assert nxt.reward.shape == (steps, num_envs) and nxt.reward.dtype == np.float32
    for flag in (nxt.terminated, nxt.truncated):
        assert flag.shape == (steps, num_envs) and flag.dtype == np.bool_
    assert nxt.action_mask.shape == (steps, num_envs, mask_dim)


def check_time_limit(terminated: np.ndarray, truncated: np.ndarray, limit: int) -> np.ndarray:
    """Episode ends are either terminations or truncations, never both, and an episode is
    truncated exactly when it reaches ``limit`` steps without terminating. Returns the
    [T, N] episode lengths (:func:`episode_lengths`)."""
    lengths = episode_lengths(terminated, truncated)
    assert not (terminated & truncated).any()
    assert lengths.max() <= limit
    np.testing.assert_array_equal(truncated, (lengths == limit) & ~terminated)
    return lengths
