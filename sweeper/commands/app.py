"""The ``sweeper`` command line (typer). Each command delegates to a module of its own."""

from __future__ import annotations

import errno
import os
import sys

import typer

from db.storage import StorageError, describe_error, mask_password
from studies import coopt, methods
from sweeper.errors import Interrupted, SweepError, UsageError, install_signal_handlers
from sweeper.show import console

app = typer.Typer(
    add_completion=True,  # --install-completion / --show-completion (typer's, for bash, zsh, fish)
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Hyperparameter sweeps and benchmarks of PPO and outer-PPO agents (JAX).",
)


def _version(value: bool) -> None:
    if value:
        from studies.versions import versions

        v = versions(("outer-ppo-sweeper", "jax", "optuna", "python"))
        print(
            f"sweeper {v['outer-ppo-sweeper'] or 'unknown'} (jax {v['jax']}, optuna {v['optuna']}, python {v['python']})"
        )
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_version,
        is_eager=True,
        help="print the version (and jax's, optuna's, python's) and exit",
    ),
) -> None:
    """Hyperparameter sweeps and benchmarks of PPO and outer-PPO agents (JAX)."""


STORAGE_HELP = (
    "storage URL: sqlite:///PATH (default data/sweeps.db, or $SWEEPER_STORAGE) or postgresql://USER@HOST/DB "
    "(its password in ~/.pgpass or $PGPASSWORD, never in the URL)"
)
TASK_HELP = "task name (see `sweeper tasks`)"
METHOD_HELP = methods.choices()
PREFETCH_HELP = (
    "each training process (this one with --workers 1) compiles its next job's program on a background "
    "thread while one trains (hides TPE's per-trial compiles; default: on where there is a GPU, off on "
    "a CPU, where it takes a core from training)"
)
WORKERS_HELP = (
    "training processes on this machine, each on its own CPU core or GPU (auto: one per GPU, else per "
    "core); this process alone writes the storage, so SQLite stays safe"
)
CHUNK_HELP = (
    "grid points (x4 seeds) trained together in one compiled program; auto: on an accelerator as many as "
    "fit its free memory (from the compiled program's memory analysis), on a CPU one"
)
LOG_FORMAT_HELP = (
    "text: bars on a terminal, otherwise (a batch job's log) one line per finished trial, point or "
    "chunk of finals | json: one JSON object per event (study, kind, done, total, value, elapsed_s, eta_s)"
)
PRESET_HELP = (
    "budget preset: paper (1e7 steps, 20 x 128-episode evals, 1280 final episodes) | quick | smoke"
)
DEFAULT_PRESET_HELP = (
    PRESET_HELP
    + " (default paper; not given, a run over an hour on this machine asks first, see --yes)"
)
PRUNER_HELP = (
    "stop bad trials early at an evaluation (Optuna's MedianPruner or HyperbandPruner; they end "
    "PRUNED, their agents not stored, and --trials still counts COMPLETE ones); recorded with the study. "
    "Default none, as in the paper"
)
SUMMARY_JSON_HELP = (
    "end with the summary as one JSON document on stdout (the study's counts, new trials, best value, "
    "trial and parameters; the finals' seeds and per method agents added and stored, mean final return), "
    "no summary line"
)
WITH_HELP = (
    "also an opt-in outer method's grid (after the protocol's) or a co-optimisation (then, toward the "
    "baseline's --trials), and its finals with theirs; repeatable: "
    + " | ".join(coopt.pipeline_extras())
)
YES_HELP = (
    "start without asking when --preset is not given and the estimated wall time exceeds an hour (off a "
    "terminal such a run is refused without --yes)"
)


@app.command()
def train(
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    method: str = typer.Option("baseline", "--method", help=METHOD_HELP),
    preset: str = typer.Option("quick", "--preset", help=PRESET_HELP),
    timesteps: int | None = typer.Option(
        None, "--timesteps", help="transitions per agent (default: the preset's)"
    ),
    seeds: int = typer.Option(
        1, "--seeds", help="number of agents, trained together in one vmapped program"
    ),
    seed: int = typer.Option(0, "--seed", help="first seed; agents use seed, seed+1, ..."),
    set_: list[str] = typer.Option(
        [], "--set", help="override a hyperparameter: name=value (repeatable)"
    ),
    hparams: str = typer.Option(
        "default",
        "--hparams",
        help="default: library defaults with task overrides | paper: the paper's tuned base row for the task "
        "(the best of its first 500 baseline trials, the outer methods' base, not the final baseline, which the "
        "paper does not publish; values rounded as printed, e.g. gamma 1.00) plus the method's published optimum",
    ),
    json_path: str | None = typer.Option(
        None, "--out", help="also write the results as JSON to this file"
    ),
    as_json: bool = typer.Option(
        False, "--json", help="print the results as one JSON document on stdout (no table)"
    ),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bar"),
    storage: str | None = typer.Option(
        None,
        "--storage",
        help="where the agents are recorded (phase 'adhoc'); "
        + "default data/sweeps.db or $SWEEPER_STORAGE",
    ),
    record: bool = typer.Option(
        True, "--record/--no-record", help="record the agents in the results database"
    ),
    checkpoint: str | None = typer.Option(
        None,
        "--checkpoint",
        help="save the whole training state here after every evaluation interval; "
        "re-running the same command resumes from it (for long runs that may be preempted)",
    ),
) -> None:
    """Train N agents of one configuration and print their final absolute returns."""
    from sweeper.commands.train import run_train

    run_train(
        task,
        method,
        preset,
        timesteps,
        seeds,
        seed,
        set_,
        hparams,
        json_path,
        quiet,
        storage,
        record,
        checkpoint,
        as_json=as_json,
    )


@app.command()
def tasks(
    as_json: bool = typer.Option(False, "--json", help="one JSON list of the tasks on stdout"),
) -> None:
    """List every task: suite, environment id, observation and action shapes, network, time limit."""
    from sweeper.commands.tasks import run_tasks

    run_tasks(as_json)


@app.command()
def baseline(
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    trials: int = typer.Option(
        600,
        "--trials",
        help="target number of COMPLETE trials (re-running resumes, never exceeds it)",
    ),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    preset: str | None = typer.Option(None, "--preset", help=DEFAULT_PRESET_HELP),
    seed: int = typer.Option(0, "--seed", help="TPE sampler seed (also seeds the agents' seeds)"),
    set_: list[str] = typer.Option(
        [], "--set", help="fix a non-searched setting for every trial, e.g. hidden_size=64"
    ),
    max_failures: int | None = typer.Option(
        None,
        "--max-failures",
        help="stop after this many FAILed trials (an agent never had a finite evaluation); "
        "default: the target",
    ),
    pruner: str = typer.Option(
        "none", "--pruner", metavar="none|median|hyperband", help=PRUNER_HELP
    ),
    workers: str = typer.Option("1", "--workers", help=WORKERS_HELP),
    prefetch: bool | None = typer.Option(None, "--prefetch/--no-prefetch", help=PREFETCH_HELP),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars or log lines"),
    log_format: str = typer.Option("text", "--log-format", help=LOG_FORMAT_HELP),
    yes: bool = typer.Option(False, "--yes", help=YES_HELP),
    as_json: bool = typer.Option(False, "--json", help=SUMMARY_JSON_HELP),
) -> None:
    """Optuna TPE over the paper's search space: study {task}/baseline, 4 agents per trial.

    Run the same command on several machines against one PostgreSQL --storage to share the work;
    together they stop at exactly --trials COMPLETE trials."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import TuningRequest

    request = TuningRequest(
        task=task,
        trials=trials,
        storage=storage,
        preset=preset,
        seed=seed,
        sets=tuple(set_),
        max_failures=max_failures,
        workers=workers,
        prefetch=prefetch,
        pruner=pruner,
    )
    sweep_cmds.baseline(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command("coopt")
def coopt_(
    method: str = typer.Argument(
        ...,
        help="the outer method co-optimised with the base: " + " | ".join(methods.OUTER_METHODS),
    ),
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    trials: int = typer.Option(
        600,
        "--trials",
        help="target number of COMPLETE trials, as the baseline's (re-running "
        "resumes, never exceeds it)",
    ),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    preset: str | None = typer.Option(
        None,
        "--preset",
        help=DEFAULT_PRESET_HELP + "; must equal the baseline study's where there is one",
    ),
    seed: int = typer.Option(0, "--seed", help="TPE sampler seed (also seeds the agents' seeds)"),
    set_: list[str] = typer.Option(
        [],
        "--set",
        help="fix a setting for every trial (a fixed searched dimension is "
        "not searched), e.g. hidden_size=64",
    ),
    max_failures: int | None = typer.Option(
        None,
        "--max-failures",
        help="stop after this many FAILed trials (an agent never had a finite evaluation); "
        "default: the target",
    ),
    pruner: str = typer.Option(
        "none", "--pruner", metavar="none|median|hyperband", help=PRUNER_HELP
    ),
    workers: str = typer.Option("1", "--workers", help=WORKERS_HELP),
    prefetch: bool | None = typer.Option(None, "--prefetch/--no-prefetch", help=PREFETCH_HELP),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars or log lines"),
    log_format: str = typer.Option("text", "--log-format", help=LOG_FORMAT_HELP),
    yes: bool = typer.Option(False, "--yes", help=YES_HELP),
    as_json: bool = typer.Option(False, "--json", help=SUMMARY_JSON_HELP),
) -> None:
    """Co-optimise the base and an outer method's hyperparameters: TPE study {task}/coopt-{method}.

    It searches the baseline's 11 hyperparameters and the method's grid axes together (each axis
    as the interval its grid spans; log-scaled where the grid is log-spaced), with the baseline's
    protocol: --trials COMPLETE trials, 4 agents per trial, the same sampler, seeds and sharing
    of the work. Its finals, beside the frozen-base ones: `sweeper final --task TASK --method
    coopt-METHOD` (the best of the first --trials completed trials, 64 fresh seeds); `sweeper
    report` then adds a Co-optimisation section."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import TuningRequest

    request = TuningRequest(
        task=task,
        outer=method,
        trials=trials,
        storage=storage,
        preset=preset,
        seed=seed,
        sets=tuple(set_),
        max_failures=max_failures,
        workers=workers,
        prefetch=prefetch,
        pruner=pruner,
    )
    sweep_cmds.baseline(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
def grid(
    method: str = typer.Argument(..., help=methods.choices(outer_only=True)),
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    freeze_at: int = typer.Option(
        500, "--freeze-at", help="base = best of the first N completed baseline trials"
    ),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    preset: str | None = typer.Option(
        None, "--preset", help="must equal the baseline study's preset (inherited)"
    ),
    chunk: str = typer.Option("auto", "--chunk", metavar="N|auto", help=CHUNK_HELP),
    seed: int | None = typer.Option(
        None, "--seed", help="seeds the points' agent seeds (default: the baseline study's --seed)"
    ),
    with_zero: bool = typer.Option(
        False,
        "--with-zero",
        help="start the Nesterov momentum and bias learning-rate axes at 0.0 (the paper's table "
        "of optima has two such points); recorded with the study",
    ),
    workers: str = typer.Option("1", "--workers", help=WORKERS_HELP),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars or log lines"),
    log_format: str = typer.Option("text", "--log-format", help=LOG_FORMAT_HELP),
    yes: bool = typer.Option(False, "--yes", help=YES_HELP),
    as_json: bool = typer.Option(False, "--json", help=SUMMARY_JSON_HELP),
) -> None:
    """Grid-search an outer method on the frozen base: study {task}/{method}, 4 agents per point.

    Every point is evaluated exactly once, however many workers share the storage; the command
    returns when the whole grid is done."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import GridRequest

    request = GridRequest(
        task=task,
        method=method,
        freeze_at=freeze_at,
        storage=storage,
        preset=preset,
        chunk=chunk,
        seed=seed,
        with_zero=with_zero,
        workers=workers,
    )
    sweep_cmds.grid(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
def final(
    task: str = typer.Option(
        ...,
        "--task",
        help=TASK_HELP + "; with --hparams paper also a suite (brax, jumanji, "
        "minatar) or paper (all 14 paper tasks), trained in one command",
    ),
    method: str = typer.Option(
        "all",
        "--method",
        help=METHOD_HELP + " | all (the protocol's: baseline and the paper's outer methods) | "
        "coopt-METHOD (a `sweeper coopt METHOD` study's best trial)",
    ),
    seeds: int = typer.Option(
        64, "--seeds", help="fresh agents per method (seeds disjoint from tuning seeds)"
    ),
    trials: int | None = typer.Option(
        None,
        "--trials",
        help="baseline (and coopt-METHOD) final = best of the first "
        "N completed trials of its study (default 600; not with --hparams paper)",
    ),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    preset: str | None = typer.Option(
        None,
        "--preset",
        help="must equal the baseline study's preset (inherited); "
        "with --hparams paper the budget (default paper, priced first, see --yes)",
    ),
    hparams: str = typer.Option(
        "tuned",
        "--hparams",
        metavar="tuned|paper",
        help="tuned: each method's configuration as this storage's baseline study and grids chose it | paper: the "
        "paper's published base row plus the method's optimum (as `train --hparams paper`), no tuning needed, in "
        "studies {task}/{method}@paper that never mix with the tuned finals (methods: baseline, outer-lr, "
        "outer-nesterov, biased-init)",
    ),
    allow_partial: bool = typer.Option(
        False, "--allow-partial", help="use the best point of an unfinished grid"
    ),
    workers: str = typer.Option("1", "--workers", help=WORKERS_HELP),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars or log lines"),
    log_format: str = typer.Option("text", "--log-format", help=LOG_FORMAT_HELP),
    yes: bool = typer.Option(False, "--yes", help=YES_HELP),
    as_json: bool = typer.Option(False, "--json", help=SUMMARY_JSON_HELP),
) -> None:
    """Train each method's best configuration with fresh seeds (phase 'final').

    Seeds are claimed one by one, so concurrent commands split them; the configuration is stored
    with the study, and topping finals up with another one is refused. --hparams paper trains the
    paper's published rows instead, for a task, a suite or all 14 in one command."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import FinalRequest

    request = FinalRequest(
        task=task,
        method=method,
        seeds=seeds,
        trials=trials,
        storage=storage,
        preset=preset,
        allow_partial=allow_partial,
        workers=workers,
        hparams=hparams,
    )
    sweep_cmds.final(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
def pipeline(
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    preset: str | None = typer.Option(None, "--preset", help=DEFAULT_PRESET_HELP),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    trials: int | None = typer.Option(
        None, "--trials", help="baseline trials (default: the preset's, paper 600)"
    ),
    freeze_at: int | None = typer.Option(
        None, "--freeze-at", help="freeze point (default: the preset's, paper 500)"
    ),
    seeds: int | None = typer.Option(
        None, "--seeds", help="final agents per method (default: the preset's, paper 64)"
    ),
    chunk: str = typer.Option(
        "auto",
        "--chunk",
        metavar="N|auto",
        help=CHUNK_HELP + "; the finals train as many agents per program",
    ),
    seed: int = typer.Option(0, "--seed", help="TPE sampler seed"),
    set_: list[str] = typer.Option([], "--set", help="fix a non-searched setting for every agent"),
    max_failures: int | None = typer.Option(
        None, "--max-failures", help="baseline: stop after this many FAILed trials"
    ),
    pruner: str = typer.Option(
        "none", "--pruner", metavar="none|median|hyperband", help="baseline: " + PRUNER_HELP
    ),
    with_zero: bool = typer.Option(
        False, "--with-zero", help="grids: axes of momentum and bias lr start at 0.0"
    ),
    with_: list[str] = typer.Option([], "--with", metavar="METHOD", help=WITH_HELP),
    workers: str = typer.Option("1", "--workers", help=WORKERS_HELP),
    prefetch: bool | None = typer.Option(None, "--prefetch/--no-prefetch", help=PREFETCH_HELP),
    quiet: bool = typer.Option(False, "--quiet", help="no progress bars or log lines"),
    log_format: str = typer.Option("text", "--log-format", help=LOG_FORMAT_HELP),
    yes: bool = typer.Option(False, "--yes", help=YES_HELP),
    as_json: bool = typer.Option(
        False,
        "--json",
        help="end with one JSON document on stdout: per stage the trials, "
        "best values and final seeds (no summary lines)",
    ),
) -> None:
    """Baseline sweep, the three outer grids, then the finals; resumable at every stage."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import PipelineRequest

    request = PipelineRequest(
        task=task,
        preset=preset,
        storage=storage,
        trials=trials,
        freeze_at=freeze_at,
        seeds=seeds,
        chunk=chunk,
        seed=seed,
        sets=tuple(set_),
        max_failures=max_failures,
        pruner=pruner,
        with_zero=with_zero,
        also=tuple(with_),
        workers=workers,
        prefetch=prefetch,
    )
    sweep_cmds.pipeline(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
def plan(
    task: str = typer.Option(..., "--task", help=TASK_HELP),
    preset: str = typer.Option("paper", "--preset", help=PRESET_HELP),
    trials: int | None = typer.Option(
        None, "--trials", help="baseline trials (default: the preset's, paper 600)"
    ),
    freeze_at: int | None = typer.Option(
        None, "--freeze-at", help="freeze point (default: the preset's, paper 500)"
    ),
    seeds: int | None = typer.Option(
        None, "--seeds", help="final agents per method (default: the preset's, paper 64)"
    ),
    chunk: str = typer.Option("auto", "--chunk", metavar="N|auto", help=CHUNK_HELP),
    set_: list[str] = typer.Option([], "--set", help="fix a non-searched setting for every agent"),
    with_zero: bool = typer.Option(
        False, "--with-zero", help="grids: axes of momentum and bias lr start at 0.0"
    ),
    with_: list[str] = typer.Option([], "--with", metavar="METHOD", help=WITH_HELP),
    workers: str = typer.Option("1", "--workers", help=WORKERS_HELP),
    hparams: str = typer.Option(
        "tuned",
        "--hparams",
        metavar="tuned|paper",
        help="paper: price `final --hparams paper` instead (the paper's rows, no tuning; "
        "--task may be a suite or paper, --seeds default 64)",
    ),
    method: str = typer.Option(
        "all",
        "--method",
        help="with --hparams paper: the methods priced (baseline | "
        "outer-lr | outer-nesterov | biased-init | all)",
    ),
    as_json: bool = typer.Option(False, "--json", help="print the plan as JSON"),
    recalibrate: bool = typer.Option(
        False, "--recalibrate", help="measure this machine again (else the cached calibration)"
    ),
) -> None:
    """What `pipeline` with the same options would train: agents, env steps and compiled programs per
    stage, and the estimated wall time on this machine (from a short calibration, cached per host).
    With --hparams paper, what `final --hparams paper` would train, per task."""
    from sweeper.commands.plan import run_plan

    run_plan(
        task,
        preset,
        trials,
        freeze_at,
        seeds,
        chunk,
        set_,
        with_zero,
        workers,
        as_json,
        recalibrate,
        with_,
        hparams,
        method,
    )


@app.command()
def status(
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    task: list[str] = typer.Option(
        [], "--task", help="only these tasks' studies (repeatable; default all)"
    ),
    as_json: bool = typer.Option(False, "--json", help="one JSON list of the studies on stdout"),
) -> None:
    """Per study: trials complete / running / failed against the target, best value, ETA."""
    from sweeper.commands.status import run_status
    from sweeper.config import get_task

    for t in task:
        get_task(t)
    run_status(storage, task, as_json)


@app.command("export")
def export_(
    out: str = typer.Argument(
        ..., help="new file to write (SQLite, or JSON with --format marl-eval)"
    ),
    task: list[str] = typer.Option([], "--task", help="only these tasks (repeatable; default all)"),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    while_running: bool = typer.Option(
        False,
        "--while-running",
        help="PostgreSQL: export while workers train (what is finished; not a snapshot). "
        "SQLite storages are always exported from a consistent snapshot",
    ),
    format_: str = typer.Option(
        "sqlite",
        "--format",
        help="sqlite: the Optuna studies and results tables, for `sweeper import` | "
        "marl-eval: the final agents as marl-eval / Stoix JSON for rliable (metric episode_return; "
        "`report --bounds finals` gives marl-eval's numbers)",
    ),
    finals: str = typer.Option(
        "auto",
        "--finals",
        metavar="auto|tuned|paper",
        help="--format marl-eval: the final agents written, one kind (they share seeds): "
        "tuned | paper (`final --hparams paper`) | auto: tuned, or paper where the storage "
        "holds only those",
    ),
    as_json: bool = typer.Option(
        False, "--json", help="print the summary as one JSON document on stdout"
    ),
) -> None:
    """Write one SQLite file with the Optuna studies and the results tables, to share (or, with
    --format marl-eval, the final agents' evaluations as marl-eval JSON)."""
    from sweeper.commands.transfer import run_export

    run_export(out, task, storage, while_running, format_, as_json, finals)


@app.command("import")
def import_(
    path: str = typer.Argument(
        ..., help="a file made by `sweeper export`, or a plain Optuna SQLite storage"
    ),
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    as_json: bool = typer.Option(
        False, "--json", help="print the summary as one JSON document on stdout"
    ),
) -> None:
    """Merge a shared sweep file into the current storage (importing twice adds nothing).

    The file is read from a copy and checked completely before anything is written; a study of
    another group under one of your study names is refused."""
    from sweeper.commands.transfer import run_import

    run_import(path, storage, as_json)


@app.command()
def report(
    storage: str | None = typer.Option(None, "--storage", help=STORAGE_HELP),
    out: str = typer.Option("reports", "--out", help="output directory"),
    bounds: str = typer.Option(
        "data",
        "--bounds",
        help="data: min/max over every agent of the task (the paper's "
        "published bounds for a task without sweep agents) | paper: the paper's published bounds | "
        "finals: min/max over the final agents' returns and evaluations, as marl-eval "
        "normalises `export --format marl-eval`",
    ),
    reps: int = typer.Option(2000, "--reps", help="bootstrap repetitions for confidence intervals"),
    seed: int = typer.Option(0, "--seed", help="bootstrap random seed"),
    finals: str = typer.Option(
        "auto",
        "--finals",
        metavar="auto|tuned|paper",
        help="the final agents shown, never both kinds at once: tuned (studies "
        "{task}/{method}) | paper (`final --hparams paper`, studies {task}/{method}@paper) | "
        "auto: tuned, or paper where the storage holds only those",
    ),
    as_json: bool = typer.Option(
        False,
        "--json",
        help="print what was written (figures, tables, missing, notes, "
        "the output directory) as one JSON document on stdout",
    ),
) -> None:
    """The paper's analysis (rliable aggregates, probability of improvement, profiles, sensitivity, tables)."""
    from sweeper.commands.report import run_report

    run_report(storage, out, bounds, reps, seed, as_json=as_json, finals=finals)


def _check_environment() -> None:
    """Settings read from the environment, checked before any work (a UsageError names the allowed)."""
    from agents import program_store
    from sweeper.execution import levels

    try:
        levels.setting()
        program_store.max_bytes()
    except ValueError as e:
        raise UsageError(str(e)) from None


def main(argv: list[str] | None = None) -> None:
    """Entry point: one line and an exit code, no traceback, for user errors (2), sweeps that cannot
    go on (1) and SIGINT / SIGTERM (128 + the signal, after releasing running work)."""
    install_signal_handlers()
    try:
        _check_environment()
        code = app(args=argv, standalone_mode=False)
    except (
        typer.TyperException
    ) as e:  # the parser's refusals (a non-integer --trials ...): one line too
        if type(e).__name__ != "NoArgsIsHelpError":  # `sweeper` alone: its help is printed already
            typer.echo(f"error: {mask_password(option_error(e))}", err=True)
        sys.exit(getattr(e, "exit_code", 2))
    except typer.Abort:  # a question (``--yes``'s) answered with Ctrl-D
        typer.echo("error: aborted; nothing was started", err=True)
        sys.exit(1)
    except BrokenPipeError:  # `sweeper status | head`: the reader left; as click's standalone mode
        os.dup2(
            os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno()
        )  # no second error at exit's flush
        sys.exit(1)
    except UsageError as e:
        typer.echo(f"error: {mask_password(str(e))}", err=True)
        sys.exit(2)
    except SweepError as e:
        typer.echo(f"error: {mask_password(str(e))}", err=True)
        sys.exit(1)
    except Exception as e:
        line = _refusal(e)
        if line is None:
            raise
        typer.echo(
            f"error: {mask_password(line)}; everything stored before is kept (free space or fix the "
            "storage, then re-run the command)",
            err=True,
        )
        sys.exit(1)
    except Interrupted as e:
        typer.echo(
            f"interrupted by {e}: running work released; re-run the command to continue", err=True
        )
        sys.exit(128 + e.signum)
    if isinstance(code, int) and not isinstance(code, bool) and code:  # ``typer.Exit(code)``
        sys.exit(code)


def option_error(e: typer.TyperException) -> str:
    """The parser's refusal as one line, in the form of the commands' own (what is wrong, what is
    allowed): ``--trials 'nan' is not allowed; allowed: an integer (see `sweeper baseline --help`)``
    for a value of the wrong type, else click's message with where to look."""
    ctx = getattr(e, "ctx", None)
    where = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
    param = getattr(e, "param", None)
    cause = e.__cause__
    inputs = getattr(cause, "errors", None)
    if (
        isinstance(e, typer.BadParameter) and param is not None and callable(inputs)
    ):  # typer's pydantic check
        try:
            first = inputs()[0]
            given, kind, said = (
                first["input"],
                str(first.get("type", "")),
                str(first.get("msg", "")),
            )
        except (LookupError, TypeError, AttributeError):
            given = None
        if isinstance(given, str):
            allowed = next(
                (v for k, v in PARSED_AS.items() if kind.startswith(k)),
                said[0:1].lower() + said[1:],
            )
            name = max(getattr(param, "opts", None) or [param.name], key=len)
            return f"{name} {given!r} is not allowed; allowed: {allowed}{where}"
    return " ".join(e.format_message().split()) + where


PARSED_AS = {"int_": "an integer", "float_": "a number", "bool_": "true or false"}
"""What an option's value must be, by the kind of the parser's refusal (pydantic's error type)."""


def _refusal(e: BaseException) -> str | None:
    """One line for a write the storage or the disk refused (a full disk, a file turned
    read-only) where no stage could go on; None for any other error."""
    if isinstance(e, StorageError):
        return f"the storage refused the command: {e}"
    optuna = sys.modules.get("optuna")
    if optuna is not None and isinstance(e, optuna.exceptions.StorageInternalError):
        cause = e.__cause__ or e.__context__
        return (
            f"the storage refused the command: {describe_error(cause) if cause is not None else e}"
        )
    if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
        return f"{e.strerror}: {e.filename or ''}"
    return None


if __name__ == "__main__":
    main()
