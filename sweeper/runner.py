"""The one module of ``sweeper`` that calls the JAX trainer: RunConfigs in, plain results out.

Agents that share a static configuration (shapes, budget, network, env options) train together
in one compiled program; ``group_static`` decides which ones do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

from agents.config import StaticConfig
from agents.run import AgentResult, BatchResult, SegmentProgress, describe_env, train_batch
from sweeper.config import RunConfig, env_options, traced_values

__all__ = ["AgentResult", "BatchResult", "SegmentProgress", "describe_env", "static_of", "train", "static_key"]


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
    return train_batch(
        cfg.task.name, static_of(cfg), [traced_values(c.values) for c in configs], list(seeds),
        env_options(cfg), on_segment, checkpoint_path,
    )
