"""The ``sweeper`` command line (typer). Each command delegates to a module of its own."""

from __future__ import annotations

import errno
import os
import sys

import typer

from db.storage import StorageError, describe_error, mask_password
from sweeper.commands import options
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
    tasks_from: options.TasksFrom = [],  # noqa: B006 (typer copies it)
) -> None:
    """Hyperparameter sweeps and benchmarks of PPO and outer-PPO agents (JAX)."""
    if tasks_from:
        from studies import custom_tasks

        try:
            custom_tasks.use_modules(tasks_from)
        except custom_tasks.TaskError as e:
            raise UsageError(f"--tasks-from: {e}") from None


@app.command()
def train(
    task: options.Task,
    method: options.TrainMethod = "baseline",
    preset: options.Preset = "quick",
    timesteps: options.Timesteps = None,
    seeds: options.TrainSeeds = 1,
    seed: options.TrainSeed = 0,
    sets: options.TrainSets = [],  # noqa: B006 (typer copies it)
    hparams: options.TrainHparams = "default",
    json_path: options.TrainOut = None,
    as_json: options.TrainJson = False,
    quiet: options.TrainQuiet = False,
    storage: options.TrainStorage = None,
    record: options.Record = True,
    checkpoint: options.Checkpoint = None,
    log_format: options.TrainLogFormat = "text",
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
        sets,
        hparams,
        json_path,
        quiet,
        storage,
        record,
        checkpoint,
        as_json=as_json,
        log_format=log_format,
    )


@app.command()
def tasks(as_json: options.TasksJson = False) -> None:
    """List every task: suite, environment id, observation and action shapes, network, time limit."""
    from sweeper.commands.tasks import run_tasks

    run_tasks(as_json)


@app.command()
@options.run_options
def baseline(
    task: options.Task,
    trials: options.TuningTrials = 600,
    storage: options.Storage = None,
    preset: options.DefaultPreset = None,
    seed: options.TuningSeed = 0,
    sets: options.TuningSets = [],  # noqa: B006 (typer copies it)
    max_failures: options.MaxFailures = None,
    pruner: options.Pruner = "none",
    workers: options.Workers = "1",
    prefetch: options.Prefetch = None,
    quiet: options.Quiet = False,
    log_format: options.LogFormat = "text",
    yes: options.Yes = False,
    as_json: options.SummaryJson = False,
    **run: object,
) -> None:
    """Optuna TPE over the paper's search space: study {task}/baseline, 4 agents per trial.

    Run the same command on several machines against one PostgreSQL --storage to share the work;
    together they stop at exactly --trials COMPLETE trials."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import TuningRequest

    request = TuningRequest.of(locals(), run)
    sweep_cmds.baseline(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command("coopt")
@options.run_options
def coopt_(
    method: options.CooptMethod,
    task: options.Task,
    trials: options.CooptTrials = 600,
    storage: options.Storage = None,
    preset: options.CooptPreset = None,
    seed: options.TuningSeed = 0,
    sets: options.CooptSets = [],  # noqa: B006 (typer copies it)
    max_failures: options.MaxFailures = None,
    pruner: options.Pruner = "none",
    workers: options.Workers = "1",
    prefetch: options.Prefetch = None,
    quiet: options.Quiet = False,
    log_format: options.LogFormat = "text",
    yes: options.Yes = False,
    as_json: options.SummaryJson = False,
    **run: object,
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

    request = TuningRequest.of({**locals(), "outer": method}, run)
    sweep_cmds.baseline(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
@options.run_options
def grid(
    method: options.GridMethod,
    task: options.Task,
    freeze_at: options.FreezeAt = 500,
    storage: options.Storage = None,
    preset: options.InheritedPreset = None,
    chunk: options.Chunk = "auto",
    seed: options.GridSeed = None,
    with_zero: options.GridWithZero = False,
    workers: options.Workers = "1",
    quiet: options.Quiet = False,
    log_format: options.LogFormat = "text",
    yes: options.Yes = False,
    as_json: options.SummaryJson = False,
    **run: object,
) -> None:
    """Grid-search an outer method on the frozen base: study {task}/{method}, 4 agents per point.

    Every point is evaluated exactly once, however many workers share the storage; the command
    returns when the whole grid is done."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import GridRequest

    request = GridRequest.of(locals(), run)
    sweep_cmds.grid(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
@options.run_options
def final(
    task: options.FinalTask,
    method: options.FinalMethod = "all",
    seeds: options.FinalSeeds = 64,
    trials: options.FinalTrials = None,
    storage: options.Storage = None,
    preset: options.FinalPreset = None,
    hparams: options.FinalHparams = "tuned",
    allow_partial: options.AllowPartial = False,
    workers: options.Workers = "1",
    quiet: options.Quiet = False,
    log_format: options.LogFormat = "text",
    yes: options.Yes = False,
    as_json: options.SummaryJson = False,
    **run: object,
) -> None:
    """Train each method's best configuration with fresh seeds (phase 'final').

    Seeds are claimed one by one, so concurrent commands split them; the configuration is stored
    with the study, and topping finals up with another one is refused. --hparams paper trains the
    paper's published rows instead, for a task, a suite or all 14 in one command."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import FinalRequest

    request = FinalRequest.of(locals(), run)
    sweep_cmds.final(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
@options.run_options
def pipeline(
    task: options.Task,
    preset: options.DefaultPreset = None,
    storage: options.Storage = None,
    trials: options.PipelineTrials = None,
    freeze_at: options.PipelineFreezeAt = None,
    seeds: options.PipelineSeeds = None,
    chunk: options.PipelineChunk = "auto",
    seed: options.PipelineSeed = 0,
    sets: options.PipelineSets = [],  # noqa: B006 (typer copies it)
    max_failures: options.PipelineMaxFailures = None,
    pruner: options.PipelinePruner = "none",
    with_zero: options.WithZero = False,
    also: options.With = [],  # noqa: B006 (typer copies it)
    workers: options.Workers = "1",
    prefetch: options.Prefetch = None,
    quiet: options.Quiet = False,
    log_format: options.LogFormat = "text",
    yes: options.Yes = False,
    as_json: options.PipelineJson = False,
    **run: object,
) -> None:
    """Baseline sweep, the three outer grids, then the finals; resumable at every stage."""
    from sweeper.commands import sweep as sweep_cmds
    from sweeper.stages.requests import PipelineRequest

    request = PipelineRequest.of(locals(), run)
    sweep_cmds.pipeline(request, console.View(quiet, log_format), yes=yes, as_json=as_json)


@app.command()
@options.run_options
def plan(
    task: options.Task,
    preset: options.Preset = "paper",
    trials: options.PipelineTrials = None,
    freeze_at: options.PipelineFreezeAt = None,
    seeds: options.PipelineSeeds = None,
    chunk: options.Chunk = "auto",
    sets: options.PipelineSets = [],  # noqa: B006 (typer copies it)
    with_zero: options.WithZero = False,
    also: options.With = [],  # noqa: B006 (typer copies it)
    workers: options.Workers = "1",
    hparams: options.PlanHparams = "tuned",
    method: options.PlanMethod = "all",
    as_json: options.PlanJson = False,
    recalibrate: options.Recalibrate = False,
    **run: object,
) -> None:
    """What `pipeline` with the same options would train: agents, env steps and compiled programs per
    stage, and the estimated wall time on this machine (from a short calibration, cached per host).
    With --hparams paper, what `final --hparams paper` would train, per task."""
    from sweeper.commands.plan import run_plan
    from sweeper.stages.requests import PipelineRequest

    run_plan(PipelineRequest.of(locals(), run), hparams, method, as_json, recalibrate)


@app.command()
def status(
    storage: options.Storage = None,
    task: options.StatusTasks = [],  # noqa: B006 (typer copies it)
    as_json: options.StatusJson = False,
) -> None:
    """Per study: trials complete / running / failed against the target, best value, ETA."""
    from sweeper.commands.status import run_status
    from sweeper.config import get_task

    for t in task:
        get_task(t)
    run_status(storage, task, as_json)


@app.command("export")
def export_(
    out: options.ExportOut,
    task: options.ExportTasks = [],  # noqa: B006 (typer copies it)
    storage: options.Storage = None,
    while_running: options.WhileRunning = False,
    format_: options.ExportFormat = "sqlite",
    finals: options.ExportFinals = "auto",
    as_json: options.TransferJson = False,
) -> None:
    """Write one SQLite file with the Optuna studies and the results tables, to share (or, with
    --format marl-eval, the final agents' evaluations as marl-eval JSON)."""
    from sweeper.commands.transfer import run_export

    run_export(out, task, storage, while_running, format_, as_json, finals)


@app.command("import")
def import_(
    path: options.ImportPath,
    storage: options.Storage = None,
    as_json: options.TransferJson = False,
) -> None:
    """Merge a shared sweep file into the current storage (importing twice adds nothing).

    The file is read from a copy and checked completely before anything is written; a study of
    another group under one of your study names is refused."""
    from sweeper.commands.transfer import run_import

    run_import(path, storage, as_json)


@app.command()
def report(
    storage: options.Storage = None,
    out: options.ReportOut = "reports",
    bounds: options.Bounds = "data",
    reps: options.Reps = 2000,
    seed: options.ReportSeed = 0,
    finals: options.ReportFinals = "auto",
    as_json: options.ReportJson = False,
) -> None:
    """The paper's analysis (rliable aggregates, probability of improvement, profiles, sensitivity, tables)."""
    from sweeper.commands.report import run_report

    run_report(storage, out, bounds, reps, seed, as_json=as_json, finals=finals)


def _check_environment() -> None:
    """Settings read from the environment, checked before any work (a UsageError names the allowed)."""
    from agents import program_store
    from studies import custom_tasks
    from sweeper import trackers
    from sweeper.execution import levels

    try:
        levels.setting()
        program_store.max_bytes()
    except ValueError as e:
        raise UsageError(str(e)) from None
    trackers.directory()
    try:
        custom_tasks.load_environment()  # $SWEEPER_TASK_MODULES and the sweeper.tasks entry points
    except custom_tasks.TaskError as e:
        raise UsageError(f"{custom_tasks.ENV_VAR}: {e}") from None


def main(argv: list[str] | None = None) -> None:
    """Entry point: one line and an exit code, no traceback, for user errors (2), sweeps that cannot
    go on (1) and SIGINT / SIGTERM (128 + the signal, after releasing running work)."""
    install_signal_handlers()
    as_json = console.wants_json_log(sys.argv[1:] if argv is None else argv)

    def say(text: str) -> None:  # the exit's one line (a JSON object with --log-format json)
        if as_json:
            console.json_event({"kind": "exit", "text": text})
        else:
            typer.echo(text, err=True)

    try:
        _check_environment()
        code = app(args=argv, standalone_mode=False)
    except (
        typer.TyperException
    ) as e:  # the parser's refusals (a non-integer --trials ...): one line too
        if type(e).__name__ != "NoArgsIsHelpError":  # `sweeper` alone: its help is printed already
            say(f"error: {mask_password(option_error(e))}")
        sys.exit(getattr(e, "exit_code", 2))
    except typer.Abort:  # a question (``--yes``'s) answered with Ctrl-D
        say("error: aborted; nothing was started")
        sys.exit(1)
    except BrokenPipeError:  # `sweeper status | head`: the reader left; as click's standalone mode
        os.dup2(
            os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno()
        )  # no second error at exit's flush
        sys.exit(1)
    except UsageError as e:
        say(f"error: {mask_password(str(e))}")
        sys.exit(2)
    except SweepError as e:
        say(f"error: {mask_password(str(e))}")
        sys.exit(1)
    except Exception as e:
        line = _refusal(e)
        if line is None:
            raise
        say(
            f"error: {mask_password(line)}; everything stored before is kept (free space or fix the "
            "storage, then re-run the command)"
        )
        sys.exit(1)
    except Interrupted as e:
        say(f"interrupted by {e}: running work released; re-run the command to continue")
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
