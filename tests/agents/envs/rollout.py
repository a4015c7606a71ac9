"""Shared by the adapter tests: a jitted random rollout and episode-length bookkeeping."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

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


def random_rollout(env: Env, num_envs: int, steps: int, policy: Policy, record: Record,
                   first_view: Callable[[EnvStep], Any] = lambda es: es, seed: int = 0):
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
