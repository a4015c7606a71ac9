"""The ``sweeper`` command line (typer). Each command delegates to a module of its own."""

from __future__ import annotations

import sys
from typing import List, Optional

import typer

from sweeper.errors import UsageError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Hyperparameter sweeps and benchmarks of PPO and outer-PPO agents (JAX).",
)

TASK_HELP = "task name (see `sweeper tasks`)"
METHOD_HELP = "baseline | outer-lr | outer-nesterov | biased-init"
PRESET_HELP = "budget preset: paper (1e7 steps, 20 x 128-episode evals, 1280 final episodes) | quick | smoke"


@app.command()
def train(
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    method: str = typer.Option("baseline", "--method", help=METHOD_HELP),
    preset: str = typer.Option("quick", "--preset", help=PRESET_HELP),
    timesteps: Optional[int] = typer.Option(None, "--timesteps", help="transitions per agent (default: the preset's)"),
    seeds: int = typer.Option(1, "--seeds", help="number of agents, trained together in one vmapped program"),
    seed: int = typer.Option(0, "--seed", help="first seed; agents use seed, seed+1, ..."),
    set_: List[str] = typer.Option([], "--set", help="override a hyperparameter: name=value (repeatable)"),
    hparams: str = typer.Option(
        "default", "--hparams",
        help="default: library defaults with task overrides | paper: the paper's tuned base row for the task "
        "(the best of its first 500 baseline trials, the outer methods' base, not the final baseline, which the "
        "paper does not publish; values rounded as printed, e.g. gamma 1.00) plus the method's published optimum",
    ),
    json_path: Optional[str] = typer.Option(None, "--json", help="write the results as JSON to this path"),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bar"),
) -> None:
    """Train N agents of one configuration and print their final absolute returns."""
    from sweeper.train_cmd import run_train

    run_train(task, method, preset, timesteps, seeds, seed, set_, hparams, json_path, quiet)


@app.command()
def tasks() -> None:
    """List every task: suite, environment id, observation and action shapes, network, time limit."""
    from sweeper.tasks_cmd import run_tasks

    run_tasks()


def main(argv: list[str] | None = None) -> None:
    """Entry point: user errors print one line and exit with code 2, without a traceback."""
    try:
        app(args=argv, standalone_mode=True)
    except UsageError as e:
        typer.echo(f"error: {e}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
