"""Brax adapter: the six continuous-control tasks (ant, halfcheetah, hopper, humanoid,
humanoidstandup, walker2d), and a registered task's Brax-style env (``make``'s ``own``: ``REQUIRED``).
Built with ``brax.envs.get_environment(task.env_id, backend=...)`` (only the envs: ``brax.training``
does not work with this JAX). ``spring``, the paper's library's backend, is the default;
``options['backend']`` may also be ``generalized``, ``positional`` or ``mjx``.
- Actions: ``Box(env.action_size, -1, 1)``, float32, passed unchanged (the tanh head bounds them).
- Observations: brax's flat float32 vector ``[env.observation_size]`` (encoder ``flatten``).
- ``terminated`` is brax's ``done``; halfcheetah and humanoidstandup never terminate.
- ``truncated``: the adapter counts steps (``BraxState.t``) and truncates at ``task.time_limit``
  (1000) unless that step also terminated. Non-finite physics is left for the trainer to detect.
- Auto-reset: an ended episode restarts from ``env.reset(key)`` with the step's key, so every
  episode has its own initial state; under ``vmap`` the reset runs every step and is selected with
  ``jnp.where``. Why not brax's ``AutoResetWrapper``: docs/decisions/agents.md, "agents/envs/brax_env.py".
"""

from __future__ import annotations

from typing import Any, NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp

from agents import _quiet
from agents.envs.types import Box, Env, EnvStep
from studies.tasks import TaskSpec

BACKENDS: tuple[str, ...] = ("spring", "generalized", "positional", "mjx")


class BraxState(NamedTuple):
    """Adapter state: the brax ``State`` and the step count of the current episode."""

    inner: Any
    t: jax.Array


def _select(done: jax.Array, fresh, old):
    """``fresh`` where ``done`` else ``old``, leaf by leaf, keeping ``fresh``'s dtypes."""
    return jax.tree.map(lambda f, o: jnp.where(done, f, o).astype(f.dtype), fresh, old)


REQUIRED = ("reset", "step", "observation_size", "action_size")


def make(task: TaskSpec, options: dict, own: object | None = None) -> Env:
    """The brax env of ``task.env_id`` on ``options['backend']``, or ``own`` (a registered task's)."""
    if own is not None:
        missing = [a for a in REQUIRED if not hasattr(own, a)]
        if missing:
            raise ValueError(
                f"task {task.name}: its factory's env is not Brax-style (no {', '.join(missing)}); "
                f"a Brax-style env has {', '.join(REQUIRED)}"
            )
        env: Any = own
    else:
        backend = options.get("backend", "spring")
        if backend not in BACKENDS:
            raise ValueError(f"unknown brax backend {backend!r}; allowed: {', '.join(BACKENDS)}")
        with _quiet.python_stdout():  # (imported here: a registered env needs none of brax)
            from brax import envs as brax_envs
        with _quiet.native_output():
            env = brax_envs.get_environment(task.env_id, backend=backend)
    obs_dim = int(env.observation_size)
    act_dim = int(env.action_size)
    time_limit = int(task.time_limit)
    no_mask = jnp.ones((1,), dtype=bool)
    false = jnp.zeros((), bool)

    def encode(obs: jax.Array) -> jax.Array:
        return jnp.asarray(obs, jnp.float32).reshape((obs_dim,))

    def reset(key: jax.Array) -> EnvStep:
        inner = env.reset(key)
        o = encode(inner.obs)
        state = BraxState(inner, jnp.zeros((), jnp.int32))
        return EnvStep(state, o, jnp.zeros((), jnp.float32), false, false, o, no_mask)

    def step(key: jax.Array, state: BraxState, action: jax.Array) -> EnvStep:
        return _step(key, state, action, True)

    def episode_step(key: jax.Array, state: BraxState, action: jax.Array) -> EnvStep:
        return _step(key, state, action, False)

    def _step(key: jax.Array, state: BraxState, action: jax.Array, auto_reset: bool) -> EnvStep:
        nxt = env.step(state.inner, jnp.asarray(action, jnp.float32))
        t = state.t + 1
        terminated = jnp.asarray(nxt.done, jnp.float32) > 0.5
        truncated = (t >= time_limit) & ~terminated
        done = terminated | truncated
        inner = _select(done, env.reset(key), nxt) if auto_reset else nxt
        next_obs = encode(nxt.obs)
        return EnvStep(
            BraxState(inner, jnp.where(done, 0, t).astype(jnp.int32)),
            encode(inner.obs),
            jnp.asarray(nxt.reward, jnp.float32),
            terminated,
            truncated,
            next_obs,
            no_mask,
        )

    return Env(
        task.name,
        task.env_id,
        (obs_dim,),
        Box(act_dim, -1.0, 1.0),
        time_limit,
        reset,
        step,
        "flatten",
        episode_step=episode_step,
    )
