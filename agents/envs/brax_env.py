"""Brax adapter: the six continuous-control tasks (ant, halfcheetah, hopper, humanoid,
humanoidstandup, walker2d).

Built with ``brax.envs.get_environment(task.env_id, backend=...)`` (brax 0.14.2; only the envs,
``brax.training`` does not work with jax 0.10.2). The paper's library used the ``spring`` backend,
the default here; ``options['backend']`` may also be ``generalized``, ``positional`` or ``mjx``.

Semantics
- Actions: ``Box(env.action_size, -1, 1)``, float32, passed to brax unchanged (the trainer's
  tanh head already maps them into [-1, 1]).
- Observations: brax's flat float32 vector ``[env.observation_size]`` (encoder ``flatten``).
- ``terminated`` is brax's ``done`` (e.g. hopper / walker2d / ant / humanoid becoming
  unhealthy); halfcheetah and humanoidstandup never terminate.
- ``truncated``: the adapter counts steps itself (``BraxState.t``; the raw brax env has no time
  limit) and truncates at ``task.time_limit`` (1000) unless that step also terminated.
- Non-finite physics is left as is: the trainer detects divergence.

Auto-reset (design choice, with measurements)
When an episode ends, the next episode starts from ``env.reset(key)`` with the fresh per-step key
the trainer passes to ``step``, so every episode gets its own random initial state.
Under ``vmap`` an episode end cannot skip work (``lax.cond`` with a batched predicate becomes a
select evaluating both branches), so ``step`` runs one ``env.reset`` per environment per step
and selects it with a ``jnp.where`` tree map where the episode ended.

The cheaper alternative is brax's own ``AutoResetWrapper``: keep the first reset state of each
environment and restore it on done, so every episode of an environment restarts from the same
initial state (64 initial states for the whole run). Raw throughput measured on this machine
(2 shared CPU cores, spring, 64 envs, 200 steps under jit+vmap+scan, random actions, best of 5):

    =========  ========  =========================  ==========================
    task       no reset  (a) reset every step +     (b) reuse first state
                         select (chosen)            (brax AutoResetWrapper)
    =========  ========  =========================  ==========================
    hopper     60.3k/s   44.5k/s                    60.6k/s
    ant        15.4k/s   14.7k/s                    16.0k/s
    =========  ========  =========================  ==========================

With the package's single-threaded XLA:CPU setting (``agents/__init__``) hopper gave 58.1k /
39.9k / 56.8k (the machine was shared, so numbers move by about 10% between runs).

(a) costs about 26-30% of raw env throughput on hopper (whose physics step is cheap relative to
its ``pipeline_init``) and under 10% on ant (noise level); in training, network and update time
dilute it further. We take (a): correct, seed-dependent initial states for every episode at a modest
cost, over (b)'s fixed per-environment starts.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp

from agents import _quiet

with _quiet.python_stdout():
    from brax import envs as brax_envs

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


def make(task: TaskSpec, options: dict) -> Env:
    backend = options.get("backend", "spring")
    if backend not in BACKENDS:
        raise ValueError(f"unknown brax backend {backend!r}; allowed: {', '.join(BACKENDS)}")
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
        nxt = env.step(state.inner, jnp.asarray(action, jnp.float32))
        t = state.t + 1
        terminated = jnp.asarray(nxt.done, jnp.float32) > 0.5
        truncated = (t >= time_limit) & ~terminated
        done = terminated | truncated
        fresh = env.reset(key)
        inner = _select(done, fresh, nxt)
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
    )
