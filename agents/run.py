"""Training batches of agents: the boundary between JAX and the rest of the platform.

``train_batch`` trains A agents (any mix of configurations that share one static config, each
with its own seed) in one compiled, vmapped program, one evaluation interval per call, and returns
plain Python/numpy results. No JAX array leaves this module.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from agents import checkpoint as ckpt
from agents import memory, program_store
from agents.config import HParams, StaticConfig
from agents.envs import Env, import_library, make_env, source_identity
from agents.results import AgentResult, BatchResult, DeviceBudget, SegmentProgress
from agents.trainer import Evaluation, TrainState, make_trainer
from studies import tasks as task_registry


def _options(env_options: dict | None) -> tuple:
    """Environment settings as a hashable key of the caches below."""
    return tuple(sorted((env_options or {}).items()))


@functools.lru_cache(maxsize=16)
def _env(task: str, options: tuple) -> Env:
    return make_env(task_registry.get(task), dict(options))


@dataclass(frozen=True)
class _Programs:
    """The AOT-compiled, vmapped pieces of a trainer for one static config and agent count."""

    init: jax.stages.Compiled
    segment: jax.stages.Compiled
    evaluate: jax.stages.Compiled
    record: jax.stages.Compiled
    final_keys: jax.stages.Compiled
    evaluate_final: jax.stages.Compiled
    compile_seconds: float


def agent_sharding() -> NamedSharding | None:
    """How the agents axis is split over this process's devices: a 1-D mesh ``agents`` over every
    local device of the default backend (e.g. a grid chunk of 160 agents on 8 GPUs, 20 each), or
    None with one device. Every array of the trainer carries agents on its leading axis, so one
    sharding serves every argument and result."""
    devices = jax.local_devices()
    if len(devices) < 2:
        return None
    return NamedSharding(Mesh(np.array(devices), ("agents",)), PartitionSpec("agents"))


def padded_agents(n_agents: int) -> int:
    """``n_agents`` rounded up to a multiple of the local device count (padding agents repeat the
    last one and are dropped from the results)."""
    d = max(1, len(jax.local_devices()))
    return -(-n_agents // d) * d


COMPILE_LEVELS = ("default", "low")
# XLA's backend optimisation off and LLVM's expensive passes skipped: a faster compile and slower
# training on a CPU, a win only for short programs. And XLA:CPU's MLIR fusion emitters off: a
# faster compile again for a little speed, the same returns (at the default level they cost more
# speed than compile, so the default level keeps them). Figures: benchmarks/README.md, "Where an
# iteration's time goes" and "Process start and the test suite's CPU".
LOW_LEVEL_OPTIONS = {
    "xla_backend_optimization_level": 0,
    "xla_llvm_disable_expensive_passes": True,
    "xla_cpu_use_fusion_emitters": False,
}


@functools.lru_cache(maxsize=32)
def _compiled(
    task: str, options: tuple, static: StaticConfig, n_agents: int, level: str = "default"
) -> _Programs:
    """AOT-compile the trainer's pieces for ``n_agents`` agents (compile time measured), with the
    agents axis sharded over the local devices where there are several (``agent_sharding``), at
    compile ``level`` (``COMPILE_LEVELS``: XLA's default, or ``LOW_LEVEL_OPTIONS``). Programs
    compiled before, in this process's setting, load whole from ``agents.program_store`` instead
    (then the environment is not even built); the compile time is then the load time."""
    if level not in COMPILE_LEVELS:
        raise ValueError(
            f"compile level {level!r} is not allowed; allowed: {', '.join(COMPILE_LEVELS)}"
        )
    t0 = time.perf_counter()
    sharding = agent_sharding()
    spec = task_registry.get(task)
    stored_key = program_store.key(
        task, options, static, n_agents, level, sharding, *source_identity(spec)
    )
    import_library(spec)
    with program_store.building(stored_key):  # one build per machine: the others wait, then load
        return _build(task, options, static, n_agents, level, stored_key, sharding, t0)


def _shapes(traced: jax.stages.Traced) -> Any:
    """What ``jax.eval_shape`` would give for the traced function, without tracing it again: its
    outputs' shapes and dtypes, weak types included (they decide the dtypes of a program that
    takes them)."""
    avals = [
        jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type)
        for a in traced.jaxpr.out_avals
    ]
    return jax.tree.unflatten(traced.out_tree, avals)


def _build(
    task: str,
    options: tuple,
    static: StaticConfig,
    n_agents: int,
    level: str,
    stored_key: str,
    sharding: Any,
    t0: float,
) -> _Programs:
    """``_compiled``'s work under its build lock: the stored programs, else built and stored."""
    stored = program_store.load(stored_key)
    if stored is not None:  # built, traced and compiled before: no environment, tracing or compile
        init, segment, evaluate, record, final_keys, evaluate_final = stored
        return _Programs(
            init,
            segment,
            evaluate,
            record,
            final_keys,
            evaluate_final,
            time.perf_counter() - t0,
        )
    cache_hits = program_store.cache_hits_here()
    tr = make_trainer(_env(task, options), static)

    compiler_options = (
        LOW_LEVEL_OPTIONS if level == "low" else None
    )  # per program: the process's flags stay

    def build(f: Callable, *args: object, **kw: Any) -> tuple[jax.stages.Compiled, Any]:
        """The compiled program and the shapes and dtypes of its outputs (from the one trace)."""
        if sharding is not None:
            kw.update(in_shardings=sharding, out_shardings=sharding)
        traced = jax.jit(jax.vmap(f), **kw).trace(*args)
        compiled = traced.lower().compile(compiler_options=compiler_options)
        return compiled, _shapes(traced)

    keys = jax.ShapeDtypeStruct((n_agents, 2), jnp.uint32)
    # shapes and dtypes standing in for the arrays, to lower with
    hp = HParams._make(jax.ShapeDtypeStruct((n_agents,), jnp.float32) for _ in HParams._fields)
    init, state = build(tr.init, keys, hp)
    segment, (_, k_eval, metrics) = build(tr.segment, state, donate_argnums=0)
    evaluate, ret = build(tr.evaluate_interval, state.params.actor, k_eval)
    record, _ = build(tr.record, state, ret, metrics, donate_argnums=0)
    final_keys, _ = build(tr.final_keys, state)
    if static.final_eval_episodes % static.eval_episodes == 0:
        evaluate_final = evaluate  # the same loop: compiled once
    else:
        evaluate_final, _ = build(tr.evaluate_final_chunk, state.params.actor, k_eval)
    programs = (init, segment, evaluate, record, final_keys, evaluate_final)
    if program_store.cache_hits_here() == cache_hits:  # compiled here, none loaded from JAX's cache
        program_store.save(stored_key, programs)
    return _Programs(*programs, time.perf_counter() - t0)


_compile_locks: dict[tuple, threading.Lock] = {}
_compile_locks_guard = threading.Lock()


def _programs(
    task: str, options: tuple, static: StaticConfig, n_agents: int, level: str = "default"
) -> _Programs:
    """``_compiled``, with one compilation per program even when two threads ask for it at once
    (``prepare`` on a background thread while the caller trains, then ``train_batch`` for real)."""
    key = (task, options, static, n_agents, level)
    with _compile_locks_guard:
        lock = _compile_locks.setdefault(key, threading.Lock())
    with lock:
        return _compiled(task, options, static, n_agents, level)


def prepare(
    task: str,
    static: StaticConfig,
    n_agents: int,
    env_options: dict | None = None,
    compile_level: str = "default",
) -> float:
    """Compile (or load from the caches) the programs that ``train_batch`` will use for
    ``n_agents`` agents, without training; returns their compile seconds. Safe on another thread."""
    return _programs(
        task, _options(env_options), static, padded_agents(n_agents), compile_level
    ).compile_seconds


def agent_bytes(
    task: str,
    static: StaticConfig,
    n_agents: int,
    env_options: dict | None = None,
    compile_level: str = "default",
) -> int:
    """Bytes one agent takes on a device: the largest of the trainer's compiled programs for
    ``n_agents`` agents (``agents.memory.program_bytes``, per device), over the agents each device
    holds. Compiles (or loads) those programs, which ``train_batch`` with as many agents then reuses."""
    n = padded_agents(n_agents)
    prog = _programs(task, _options(env_options), static, n, compile_level)
    programs = (
        prog.init,
        prog.segment,
        prog.evaluate,
        prog.record,
        prog.final_keys,
        prog.evaluate_final,
    )
    per_device = max(1, n // max(1, len(jax.local_devices())))
    return -(-max(memory.program_bytes(p) for p in programs) // per_device)


def device_budget() -> DeviceBudget:
    """What a program may hold on each of this process's devices (``agents.memory``)."""
    return memory.device_budget()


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
    compile_level: str = "default",
) -> BatchResult:
    """Train ``len(seeds)`` agents; agent i uses ``hparams[i]`` (every traced name) and ``seeds[i]``.

    With ``checkpoint_path``, the state is saved after every segment and a matching checkpoint
    found there is resumed from, so a preempted run continues where it stopped. ``compile_level``:
    one of ``COMPILE_LEVELS`` (the results agree to float rounding; the speed does not).
    """
    if len(hparams) != len(seeds):
        raise ValueError("hparams and seeds must have the same length")
    options = _options(env_options)
    n_real = len(seeds)
    n = padded_agents(n_real)
    hparams = list(hparams) + [hparams[-1]] * (n - n_real)
    all_seeds = list(seeds) + [seeds[-1]] * (n - n_real)
    prog = _programs(task, options, static, n, compile_level)
    t0 = time.perf_counter()
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in all_seeds])
    hp = HParams.stack(hparams)
    sharding = agent_sharding()
    if sharding is not None:
        keys, hp = jax.device_put((keys, hp), sharding)
    state: TrainState = prog.init(keys, hp)
    done_segments = 0
    steps: list[int] = []
    returns: list[np.ndarray] = []
    if checkpoint_path is not None:
        restored = ckpt.load(checkpoint_path, state)
        if restored is not None:
            state, done_segments, steps, returns = restored
    eval_s = 0.0
    for seg in range(done_segments, static.evals):
        state, k_eval, metrics = prog.segment(state)
        jax.block_until_ready(k_eval)  # so that the evaluation's time below is its own
        t_eval = time.perf_counter()
        state, ev_on_device = prog.record(state, prog.evaluate(state.params.actor, k_eval), metrics)
        ev: Evaluation = jax.device_get(ev_on_device)
        eval_s += time.perf_counter() - t_eval
        steps.append(int(np.asarray(ev.step)[0]))
        returns.append(np.asarray(ev.mean_return, dtype=np.float64))
        if checkpoint_path is not None:
            ckpt.save(checkpoint_path, state, seg + 1, steps, returns)
        if on_segment is not None:
            on_segment(
                SegmentProgress(
                    seg + 1,
                    static.evals,
                    steps[-1],
                    tuple(_to_float(r) for r in returns[-1][:n_real]),
                )
            )
    t_eval = time.perf_counter()
    chunk_keys = prog.final_keys(state)  # [A, chunks, 2]
    chunks = [
        prog.evaluate_final(state.best_actor, chunk_keys[:, i]) for i in range(chunk_keys.shape[1])
    ]
    finals = np.asarray(jax.device_get(jnp.stack(chunks, axis=1)), dtype=np.float64).mean(axis=1)
    final_s = time.perf_counter() - t_eval
    eval_s += final_s
    scored = np.isfinite(np.asarray(jax.device_get(state.best_return)))
    diverged = np.asarray(jax.device_get(state.diverged))
    diverged_at = np.asarray(jax.device_get(state.diverged_step))
    train_s = time.perf_counter() - t0
    agents = tuple(
        AgentResult(
            seed=int(seed),
            final_return=_to_float(finals[i]) if scored[i] else None,
            status="diverged" if diverged[i] or not math.isfinite(finals[i]) else "ok",
            eval_steps=tuple(steps),
            eval_returns=tuple(_to_float(r[i]) for r in returns),
            diverged_step=int(diverged_at[i]) if diverged[i] else None,
        )
        for i, seed in enumerate(seeds)
    )
    total = static.used_timesteps
    trained_here = (
        total * (static.evals - done_segments) // max(static.evals, 1)
    )  # a resumed run trained the rest
    return BatchResult(
        agents,
        total,
        trained_here * len(seeds) / max(train_s, 1e-9),
        prog.compile_seconds,
        train_s,
        eval_s,
        final_s,
    )


def describe_env(task: str, env_options: dict | None = None) -> dict:
    """Observation and action shapes of a task's environment, as plain data."""
    env = _env(task, _options(env_options))
    space = env.action_space
    action = (
        f"discrete({space.n})"
        if hasattr(space, "n")
        else f"box({space.dim}, [{space.low:g}, {space.high:g}])"
    )
    return {
        "env_id": env.env_id,
        "obs_shape": env.obs_shape,
        "action": action,
        "encoder": env.encoder,
        "time_limit": env.time_limit,
    }
