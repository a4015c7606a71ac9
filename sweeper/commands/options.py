"""Every option of the command line, declared once: its flag, type, metavar and help, as a typer
``Annotated`` type that each command taking it names (``task: options.Task``). An option whose
help says something of its own in one command is a named variant here, beside the shared one.

The commands' defaults stay in their signatures (typer reads them there); a command's options
land in its request by name (``sweeper.stages.requests``), so a parameter is named as the
request's field (``sets`` for ``--set``, ``also`` for ``--with``). The run options
(:data:`RUN_OPTIONS`) every sweep command and ``plan`` take are added to each by
:func:`run_options`, so a new one is declared here alone.
"""

from __future__ import annotations

import functools
import inspect
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from studies import coopt, methods
from sweeper.errors import UsageError
from sweeper.state import study_files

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
    "chunk of finals | json: one JSON object per event (study, kind, done, total, value, elapsed_s, "
    "eta_s), and every other line as one (kind line or diagnostic, text)"
)
PRESET_HELP = (
    "budget per agent: paper (1e7 steps, 20 x 128-episode evals, 1280 final episodes) | quick (a CPU "
    "try) | demo (make demo) | smoke (4096 steps, for tests); the counts (--trials, --seeds) are the "
    "command's own, so a run's length is the preset's and theirs (`sweeper plan` prices it)"
)
DEFAULT_PRESET_HELP = (
    PRESET_HELP
    + " (default paper; at any preset, a run over an hour on this machine asks first, see --yes)"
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
    "start without asking where the estimated wall time (as `sweeper plan` prices it) exceeds an hour, "
    "whatever the preset (off a terminal such a run is refused without --yes)"
)
MAX_FAILURES_HELP = "stop after this many FAILed trials (an agent never had a finite evaluation); default: the target"
TUNING_SET_HELP = "fix a non-searched setting for every trial, e.g. hidden_size=64"
COOPT_SET_HELP = "fix a setting for every trial (a fixed searched dimension is not searched), e.g. hidden_size=64"
TUNING_TRIALS_HELP = "target number of COMPLETE trials (re-running resumes, never exceeds it)"
COOPT_TRIALS_HELP = (
    "target number of COMPLETE trials, as the baseline's (re-running resumes, never exceeds it)"
)
FINAL_TRIALS_HELP = (
    "baseline (and coopt-METHOD) final = best of the first N completed trials of its study "
    "(default 600; not with --hparams paper)"
)
FINAL_TASK_HELP = (
    TASK_HELP
    + "; with --hparams paper also a suite (brax, jumanji, minatar) or paper (all 14 paper "
    "tasks), trained in one command"
)
FINAL_METHOD_HELP = (
    METHOD_HELP + " | all (the protocol's: baseline and the paper's outer methods) | "
    "coopt-METHOD (a `sweeper coopt METHOD` study's best trial)"
)
FINAL_PRESET_HELP = (
    "must equal the baseline study's preset (inherited); with --hparams paper the budget (default "
    "paper); priced first at any preset, see --yes"
)
FINAL_HPARAMS_HELP = (
    "tuned: each method's configuration as this storage's baseline study and grids chose it | paper: the "
    "paper's published base row plus the method's optimum (as `train --hparams paper`), no tuning needed, in "
    "studies {task}/{method}@paper that never mix with the tuned finals (methods: baseline, outer-lr, "
    "outer-nesterov, biased-init)"
)
PIPELINE_JSON_HELP = (
    "end with one JSON document on stdout: per stage the trials, best values and final seeds (no "
    "summary lines)"
)
GRID_WITH_ZERO_HELP = (
    "start the Nesterov momentum and bias learning-rate axes at 0.0 (the paper's table of optima has "
    "two such points); recorded with the study"
)
TRAIN_HPARAMS_HELP = (
    "default: library defaults with task overrides | paper: the paper's tuned base row for the task "
    "(the best of its first 500 baseline trials, the outer methods' base, not the final baseline, which the "
    "paper does not publish; values rounded as printed, e.g. gamma 1.00) plus the method's published optimum"
)
PLAN_HPARAMS_HELP = (
    "paper: price `final --hparams paper` instead (the paper's rows, no tuning; --task may be a suite "
    "or paper, --seeds default 64)"
)
PLAN_METHOD_HELP = "with --hparams paper: the methods priced (baseline | outer-lr | outer-nesterov | biased-init | all)"
BOUNDS_HELP = (
    "data: min/max over every agent of the task (the paper's published bounds for a task without sweep "
    "agents) | paper: the paper's published bounds | finals: min/max over the final agents' returns and "
    "evaluations, as marl-eval normalises `export --format marl-eval`"
)
EXPORT_FORMAT_HELP = (
    "sqlite: the Optuna studies and results tables, for `sweeper import` | marl-eval: the final agents "
    "as marl-eval / Stoix JSON for rliable (metric episode_return; `report --bounds finals` gives "
    "marl-eval's numbers)"
)
EXPORT_FINALS_HELP = (
    "--format marl-eval: the final agents written, one kind (they share seeds): tuned | paper (`final "
    "--hparams paper`) | auto: tuned, or paper where the storage holds only those"
)
REPORT_FINALS_HELP = (
    "the final agents shown, never both kinds at once: tuned (studies {task}/{method}) | paper (`final "
    "--hparams paper`, studies {task}/{method}@paper) | auto: tuned, or paper where the storage holds "
    "only those"
)

# -------------------------------------------------------------------------- where and how a run goes
Task = Annotated[str, typer.Option("--task", help=TASK_HELP)]
TasksFrom = Annotated[
    list[str],
    typer.Option(
        "--tasks-from",
        metavar="MODULE",
        help="import this module first: its register_task calls add your own environments' tasks "
        "(repeatable; before the command: `sweeper --tasks-from mypkg.tasks pipeline ...`; also "
        "$SWEEPER_TASK_MODULES, comma-separated, and the sweeper.tasks entry points)",
    ),
]
Storage = Annotated[str | None, typer.Option("--storage", help=STORAGE_HELP)]
Workers = Annotated[str, typer.Option("--workers", help=WORKERS_HELP)]
Prefetch = Annotated[bool | None, typer.Option("--prefetch/--no-prefetch", help=PREFETCH_HELP)]
Quiet = Annotated[bool, typer.Option("--quiet", help="no progress bars or log lines")]
LogFormat = Annotated[str, typer.Option("--log-format", help=LOG_FORMAT_HELP)]
Yes = Annotated[bool, typer.Option("--yes", help=YES_HELP)]
SummaryJson = Annotated[bool, typer.Option("--json", help=SUMMARY_JSON_HELP)]
PipelineJson = Annotated[bool, typer.Option("--json", help=PIPELINE_JSON_HELP)]

# -------------------------------------------------------------------------- the budget and its targets
Preset = Annotated[str, typer.Option("--preset", help=PRESET_HELP)]
DefaultPreset = Annotated[str | None, typer.Option("--preset", help=DEFAULT_PRESET_HELP)]
CooptPreset = Annotated[
    str | None,
    typer.Option(
        "--preset",
        help=DEFAULT_PRESET_HELP + "; must equal the baseline study's where there is one",
    ),
]
InheritedPreset = Annotated[
    str | None,
    typer.Option("--preset", help="must equal the baseline study's preset (inherited)"),
]
FinalPreset = Annotated[str | None, typer.Option("--preset", help=FINAL_PRESET_HELP)]
TuningTrials = Annotated[int, typer.Option("--trials", help=TUNING_TRIALS_HELP)]
CooptTrials = Annotated[int, typer.Option("--trials", help=COOPT_TRIALS_HELP)]
FinalTrials = Annotated[int | None, typer.Option("--trials", help=FINAL_TRIALS_HELP)]
PipelineTrials = Annotated[
    int | None,
    typer.Option("--trials", help="baseline trials (default: the preset's, paper 600)"),
]
FreezeAt = Annotated[
    int, typer.Option("--freeze-at", help="base = best of the first N completed baseline trials")
]
PipelineFreezeAt = Annotated[
    int | None,
    typer.Option("--freeze-at", help="freeze point (default: the preset's, paper 500)"),
]
PipelineSeeds = Annotated[
    int | None,
    typer.Option("--seeds", help="final agents per method (default: the preset's, paper 64)"),
]
FinalSeeds = Annotated[
    int,
    typer.Option("--seeds", help="fresh agents per method (seeds disjoint from tuning seeds)"),
]
Chunk = Annotated[str, typer.Option("--chunk", metavar="N|auto", help=CHUNK_HELP)]
PipelineChunk = Annotated[
    str,
    typer.Option(
        "--chunk",
        metavar="N|auto",
        help=CHUNK_HELP + "; the finals train as many agents per program",
    ),
]

# -------------------------------------------------------------------------- what is searched
TuningSeed = Annotated[
    int, typer.Option("--seed", help="TPE sampler seed (also seeds the agents' seeds)")
]
PipelineSeed = Annotated[int, typer.Option("--seed", help="TPE sampler seed")]
GridSeed = Annotated[
    int | None,
    typer.Option(
        "--seed", help="seeds the points' agent seeds (default: the baseline study's --seed)"
    ),
]
TuningSets = Annotated[list[str], typer.Option("--set", help=TUNING_SET_HELP)]
CooptSets = Annotated[list[str], typer.Option("--set", help=COOPT_SET_HELP)]
PipelineSets = Annotated[
    list[str], typer.Option("--set", help="fix a non-searched setting for every agent")
]
MaxFailures = Annotated[int | None, typer.Option("--max-failures", help=MAX_FAILURES_HELP)]
PipelineMaxFailures = Annotated[
    int | None,
    typer.Option("--max-failures", help="baseline: stop after this many FAILed trials"),
]
Pruner = Annotated[str, typer.Option("--pruner", metavar="none|median|hyperband", help=PRUNER_HELP)]
PipelinePruner = Annotated[
    str,
    typer.Option("--pruner", metavar="none|median|hyperband", help="baseline: " + PRUNER_HELP),
]
WithZero = Annotated[
    bool,
    typer.Option("--with-zero", help="grids: axes of momentum and bias lr start at 0.0"),
]
GridWithZero = Annotated[bool, typer.Option("--with-zero", help=GRID_WITH_ZERO_HELP)]
With = Annotated[list[str], typer.Option("--with", metavar="METHOD", help=WITH_HELP)]

# -------------------------------------------------------------------------- one command's own
TrainMethod = Annotated[str, typer.Option("--method", help=METHOD_HELP)]
FinalTask = Annotated[str, typer.Option("--task", help=FINAL_TASK_HELP)]
FinalMethod = Annotated[str, typer.Option("--method", help=FINAL_METHOD_HELP)]
FinalHparams = Annotated[
    str, typer.Option("--hparams", metavar="tuned|paper", help=FINAL_HPARAMS_HELP)
]
AllowPartial = Annotated[
    bool, typer.Option("--allow-partial", help="use the best point of an unfinished grid")
]
Timesteps = Annotated[
    int | None,
    typer.Option("--timesteps", help="transitions per agent (default: the preset's)"),
]
TrainSeeds = Annotated[
    int,
    typer.Option("--seeds", help="number of agents, trained together in one vmapped program"),
]
TrainSeed = Annotated[int, typer.Option("--seed", help="first seed; agents use seed, seed+1, ...")]
TrainSets = Annotated[
    list[str], typer.Option("--set", help="override a hyperparameter: name=value (repeatable)")
]
TrainHparams = Annotated[str, typer.Option("--hparams", help=TRAIN_HPARAMS_HELP)]
TrainOut = Annotated[
    str | None, typer.Option("--out", help="also write the results as JSON to this file")
]
TrainJson = Annotated[
    bool,
    typer.Option("--json", help="print the results as one JSON document on stdout (no table)"),
]
TrainQuiet = Annotated[bool, typer.Option("--quiet", help="no progress bar or log lines")]
TrainLogFormat = Annotated[
    str,
    typer.Option(
        "--log-format",
        help="text: a bar on a terminal, otherwise (a batch job's log) one line per evaluation | "
        "json: one JSON object per evaluation (kind, task, method, done, total, step, value, "
        "returns, elapsed_s, eta_s) and every other line as JSON",
    ),
]
TrainStorage = Annotated[
    str | None,
    typer.Option(
        "--storage",
        help="where the agents are recorded (phase 'adhoc'); default data/sweeps.db or $SWEEPER_STORAGE",
    ),
]
Record = Annotated[
    bool, typer.Option("--record/--no-record", help="record the agents in the results database")
]
Checkpoint = Annotated[
    str | None,
    typer.Option(
        "--checkpoint",
        help="save the whole training state here after every evaluation interval; re-running the "
        "same command resumes from it (for long runs that may be preempted)",
    ),
]
PlanHparams = Annotated[
    str, typer.Option("--hparams", metavar="tuned|paper", help=PLAN_HPARAMS_HELP)
]
PlanMethod = Annotated[str, typer.Option("--method", help=PLAN_METHOD_HELP)]
PlanJson = Annotated[bool, typer.Option("--json", help="print the plan as JSON")]
Recalibrate = Annotated[
    bool,
    typer.Option("--recalibrate", help="measure this machine again (else the cached calibration)"),
]
TasksJson = Annotated[bool, typer.Option("--json", help="one JSON list of the tasks on stdout")]
StatusTasks = Annotated[
    list[str],
    typer.Option("--task", help="only these tasks' studies (repeatable; default all)"),
]
StatusJson = Annotated[bool, typer.Option("--json", help="one JSON list of the studies on stdout")]
ExportOut = Annotated[
    str,
    typer.Argument(
        metavar="OUT", help="new file to write (SQLite, or JSON with --format marl-eval)"
    ),
]
ExportTasks = Annotated[
    list[str], typer.Option("--task", help="only these tasks (repeatable; default all)")
]
WhileRunning = Annotated[
    bool,
    typer.Option(
        "--while-running",
        help="PostgreSQL: export while workers train (what is finished; not a snapshot). SQLite "
        "storages are always exported from a consistent snapshot",
    ),
]
ExportFormat = Annotated[str, typer.Option("--format", help=EXPORT_FORMAT_HELP)]
ExportFinals = Annotated[
    str, typer.Option("--finals", metavar="auto|tuned|paper", help=EXPORT_FINALS_HELP)
]
TransferJson = Annotated[
    bool, typer.Option("--json", help="print the summary as one JSON document on stdout")
]
ImportPath = Annotated[
    str,
    typer.Argument(
        metavar="PATH", help="a file made by `sweeper export`, or a plain Optuna SQLite storage"
    ),
]
ReportOut = Annotated[str, typer.Option("--out", help="output directory")]
Bounds = Annotated[str, typer.Option("--bounds", help=BOUNDS_HELP)]
Reps = Annotated[int, typer.Option("--reps", help="bootstrap repetitions for confidence intervals")]
ReportSeed = Annotated[int, typer.Option("--seed", help="bootstrap random seed")]
ReportFinals = Annotated[
    str, typer.Option("--finals", metavar="auto|tuned|paper", help=REPORT_FINALS_HELP)
]
ReportJson = Annotated[
    bool,
    typer.Option(
        "--json",
        help="print what was written (figures, tables, missing, notes, the output directory) as "
        "one JSON document on stdout",
    ),
]
CooptMethod = Annotated[
    str,
    typer.Argument(
        metavar="METHOD",
        help="the outer method co-optimised with the base: " + " | ".join(methods.OUTER_METHODS),
    ),
]
GridMethod = Annotated[str, typer.Argument(metavar="METHOD", help=methods.choices(outer_only=True))]


# -------------------------------------------------------------------------- every sweep's run options
STOP_AFTER_HELP = (
    "stop claiming new trials, grid points and final seeds once this much wall time has passed since "
    "the command started: 90m, 3h, 1h30m, or seconds; the ones in flight finish and are stored, and "
    "running the same command again resumes (to end before a batch job's time limit); plan: how much "
    "of the planned work fits in it"
)
StopAfter = Annotated[
    str | None, typer.Option("--stop-after", metavar="TIME", help=STOP_AFTER_HELP)
]

RUN_OPTIONS: dict[str, tuple[Any, Any]] = {"stop_after": (StopAfter, None)}
"""The options every sweep command takes, and ``plan``, which prices the same run: by parameter
name (the field of ``sweeper.stages.requests.Where`` it fills, one of ``RUN_FIELDS``), its type
(one of this module's) and its default. Each follows the command's own options."""

F = TypeVar("F", bound=Callable[..., Any])


def run_options(command: F) -> F:
    """``command`` (its last parameter ``**run``) taking :data:`RUN_OPTIONS` too, and ``--config``
    (:func:`read_config`): the signature typer reads gains them after the command's own options,
    ``run`` receives the run options' values (``--config`` has done its work when it is parsed,
    but for the studies the command opens, which record the file: ``sweeper.state.study_files``)."""
    signature = inspect.signature(command, eval_str=True)
    own = [p for p in signature.parameters.values() if p.kind is not p.VAR_KEYWORD]
    kinds = {name: kind for name, (kind, _) in RUN_OPTIONS.items()} | {"config": ConfigFile}
    added = [
        inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=kind)
        for name, (kind, default) in [*RUN_OPTIONS.items(), ("config", (ConfigFile, None))]
    ]

    @functools.wraps(command)
    def with_config(*args: Any, **kwargs: Any) -> Any:
        path = kwargs.pop("config", None)
        with study_files.recording(None if path is None else _study_file(path)):
            return command(*args, **kwargs)  # the studies it opens record the file

    with_config.__signature__ = signature.replace(parameters=[*own, *added])  # type: ignore[attr-defined]
    with_config.__annotations__ = {**command.__annotations__, **kinds}
    return with_config  # type: ignore[return-value]


def _flag_names(command: Any) -> tuple[dict[str, str], list[str]]:
    """The names a study file may give ``command``'s options: their flags without the dashes
    (``freeze-at``, ``set``, ``with``, ``json``; what a refusal lists), also with underscores, and
    their parameter names (``freeze_at``, ``sets``), each to its parameter name."""
    names: dict[str, str] = {}
    flags: list[str] = []
    for param in command.params:
        if param.name is None or param.name in ("config", "help"):
            continue
        names[param.name] = param.name
        for flag in getattr(param, "opts", ()):
            if flag.startswith("--"):
                flags.append(flag[2:])
                names[flag[2:]] = names[flag[2:].replace("-", "_")] = param.name
    return names, sorted(flags)


def read_config(ctx: typer.Context, param: Any, value: Path | None) -> Path | None:
    """``--config FILE``: the TOML file's keys become the command's defaults (``ctx.default_map``),
    so flags on the command line override them; a key that is not one of the command's options is
    refused, naming the allowed ones, and so is a file over ``study_files.MAX_BYTES`` (exit 2, one
    line, before anything is opened)."""
    if value is None or ctx.resilient_parsing:
        return value
    try:
        text = value.read_text()
        table = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as e:
        raise typer.BadParameter(f"{value}: cannot be read ({e})", ctx, param) from None
    except tomllib.TOMLDecodeError as e:
        raise typer.BadParameter(f"{value} is not TOML ({e})", ctx, param) from None
    if len(text.encode()) > study_files.MAX_BYTES:
        raise typer.BadParameter(
            f"{value} is {len(text.encode()):,} bytes, which the studies would record whole; "
            f"allowed: a study file of at most {study_files.MAX_BYTES:,} bytes",
            ctx,
            param,
        )
    names, flags = _flag_names(ctx.command)
    unknown = sorted(k for k in table if k not in names)
    if unknown:
        raise typer.BadParameter(
            f"{value}: {', '.join(unknown)} is not an option of `sweeper {ctx.info_name}`; "
            f"allowed: {', '.join(flags)}",
            ctx,
            param,
        )
    ctx.default_map = {**(ctx.default_map or {}), **{names[k]: v for k, v in table.items()}}
    return value


def _study_file(path: Path) -> study_files.StudyFile:
    """The study file :func:`read_config` applied, as the studies record it (read again once the
    options are parsed: a file gone or broken meanwhile is refused)."""
    try:
        text = path.read_text()
        return study_files.StudyFile.of(path, text)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise UsageError(f"--config {path}: cannot be read again ({e})") from None


CONFIG_HELP = (
    'a study file (TOML): any of this command\'s options as keys (e.g. task = "hopper", trials = '
    '600, set = ["num_envs=64"]); options on the command line override it; an unknown key is refused'
)
ConfigFile = Annotated[
    Path | None,
    typer.Option("--config", metavar="FILE", help=CONFIG_HELP, is_eager=True, callback=read_config),
]
