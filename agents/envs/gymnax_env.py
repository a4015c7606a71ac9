"""gymnax adapter: MinAtar tasks and the CartPole sanity task.

gymnax 1.0.1 ``step`` returns (obs, state, reward, terminated, truncated, info) and auto-resets;
``info['final_observation']`` is the observation before the reset. Observations are flattened to
float32 vectors for the MLP (the paper's library default network for discrete tasks).
"""

from __future__ import annotations

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp

from agents.envs.bare_packages import import_module
from agents.envs.types import Discrete, Env, EnvStep
from studies.tasks import TaskSpec

# gymnax's environment classes of the tasks (what ``gymnax.make`` maps their ids to), imported
# without gymnax's package __init__, which imports matplotlib, seaborn and pandas (seconds per process)
CLASSES = {
    "CartPole-v1": ("classic_control.cartpole", "CartPole"),
    "Asterix-MinAtar": ("minatar.asterix", "MinAsterix"),
    "Breakout-MinAtar": ("minatar.breakout", "MinBreakout"),
    "Freeway-MinAtar": ("minatar.freeway", "MinFreeway"),
    "SpaceInvaders-MinAtar": ("minatar.space_invaders", "MinSpaceInvaders"),
}


def environment_class(env_id: str) -> type:
    """gymnax's class for ``env_id`` (one of ``CLASSES``)."""
    try:
        module, name = CLASSES[env_id]
    except KeyError:
        raise ValueError(
            f"gymnax environment {env_id!r} is not supported; allowed: {', '.join(CLASSES)}"
        ) from None
    return getattr(
        import_module(f"gymnax.environments.{module}", ("gymnax", "gymnax.environments")), name
    )


def make(task: TaskSpec, options: dict) -> Env:
    env = environment_class(task.env_id)()
    params = env.default_params.replace(max_steps_in_episode=task.time_limit)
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
