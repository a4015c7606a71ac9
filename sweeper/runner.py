"""The one module of ``sweeper`` that calls the JAX trainer: RunConfigs in, plain results out.

Agents that share a static configuration (shapes, budget, network, env options) train together
in one compiled program; ``static_key`` decides which ones do. JAX is imported only when something
trains (``train``, ``describe_env``): a sweep coordinator that only plans and stores never loads it.
"""

from __future__ import annotations

import hashlib
import os
import platform
import sys
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from agents.results import AgentResult, BatchResult, SegmentProgress
from agents.static import StaticConfig
from sweeper.config import RunConfig, env_options, traced_values

__all__ = ["AgentResult", "BatchResult", "SegmentProgress", "compile_cache_dir", "describe_env", "static_of",
           "train", "static_key"]

CACHE_ENV_VAR = "SWEEPER_COMPILE_CACHE"
_CACHE_OFF = ("off", "0", "false", "no", "none")


def host_tag(cpuinfo: str = "/proc/cpuinfo") -> str:
    """``<machine>-<hash of the CPU feature flags>``: hosts with different instruction sets differ."""
    flags = ""
    try:
        with open(cpuinfo) as f:
            flags = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        pass
    return f"{platform.machine() or 'cpu'}-{hashlib.sha256(flags.encode()).hexdigest()[:12]}"


def compile_cache_dir(env: Mapping[str, str] | None = None) -> str | None:
    """Where compiled programs are cached, or None when ``SWEEPER_COMPILE_CACHE`` turns it off.

    ``SWEEPER_COMPILE_CACHE=DIR`` uses DIR as is; ``off`` (or 0/false/no/none) disables; unset,
    ``$XDG_CACHE_HOME/sweeper/xla/<host tag>`` (default ``~/.cache``), the tag separating CPUs
    with different instruction sets, so a home directory shared by a cluster stays safe.
    """
    env = os.environ if env is None else env
    value = env.get(CACHE_ENV_VAR, "").strip()
    if value.lower() in _CACHE_OFF:
        return None
    if value:
        return os.path.abspath(os.path.expanduser(value))
    return os.path.join(cache_root(env), "xla", host_tag())


def cache_root(env: Mapping[str, str] | None = None) -> str:
    """``$XDG_CACHE_HOME/sweeper`` (default ``~/.cache/sweeper``): this package's per-user caches."""
    env = os.environ if env is None else env
    base = env.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "sweeper")


_cache_checked = False


def _ensure_compile_cache() -> None:
    """Turn the persistent cache on once per process (a warning, not an error, if it cannot be)."""
    global _cache_checked
    if _cache_checked:
        return
    _cache_checked = True
    from agents import compile_cache

    path = compile_cache_dir()
    if path is None or compile_cache.enabled_path():
        return
    try:
        compile_cache.enable(path)
    except OSError as e:
        print(f"warning: compilation cache off ({CACHE_ENV_VAR}={path}: {e.strerror or e})", file=sys.stderr)


def static_of(cfg: RunConfig) -> StaticConfig:
    v = cfg.values
    return StaticConfig(
        num_envs=v["num_envs"], rollout_length=v["rollout_length"], num_epochs=v["num_epochs"],
        num_minibatches=v["num_minibatches"], total_timesteps=cfg.total_timesteps,
        num_evals=cfg.preset.num_evals, eval_episodes=cfg.preset.eval_episodes,
        final_eval_episodes=cfg.preset.final_eval_episodes, num_layers=v["num_layers"], hidden_size=v["hidden_size"],
    )


def static_key(cfg: RunConfig) -> tuple:
    """Agents with equal keys can share one compiled program."""
    return (cfg.task.name, static_of(cfg), tuple(sorted(env_options(cfg).items())))


_warned: set[tuple] = set()


def warn_unbounded_values(configs: Sequence[RunConfig]) -> None:
    """Warn once per task and mode on stderr when gamma is 1 and time limits are not terminal.

    With gamma = 1 and truncation 'bootstrap' or 'drop', a policy that never terminates (e.g. a
    hopper that stays healthy) has no finite value: the critic's targets grow without bound.
    """
    for cfg in configs:
        truncation = env_options(cfg).get("truncation", "terminate")
        key = (cfg.task.name, truncation)
        if cfg.values.get("gamma") == 1.0 and truncation != "terminate" and key not in _warned:
            _warned.add(key)
            print(f"warning: {cfg.task.name}: gamma 1.0 with truncation={truncation}: a policy that never terminates "
                  "has no finite value (use gamma < 1 or --set truncation=terminate)", file=sys.stderr)


def used_timesteps(cfg: RunConfig) -> int:
    return static_of(cfg).used_timesteps


def train(
    configs: Sequence[RunConfig],
    seeds: Sequence[int],
    on_segment: Callable[[SegmentProgress], None] | None = None,
    checkpoint_path: str | None = None,
) -> BatchResult:
    """Train agent i with ``configs[i]`` and ``seeds[i]`` in one program (all must share static_key)."""
    keys = {static_key(c) for c in configs}
    if len(keys) != 1:
        raise ValueError("train() needs configurations that share one static config; group them first")
    cfg = configs[0]
    warn_unbounded_values(configs)
    _ensure_compile_cache()
    from agents.run import train_batch

    return train_batch(
        cfg.task.name, static_of(cfg), [traced_values(c.values) for c in configs], list(seeds),
        env_options(cfg), on_segment, checkpoint_path,
    )


def prepare(configs: Sequence[RunConfig], agents: int) -> float:
    """Compile the program that ``train(configs, seeds)`` with ``agents`` seeds will run, without
    training (``agents.run.prepare``): the compile seconds."""
    cfg = configs[0]
    _ensure_compile_cache()
    from agents.run import prepare as prepare_programs

    return prepare_programs(cfg.task.name, static_of(cfg), agents, env_options(cfg))


def describe_env(task: str, env_options: dict | None = None) -> dict:
    """Observation and action shapes of a task's environment, as plain data (builds it: JAX)."""
    from agents.run import describe_env as describe

    return describe(task, env_options)


def calibrate(cfg: RunConfig, agents: int = 4) -> dict:
    """Train ``agents`` agents of ``cfg`` once and time it: compile seconds, training env steps per
    second (all agents, evaluations excluded) and seconds per agent-episode of evaluation."""
    result = train([cfg] * agents, list(range(agents)))
    import jax

    episodes = cfg.preset.num_evals * cfg.preset.eval_episodes + cfg.preset.final_eval_episodes
    learn_s = max(result.train_seconds - result.eval_seconds, 1e-9)
    return {
        "compile_seconds": result.compile_seconds,
        "train_rate": agents * result.total_timesteps / learn_s,
        "episode_cost": result.eval_seconds / (agents * episodes),
        "agents": agents,
        "timesteps": result.total_timesteps,
        "device": f"{jax.devices()[0].platform} x{len(jax.local_devices())}",
    }
