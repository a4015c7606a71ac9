"""Budget presets: how long agents train and how they are evaluated.

``paper`` is the paper's protocol (1e7 transitions, 20 intermediate evaluations of 128 episodes,
1280 final episodes). ``quick`` is for manual runs on a CPU, ``demo`` for ``make demo``, ``smoke``
for tests.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    """Training and evaluation budget of one agent.

    total_timesteps: environment transitions per agent (iterations = floor(total / batch)).
    num_evals: intermediate absolute evaluations during training.
    eval_episodes: episodes per intermediate evaluation.
    final_eval_episodes: episodes of the final evaluation of the best parameters.
    grid_stride: grid resolution for sweeps (1: every point of the paper's grids; k: every k-th
      value along each axis).
    pipeline_*: what `sweeper pipeline` runs by default with this preset.
    """

    name: str
    total_timesteps: int
    num_evals: int
    eval_episodes: int
    final_eval_episodes: int
    grid_stride: int = 1
    description: str = ""
    pipeline_trials: int | None = (
        None  # `sweeper pipeline` defaults (None: the paper's 600 / 500 / 64)
    )
    pipeline_freeze_at: int | None = None
    pipeline_final_seeds: int | None = None
    task_timesteps: tuple[tuple[str, int], ...] = ()  # per-task overrides of total_timesteps

    def timesteps_for(self, task: str) -> int:
        """Transitions per agent for ``task`` under this preset."""
        return dict(self.task_timesteps).get(task, self.total_timesteps)


PRESETS: dict[str, Preset] = {
    "paper": Preset("paper", 10_000_000, 20, 128, 1280, 1, "the paper's protocol"),
    # quick: sized so `make demo` (a whole pipeline on breakout, then the report) fits in 15 minutes
    # on 2 CPU cores: 32k steps per agent, grids at every 5th value (8 / 4 / 4 points), 3 baseline
    # trials, 4 final seeds; cartpole gets enough steps to be solved (return 500) in under a minute.
    "quick": Preset(
        "quick",
        32_768,
        8,
        16,
        64,
        5,
        "CPU demo and manual runs (minutes)",
        pipeline_trials=3,
        pipeline_freeze_at=3,
        pipeline_final_seeds=4,
        task_timesteps=(("cartpole", 300_000),),
    ),
    # demo: what `make demo` trains, one task per suite (breakout, maze, hopper) in under 10 minutes
    # from a fresh clone on 2 CPU cores: the quick preset's agents (3 trials, 8 / 4 / 4 grid points,
    # 4 final seeds) with fewer steps (12k; 4k for maze and hopper, whose compile and steps cost more)
    # and evaluation episodes (4 x 4, then 32). Its timing from a fresh clone: benchmarks/README.md.
    "demo": Preset(
        "demo",
        12_288,
        4,
        4,
        32,
        5,
        "make demo: three suites in minutes",
        pipeline_trials=3,
        pipeline_freeze_at=3,
        pipeline_final_seeds=4,
        task_timesteps=(("maze", 4_096), ("hopper", 4_096)),
    ),
    "smoke": Preset("smoke", 4_096, 2, 4, 8, 1, "tests (seconds)"),
}


def get(name: str) -> Preset:
    """The preset called ``name``; raises KeyError naming the allowed presets."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; allowed: {', '.join(PRESETS)}") from None
