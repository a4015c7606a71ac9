"""What training returns: plain Python results, the only thing that leaves ``agents`` (no JAX)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AgentResult:
    """One trained agent.

    final_return: the final evaluation of its best finite evaluated parameters, also when training
      diverged later; None only when no evaluation was ever finite.
    status: 'diverged' when parameters, losses or an evaluation became NaN/inf, else 'ok'.
    diverged_step: env steps (per agent) when it diverged; None if it did not.
    """

    seed: int
    final_return: float | None
    status: str  # 'ok' | 'diverged'
    eval_steps: tuple[int, ...]
    eval_returns: tuple[float | None, ...]
    diverged_step: int | None = None


@dataclass(frozen=True)
class BatchResult:
    agents: tuple[AgentResult, ...]
    total_timesteps: int  # transitions used per agent
    steps_per_second: float  # env steps of all agents together per second, compilation excluded
    compile_seconds: float
    train_seconds: float  # from the first segment to the final scores, evaluations included
    eval_seconds: float = 0.0  # of train_seconds: the intermediate and final evaluations
    final_eval_seconds: float = 0.0  # of eval_seconds: the final evaluation of the best parameters


@dataclass(frozen=True)
class SegmentProgress:
    """Passed to the progress callback after each evaluation interval."""

    segment: int  # 1-based
    segments: int
    step: int  # env steps per agent so far
    mean_returns: tuple[float | None, ...]  # per agent


@dataclass(frozen=True)
class DeviceBudget:
    """What one compiled program may hold on each device of this process (``agents.memory``)."""

    platform: str  # 'cpu' | 'gpu' | 'tpu'
    devices: int  # local devices the agents axis is sharded over
    bytes_per_device: int  # 0: unknown
    source: str  # where the figure comes from, for messages and benchmarks


@dataclass(frozen=True)
class Capacity:
    """How many units (grid points, final seeds) of ``agents_per_unit`` agents one program should
    train together on this process's devices (``sweeper.execution.runner.capacity``)."""

    units: int  # at least 1
    agents_per_unit: int
    agent_bytes: int  # per agent on one device, the largest of the trainer's programs
    budget: DeviceBudget
