"""gymnax adapter: MinAtar tasks, the CartPole sanity task and registered gymnax-style envs.

gymnax 1.0.1 ``step`` returns (obs, state, reward, terminated, truncated, info) and auto-resets;
``info['final_observation']`` is the observation before the reset. Observations are flattened to
float32 vectors for the MLP (the paper's library default network for discrete tasks). A registered
env (``make``'s ``own``) is any object with gymnax's ``default_params``, ``reset``, ``step`` and
``observation_space`` / ``action_space`` (a discrete space, or a box of uniform bounds).
"""

from __future__ import annotations

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp

from agents.envs.bare_packages import import_module
from agents.envs.types import ActionSpace, Box, Discrete, Env, EnvStep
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


REQUIRED = ("default_params", "reset", "step", "observation_space", "action_space")


def _params(env, task: TaskSpec):
    """The env's default params with the task's time limit (gymnax's ``max_steps_in_episode``,
    which its ``step`` reports as ``truncated``)."""
    params = env.default_params
    if not (hasattr(params, "replace") and hasattr(params, "max_steps_in_episode")):
        raise ValueError(
            f"task {task.name}: its env's default_params have no max_steps_in_episode; a "
            "gymnax-style env's params derive from gymnax's EnvParams (the time limit)"
        )
    return params.replace(max_steps_in_episode=task.time_limit)


def _action_space(env, params, name: str) -> ActionSpace:
    """gymnax's action space as this platform's: ``Discrete(n)``, or a ``Box`` of one shape
    ``(D,)`` and the same bounds for every value."""
    space = env.action_space(params)
    if hasattr(space, "n"):
        return Discrete(int(space.n))
    shape = tuple(getattr(space, "shape", ()) or ())
    low, high = (jnp.asarray(getattr(space, b, jnp.nan)) for b in ("low", "high"))
    if len(shape) == 1 and bool(jnp.all(low == low.min())) and bool(jnp.all(high == high.max())):
        return Box(int(shape[0]), float(low.min()), float(high.max()))
    raise ValueError(
        f"task {name}: action space {space!r} is not supported; allowed: a discrete space (n), "
        "or a box of shape (D,) with the same low and high for every value"
    )


def make(task: TaskSpec, options: dict, own: object | None = None) -> Env:
    """The gymnax env of ``task.env_id``, or ``own`` (a registered task's env object)."""
    if own is None:
        env = environment_class(task.env_id)()
    else:
        missing = [a for a in REQUIRED if not hasattr(own, a)]
        if missing:
            raise ValueError(
                f"task {task.name}: its factory's env is not gymnax-style (no {', '.join(missing)}); "
                f"a gymnax-style env has {', '.join(REQUIRED)}"
            )
        env = own
    params = _params(env, task)
    obs_shape = tuple(env.observation_space(params).shape)
    action = (
        Discrete(int(env.num_actions)) if own is None else _action_space(env, params, task.name)
    )
    n = action.n if isinstance(action, Discrete) else 1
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

    def episode_step(key: jax.Array, state, action: jax.Array) -> EnvStep:
        key_step, _ = jax.random.split(key)  # gymnax's step: the same key for the transition
        obs, state, reward, terminated, _ = env.step_env(key_step, state, action, params)
        terminated = jnp.asarray(terminated, bool)
        truncated = jnp.asarray(env.is_truncated(state, params), bool) & ~terminated
        o = encode(obs)
        return EnvStep(
            state, o, jnp.asarray(reward, jnp.float32), terminated, truncated, o, all_legal
        )

    return Env(
        task.name,
        task.env_id,
        flat,
        action,
        task.time_limit,
        reset,
        step,
        "flatten",
        episode_step=episode_step if _steps_as_gymnax(env) else None,
    )


def _steps_as_gymnax(env: object) -> bool:
    """Whether ``env.step`` is gymnax's own (``step_env``, ``is_truncated``, then the auto-reset), so
    that ``step_env`` and ``is_truncated`` are its step without the reset."""
    base = import_module("gymnax.environments.environment", ("gymnax", "gymnax.environments"))
    return getattr(type(env), "step", None) is base.Environment.step
