"""gymnax adapter: MinAtar tasks and the CartPole sanity task.

gymnax 1.0.1 ``step`` returns (obs, state, reward, terminated, truncated, info) and auto-resets;
``info['final_observation']`` is the observation before the reset. Observations are flattened to
float32 vectors for the MLP (the paper's library default network for discrete tasks).
"""

from __future__ import annotations

import gymnax
from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)
import jax
import jax.numpy as jnp

from agents.envs.types import Discrete, Env, EnvStep
from studies.tasks import TaskSpec


def make(task: TaskSpec, options: dict) -> Env:
    env, params = gymnax.make(task.env_id)
    params = params.replace(max_steps_in_episode=task.time_limit)
    obs_shape = tuple(env.observation_space(params).shape)
    n = int(env.num_actions)
    flat = (int(jnp.prod(jnp.array(obs_shape))),)
    all_legal = jnp.ones((n,), dtype=bool)

    def encode(obs: jax.Array) -> jax.Array:
        return jnp.asarray(obs, jnp.float32).reshape(flat)

    def reset(key: jax.Array) -> EnvStep:
        obs, state = env.reset(key, params)
        o = encode(obs)
        false = jnp.zeros((), bool)
        return EnvStep(state, o, jnp.zeros((), jnp.float32), false, false, o, all_legal)

    def step(key: jax.Array, state, action: jax.Array) -> EnvStep:
        obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)
        return EnvStep(
            state,
            encode(obs),
            jnp.asarray(reward, jnp.float32),
            jnp.asarray(terminated, bool),
            jnp.asarray(truncated, bool) & ~jnp.asarray(terminated, bool),
            encode(info["final_observation"]),
            all_legal,
        )

    return Env(task.name, task.env_id, flat, Discrete(n), task.time_limit, reset, step, "flatten")
