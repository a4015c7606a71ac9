"""Training batches of agents: the boundary between JAX and the rest of the platform.

``train_batch`` trains A agents (any mix of configurations that share one static config, each
with its own seed) in one compiled, vmapped program, one evaluation interval per call, and returns
plain Python/numpy results. No JAX array leaves this module.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from agents import checkpoint as ckpt
from agents.config import HParams, StaticConfig
from agents.envs import Env, make_env
from agents.trainer import Evaluation, TrainState, make_trainer
from studies import tasks as task_registry


@dataclass(frozen=True)
class AgentResult:
    """One trained agent. ``final_return`` is None when the agent diverged."""

    seed: int
    final_return: float | None
    status: str  # 'ok' | 'diverged'
    eval_steps: tuple[int, ...]
    eval_returns: tuple[float | None, ...]


@dataclass(frozen=True)
class BatchResult:
    agents: tuple[AgentResult, ...]
    total_timesteps: int  # transitions used per agent
    steps_per_second: float  # env steps of all agents together per second, compilation excluded
    compile_seconds: float
    train_seconds: float


@dataclass(frozen=True)
class SegmentProgress:
    """Passed to the progress callback after each evaluation interval."""

    segment: int  # 1-based
    segments: int
    step: int  # env steps per agent so far
    mean_returns: tuple[float | None, ...]  # per agent


@functools.lru_cache(maxsize=16)
def _env(task: str, options: tuple) -> Env:
    return make_env(task_registry.get(task), dict(options))


@functools.lru_cache(maxsize=32)
def _compiled(task: str, options: tuple, static: StaticConfig, n_agents: int):
    """AOT-compile init / advance / final for ``n_agents`` agents; returns them and compile time."""
    trainer = make_trainer(_env(task, options), static)
    t0 = time.perf_counter()
    keys = jax.ShapeDtypeStruct((n_agents, 2), jnp.uint32)
    hp = HParams(*(jax.ShapeDtypeStruct((n_agents,), jnp.float32) for _ in HParams._fields))
    init = jax.jit(jax.vmap(trainer.init)).lower(keys, hp).compile()
    state_shape = jax.eval_shape(jax.vmap(trainer.init), keys, hp)
    advance = jax.jit(jax.vmap(trainer.advance), donate_argnums=0).lower(state_shape).compile()
    final = jax.jit(jax.vmap(trainer.final)).lower(state_shape).compile()
    return init, advance, final, time.perf_counter() - t0


def _to_float(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def train_batch(
    task: str,
    static: StaticConfig,
    hparams: Sequence[dict],
    seeds: Sequence[int],
    env_options: dict | None = None,
    on_segment: Callable[[SegmentProgress], None] | None = None,
    checkpoint_path: str | None = None,
) -> BatchResult:
    """Train ``len(seeds)`` agents; agent i uses ``hparams[i]`` (every traced name) and ``seeds[i]``.

    With ``checkpoint_path``, the state is saved after every segment and a matching checkpoint
    found there is resumed from, so a preempted run continues where it stopped.
    """
    if len(hparams) != len(seeds):
        raise ValueError("hparams and seeds must have the same length")
    options = tuple(sorted((env_options or {}).items()))
    init, advance, final, compile_s = _compiled(task, options, static, len(seeds))
    t0 = time.perf_counter()
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    state: TrainState = init(keys, HParams.stack(list(hparams)))
    done_segments, steps, returns = 0, [], []
    if checkpoint_path is not None:
        restored = ckpt.load(checkpoint_path, state)
        if restored is not None:
            state, done_segments, steps, returns = restored
    for seg in range(done_segments, static.evals):
        state, ev = advance(state)
        ev: Evaluation = jax.device_get(ev)
        steps.append(int(np.asarray(ev.step)[0]))
        returns.append(np.asarray(ev.mean_return, dtype=np.float64))
        if checkpoint_path is not None:
            ckpt.save(checkpoint_path, state, seg + 1, steps, returns)
        if on_segment is not None:
            on_segment(SegmentProgress(seg + 1, static.evals, steps[-1], tuple(_to_float(r) for r in returns[-1])))
    finals = np.asarray(jax.device_get(final(state)), dtype=np.float64)
    diverged = np.asarray(jax.device_get(state.diverged))
    train_s = time.perf_counter() - t0
    agents = tuple(
        AgentResult(
            seed=int(seed),
            final_return=None if diverged[i] else _to_float(finals[i]),
            status="diverged" if diverged[i] or not math.isfinite(finals[i]) else "ok",
            eval_steps=tuple(steps),
            eval_returns=tuple(_to_float(r[i]) for r in returns),
        )
        for i, seed in enumerate(seeds)
    )
    total = static.used_timesteps
    return BatchResult(agents, total, total * len(seeds) / max(train_s, 1e-9), compile_s, train_s)


def describe_env(task: str, env_options: dict | None = None) -> dict:
    """Observation and action shapes of a task's environment, as plain data."""
    env = _env(task, tuple(sorted((env_options or {}).items())))
    space = env.action_space
    action = f"discrete({space.n})" if hasattr(space, "n") else f"box({space.dim}, [{space.low:g}, {space.high:g}])"
    return {"env_id": env.env_id, "obs_shape": env.obs_shape, "action": action, "encoder": env.encoder, "time_limit": env.time_limit}
