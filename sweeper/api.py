"""The Python API: train agents, read a storage's results and studies, write the report, from a
script or a notebook, with what the CLI does and without printing.

    import sweeper.api as sw            # before any JAX work: it sets up one XLA:CPU device per core
    result = sw.train("cartpole", preset="smoke", seeds=2)
    sw.runs(task="cartpole", phase="final")   # the results table; sw.studies(): one row per study
    sw.pipeline("cartpole", preset="quick")   # baseline, the three grids, finals: pipeline --json's document
    sw.report(out="reports")            # analysis.report.ReportSummary
    sw.register_task("mine", "mypkg.envs:make", "gymnax", 200)   # your own environment's task

Bad arguments raise :class:`ArgumentError` (a ``ValueError``) with the command's one-line message;
nothing is printed unless asked (``progress=True``), and diagnostics come back as ``warnings``.
Importing this module sets up the CPU devices before JAX starts (docs/decisions/sweeper.md).
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from studies import custom_tasks
from sweeper import limits
from sweeper.errors import UsageError
from sweeper.execution import runner

if TYPE_CHECKING:
    import pandas as pd

    from analysis.report import ReportSummary

__all__ = [
    "ArgumentError",
    "DeviceWarning",
    "TrainResult",
    "baseline",
    "coopt",
    "final",
    "grid",
    "pipeline",
    "register_task",
    "report",
    "runs",
    "studies",
    "train",
]

RUN_FILTERS: tuple[str, ...] = ("task", "method", "phase", "study_name")
"""The filters of :func:`runs` (each an exact match on that column)."""
STUDY_COLUMNS: tuple[str, ...] = (
    "name",
    "task",
    "method",
    "preset",
    "complete",
    "target",
    "running",
    "waiting",
    "failed",
    "best",
    "finals",
    "eta",
    "eta_s",
)
"""The columns of :func:`studies` (see there)."""
CURVE_COLUMNS: tuple[str, ...] = ("seed", "step", "mean_return")


class ArgumentError(UsageError, ValueError):
    """A bad argument: the message is the CLI's one line (it names CLI options, ``--seeds`` for
    ``seeds=``), naming what is wrong and what is allowed. Nothing was trained or written."""


class _TaskArgumentError(ArgumentError, custom_tasks.TaskError):
    """``register_task``'s refusal: an ArgumentError that a task module's loader reports as its own."""


class DeviceWarning(RuntimeWarning):
    """JAX started before ``sweeper.api`` could set up its devices: training uses fewer than wanted."""


@contextlib.contextmanager
def _arguments() -> Iterator[None]:
    """The commands' ``UsageError`` as :class:`ArgumentError`."""
    try:
        yield
    except ArgumentError:
        raise
    except UsageError as e:
        raise ArgumentError(str(e)) from None


try:
    runner.configure_devices()  # before the caller's JAX work, if this import comes first
except ValueError:
    pass  # a bad SWEEPER_XLA_CPU_DEVICES: ``train`` raises it as an ArgumentError

_device_warned = False


def _check_devices() -> int:
    """Start JAX on this process's devices; warn once if JAX started with fewer than wanted. The count."""
    global _device_warned
    try:
        d = runner.devices()
    except ValueError as e:  # SWEEPER_XLA_CPU_DEVICES
        raise ArgumentError(str(e)) from None
    if d.count < d.wanted and not _device_warned:
        _device_warned = True
        warnings.warn(
            f"JAX was started before sweeper.api could set up its devices: training runs on the {d.count} "
            f"{d.platform.upper()} device(s) JAX has instead of {d.wanted} (SWEEPER_XLA_CPU_DEVICES, default one "
            f"per core), so its agents train on {d.count} of {d.wanted} cores; import sweeper.api before any JAX "
            f"work (in a notebook: restart the kernel and import it first), or start Python with "
            f"XLA_FLAGS=--xla_force_host_platform_device_count={d.wanted}",
            DeviceWarning,
            stacklevel=3,
        )
    return d.count


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` trained: ``sweeper train --json``'s fields, with the curves as a frame.

    seeds / final_returns / status: per agent, in order; a final return is the final evaluation
      (mean absolute return over the preset's final episodes) of the agent's best evaluated
      parameters, NaN where no evaluation was ever finite; status 'ok' | 'diverged'.
    curves: one row per evaluation per agent, columns ``seed`` (int), ``step`` (env steps of that
      agent so far, int), ``mean_return`` (mean absolute return over the evaluation's episodes,
      NaN where not finite); ordered by seed, then step.
    hyperparameters: every value used (``RunConfig.hyperparameters``: the budget and preset too).
    total_timesteps: env steps per agent actually trained. steps_per_second: of all agents
      together, compilation excluded. compile_seconds: of the program (less when it was
      loaded from the compilation cache).
    devices: XLA devices the agents were sharded over.
    recorded_in: the storage the agents were recorded in (phase 'adhoc'), None if not recorded.
    """

    task: str
    method: str
    seeds: list[int]
    final_returns: list[float]
    status: list[str]
    curves: pd.DataFrame = field(repr=False, compare=False)
    hyperparameters: dict[str, Any] = field(repr=False)
    total_timesteps: int
    steps_per_second: float
    compile_seconds: float
    devices: int
    recorded_in: str | None = None


def _overrides(overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """``overrides`` as a dict (checked later as ``--set`` is); UsageError unless a mapping or None."""
    if overrides is not None and not isinstance(overrides, Mapping):
        raise UsageError(
            f"overrides={overrides!r} is not allowed; allowed: a mapping name -> value, "
            "e.g. {'hidden_size': 8}"
        )
    return dict(overrides or {})


def _names(also: Sequence[str] | str) -> list[str]:
    """``also`` as a list of names (one name alone allowed); UsageError for anything else."""
    return list(limits.texts(also, "--with", "method names, e.g. ('outer-adam',)"))


def _workers(workers: Any) -> str:
    """``workers`` as ``--workers`` reads it: a positive int or a string ('auto', '2'); a bool or a
    float is refused (``str(True)`` would be read as a name)."""
    if isinstance(workers, bool) or not isinstance(workers, (int, str)):
        raise UsageError(
            f"--workers {workers!r} is not allowed; allowed: a positive integer or auto"
        )
    return str(workers)


def _curves(summary: dict) -> pd.DataFrame:
    import pandas as pd

    rows = [
        (seed, step, math.nan if r is None else float(r))
        for seed, returns in zip(summary["seeds"], summary["eval_returns"])
        for step, r in zip(summary["eval_steps"], returns)
    ]
    return pd.DataFrame(rows, columns=list(CURVE_COLUMNS)).astype(
        {"seed": "int64", "step": "int64", "mean_return": "float64"}
    )


def register_task(
    name: str,
    factory: str | Callable[[], Any],
    style: str,
    time_limit: int,
    *,
    suite: str = "custom",
    suite_label: str | None = None,
    num_layers: int = 2,
    hidden_size: int = 64,
    defaults: Mapping[str, Any] | None = None,
    note: str = "",
) -> None:
    """Add task ``name`` of your own environment, for every function here and every command:
    ``factory`` ('module:attr', or a module-level callable) returns a gymnax-, Brax- or
    Jumanji-style env (``style``), whose episodes are truncated at ``time_limit`` steps; ``suite``
    and ``suite_label`` group it in the report, ``num_layers`` x ``hidden_size`` is its default
    network, ``defaults`` its hyperparameter defaults (``--set`` names). Worker processes
    (``workers=``) import the factory by name. Call it in a module to have the CLI load it too
    (``sweeper --tasks-from MODULE``; ``studies.custom_tasks``). ArgumentError: a name that is
    taken or not allowed, a factory that cannot be imported, a bad value."""
    try:
        custom_tasks.register_task(
            name,
            factory,
            style,
            time_limit,
            suite=suite,
            suite_label=suite_label,
            num_layers=num_layers,
            hidden_size=hidden_size,
            defaults=defaults,
            note=note,
        )
    except custom_tasks.TaskError as e:
        raise _TaskArgumentError(str(e)) from None


def train(
    task: str,
    *,
    method: str = "baseline",
    preset: str = "quick",
    seeds: int = 4,
    seed: int = 0,
    hparams: str = "default",
    overrides: Mapping[str, Any] | None = None,
    timesteps: int | None = None,
    storage: str | None = None,
    record: bool = False,
    progress: bool = False,
) -> TrainResult:
    """Train ``seeds`` agents of one configuration (seeds ``seed .. seed+seeds-1``) in one
    compiled program, as ``sweeper train`` does.

    method: a registered method (``sweeper tasks`` lists the tasks; ``studies/methods.py`` the
      methods). preset: budget preset (smoke | quick | demo | paper). hparams: 'default' (library
      defaults with the task's) | 'paper' (the paper's tuned row). overrides: name -> value, like
      ``--set name=value`` (a string is parsed as on the command line), checked the same way.
    timesteps: env steps per agent (default: the preset's). record: store the agents (phase
      'adhoc') in ``storage`` (default ``data/sweeps.db`` or ``$SWEEPER_STORAGE``); a ``storage``
      without ``record=True`` is refused. progress: a progress bar on stderr.
    """
    from sweeper.show.display import training_bar
    from sweeper.stages import training

    with _arguments():
        limits.storage(storage)
        limits.switch(record, "--record")
        limits.switch(progress, "progress")
        for flag, value in (
            ("--task", task),
            ("--method", method),
            ("--preset", preset),
            ("--hparams", hparams),
        ):
            limits.text(value, flag)
        if timesteps is not None and (
            isinstance(timesteps, bool) or not isinstance(timesteps, int)
        ):
            raise UsageError(
                f"--timesteps {timesteps!r} is not allowed; allowed: a positive integer"
            )
        if storage is not None and not record:
            raise UsageError(
                f"storage={storage!r} without record=True: the agents would not be recorded; "
                "pass record=True to record them there"
            )
        plan = training.plan_train(
            task,
            method,
            preset,
            timesteps,
            seeds,
            seed,
            _overrides(overrides),
            hparams,
            storage,
            record,
        )
    if plan.note:
        warnings.warn(plan.note, UserWarning, stacklevel=2)
    count = _check_devices()
    with (
        training_bar(plan.static.evals, progress) as on_segment,
        runner.warnings_to(lambda text: warnings.warn(text, RuntimeWarning, stacklevel=2)),
    ):
        trained = training.train_agents(plan, on_segment)
    out = trained.summary
    return TrainResult(
        task=out["task"],
        method=out["method"],
        seeds=list(out["seeds"]),
        final_returns=[math.nan if r is None else float(r) for r in out["final_returns"]],
        status=list(out["status"]),
        curves=_curves(out),
        hyperparameters=dict(out["hyperparameters"]),
        total_timesteps=int(out["total_timesteps"]),
        steps_per_second=float(out["steps_per_second"]),
        compile_seconds=float(out["compile_seconds"]),
        devices=count,
        recorded_in=trained.recorded_in,
    )


def runs(storage: str | None = None, **filters: str) -> pd.DataFrame:
    """The storage's results table, one row per agent (``db.RUN_COLUMNS``: ``task, method, phase,
    study_name, trial_number, seed, hyperparameters`` (a dict), ``final_return`` (NaN: none
    finite), ``status``, ...), ordered by id. ``filters``: exact matches on ``task``, ``method``,
    ``phase`` ('sweep' | 'final' | 'adhoc') and ``study_name`` (e.g. ``"cartpole/baseline"``)."""
    import db
    from sweeper.config import get_method, get_task
    from sweeper.state.storage import open_storage

    with _arguments():
        limits.storage(storage)
        for name, value in filters.items():
            if name not in RUN_FILTERS:
                raise UsageError(
                    f"runs() filter {name!r} is not allowed; allowed: {', '.join(RUN_FILTERS)}"
                )
            limits.text(value, f"runs({name}=...)", "an exact value of that column")
        if "task" in filters:
            get_task(filters["task"])
        if "method" in filters:
            get_method(filters["method"])
        if "phase" in filters and filters["phase"] not in db.PHASES:
            raise UsageError(
                f"phase {filters['phase']!r} is not allowed; allowed: {', '.join(db.PHASES)}"
            )
        with open_storage(storage, create=False) as st:
            return st.results.runs_frame(**filters)


def studies(storage: str | None = None) -> pd.DataFrame:
    """One row per Optuna study of the storage, as ``sweeper status`` shows them: ``name``
    ('{task}/{method}'), ``task``, ``method``, ``preset``, the trial counts ``complete`` (of
    ``target``), ``running``, ``waiting``, ``failed``, ``best`` (the highest COMPLETE value; NaN
    before one), ``finals`` (final agents stored), ``eta`` (of the target, as text: 'done', '?'
    before a first COMPLETE trial, '1:02:03') and ``eta_s`` (the same in seconds; NaN unknown)."""
    import pandas as pd

    from sweeper.stages.status import study_rows

    with _arguments():
        rows, _ = study_rows(limits.storage(storage))
    frame = pd.DataFrame(
        [
            {**r, "name": r["study"], "method": _method_of(r["study"]), "eta_s": r.get("eta_s")}
            for r in rows
        ],
        columns=list(STUDY_COLUMNS),
    )
    return frame.astype({"best": "float64", "eta_s": "float64"})


def _method_of(study: str) -> str:
    """The method of a study name: ``{task}/{method}``, or ``{task}/{method}@paper`` (paper-row finals)."""
    from studies import paper_finals

    parsed = paper_finals.parse(study)
    return parsed[1] if parsed is not None else study.partition("/")[2]


def report(
    storage: str | None = None,
    out: str = "reports",
    bounds: str = "data",
    reps: int = 2000,
    seed: int = 0,
    finals: str = "auto",
) -> ReportSummary:
    """Write ``sweeper report``'s figures and tables into ``out`` (``index.html`` shows them all):
    ``bounds`` as ``--bounds`` (``sweeper.stages.reporting.BOUNDS``: 'data', min / max over every
    agent of a task; 'paper', the paper's bounds; ...), ``reps`` bootstrap repetitions with ``seed``,
    ``finals`` as ``--finals`` (the kind of final agents shown: 'auto', 'tuned' or 'paper'). Returns
    ``analysis.report.ReportSummary``: ``figures`` and ``tables`` (paths), ``missing`` (what could
    not be computed, and why), ``notes``, ``index``, ``finals`` (the kind shown)."""
    from sweeper.stages.reporting import make_report

    with _arguments():
        limits.storage(storage)
        summary, _ = make_report(storage, out, bounds, reps, seed, finals)
    return summary


# ----------------------------------------------------------------------------- sweeps
#
# Each is its command (``sweeper baseline`` ... ``sweeper pipeline``) without its printing, priced
# first as the command is: work estimated over an hour is refused (ArgumentError naming the
# estimate) unless ``yes=True``, whatever the preset (``sweeper.cost.budget``). The same stages,
# resumable and shared with any other command or machine on the storage in the same way, returning
# the summary the command prints. ``**run``: the run options every sweep takes
# (``sweeper.stages.requests.RUN_FIELDS``, the command's options of those names without their
# dashes); another keyword is an ArgumentError.


class SweepResult(dict):
    """A sweep's summary as the command's ``--json`` document (a dict, equal to it), with the
    run's diagnostics in ``warnings`` (lines such as a retry through a storage outage, or pending
    results stored), which the command line prints and the API returns instead."""

    warnings: tuple[str, ...] = ()


class _Hooks:
    """The API's view of a run (``sweeper.stages.protocol.Hooks``): the work left refused where
    ``work`` is given and priced over the limit (``sweeper.cost.budget.refuse``, silent), no storage line; each
    stage's ``note`` events kept as warnings, and with ``progress`` the command's bars or log lines
    on stderr (``sweeper.show.display``)."""

    def __init__(self, progress: bool, notes: list[str], work: Any = None) -> None:
        from sweeper.show.display import api_view

        self.view, self.notes, self.work = (api_view() if progress else None), notes, work

    def opened(self, storage: Any, workers: int) -> None:
        if self.work is not None:
            from sweeper.cost import budget
            from sweeper.state.outage import outlast

            work = self.work
            budget.refuse(outlast("pricing the work left", lambda: work(storage, workers)))

    @contextlib.contextmanager
    def stage(self, label: str) -> Iterator[Any]:
        if self.view is not None:
            from sweeper.show.display import display

            with display(label, self.view) as shown:
                yield shown
            return

        def on(event: str, fields: dict) -> None:
            if event == "note":
                self.notes.append(f"warning: {fields['text']}")

        yield on


def _swept(check: Any, run: Any, request: Any, progress: bool, yes: bool) -> SweepResult:
    """``run(check(request), hooks)`` (``sweeper.stages.protocol``'s check and run of a
    command), priced first unless ``yes``, with its diagnostics collected
    (``sweeper.diagnostics``): the summary's document, its warnings attached."""
    from sweeper import diagnostics
    from sweeper.cost import budget

    notes: list[str] = []
    with diagnostics.collecting() as lines:
        checked = check(request)
        hooks = _Hooks(progress, notes, None if yes else budget.work_for(checked))
        summary = run(checked, hooks)
    result = SweepResult(summary.document())
    result.warnings = (*lines, *notes)
    return result


@contextlib.contextmanager
def _sweeping(
    workers: int | str, preset: str | None, tuning: bool, progress: bool = False, yes: bool = False
) -> Iterator[str]:
    """Arguments checked as the CLI's (``ArgumentError``): a tuning sweep (``tuning``) needs a
    ``preset`` (the CLI's default, paper, is priced and asked about first; from Python the budget
    is chosen); ``workers`` and ``progress`` of the types they are; then JAX on this process's
    devices where it trains here (``workers`` 1), and the training setup's warnings as Python
    warnings. Yields ``workers`` as ``--workers`` reads it. The other arguments are the command's,
    checked there, before anything is opened (``sweeper.limits``)."""
    from studies.presets import PRESETS
    from sweeper.execution.pool import parse_workers

    with _arguments():
        if tuning and preset is None:
            raise UsageError(
                f"preset=None is not allowed; allowed: a budget preset, {' | '.join(PRESETS)} "
                "(paper: the paper's budget, days on a GPU)"
            )
        limits.switch(progress, "progress")
        limits.switch(yes, "yes")
        workers = _workers(workers)
        k = parse_workers(workers)
    if k == 1:
        _check_devices()
    with (
        _arguments(),
        runner.warnings_to(lambda text: warnings.warn(text, RuntimeWarning, stacklevel=4)),
    ):
        yield str(workers)


def baseline(
    task: str,
    *,
    trials: int = 600,
    preset: str = "quick",
    storage: str | None = None,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    max_failures: int | None = None,
    pruner: str = "none",
    workers: int | str = 1,
    prefetch: bool | None = None,
    progress: bool = False,
    yes: bool = False,
    **run: Any,
) -> SweepResult:
    """``sweeper baseline``: TPE on study ``{task}/baseline`` toward ``trials`` COMPLETE trials of 4
    agents each, in ``storage`` (default ``data/sweeps.db`` or ``$SWEEPER_STORAGE``), resuming what
    it holds. overrides: settings fixed for every trial (``--set``; a fixed searched dimension is
    not searched). workers: training processes (``--workers``: a number or 'auto'). progress: bars
    on a terminal, else one line per finished trial, on stderr. yes: start it even where its work
    is estimated over an hour (``--yes``; else such a call is an ArgumentError naming the estimate).

    Returns the study's summary: ``study``, ``complete`` / ``target``, ``new`` (completed by this
    call), ``failed``, ``pruned``, ``best_value``, ``best_trial``, ``best_params``."""
    from sweeper.stages import protocol
    from sweeper.stages.requests import TuningRequest

    with _sweeping(workers, preset, tuning=True, progress=progress, yes=yes) as w:
        request = TuningRequest.of({**locals(), "sets": _overrides(overrides), "workers": w}, run)
        return _swept(protocol.check_tuning, protocol.run_tuning, request, progress, yes)


def coopt(
    method: str,
    task: str,
    *,
    trials: int = 600,
    preset: str = "quick",
    storage: str | None = None,
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    max_failures: int | None = None,
    pruner: str = "none",
    workers: int | str = 1,
    prefetch: bool | None = None,
    progress: bool = False,
    yes: bool = False,
    **run: Any,
) -> SweepResult:
    """``sweeper coopt METHOD``: the baseline's protocol on study ``{task}/coopt-{method}``, which
    searches the base and ``method``'s outer hyperparameters together. Arguments and the returned
    summary as :func:`baseline`'s; its finals: ``final(task, method=f"coopt-{method}")``."""
    from sweeper.stages import protocol
    from sweeper.stages.requests import TuningRequest

    with _sweeping(workers, preset, tuning=True, progress=progress, yes=yes) as w:
        request = TuningRequest.of(
            {**locals(), "outer": method, "sets": _overrides(overrides), "workers": w}, run
        )
        return _swept(protocol.check_tuning, protocol.run_tuning, request, progress, yes)


def grid(
    method: str,
    task: str,
    *,
    freeze_at: int = 500,
    preset: str | None = None,
    storage: str | None = None,
    chunk: int | str = "auto",
    seed: int | None = None,
    with_zero: bool = False,
    workers: int | str = 1,
    progress: bool = False,
    yes: bool = False,
    **run: Any,
) -> SweepResult:
    """``sweeper grid METHOD``: every point of ``method``'s grid once, 4 agents each, on the base
    frozen at the best of the first ``freeze_at`` completed baseline trials (waiting for them
    where other workers still train them). preset: None inherits the baseline study's (a
    different one is refused). chunk: points per compiled program (``--chunk``). seed: the points'
    agent seeds (None: the baseline study's). Returns the summary as :func:`baseline` does, counted
    in points."""
    from sweeper.stages import protocol
    from sweeper.stages.requests import GridRequest

    with _sweeping(workers, preset, tuning=False, progress=progress, yes=yes) as w:
        request = GridRequest.of({**locals(), "workers": w}, run)
        return _swept(protocol.check_grid, protocol.run_grid_request, request, progress, yes)


def final(
    task: str,
    *,
    method: str = "all",
    seeds: int = 64,
    trials: int | None = None,
    preset: str | None = None,
    storage: str | None = None,
    allow_partial: bool = False,
    workers: int | str = 1,
    progress: bool = False,
    hparams: str = "tuned",
    yes: bool = False,
    **run: Any,
) -> SweepResult:
    """``sweeper final``: ``seeds`` fresh agents of each method's best configuration (phase
    'final'). method: a method, 'all' (the protocol's) or 'coopt-METHOD'. trials: the baseline's
    (and a co-optimised study's) final is the best of its first ``trials`` completed trials (None:
    600). preset: None inherits the baseline study's. Returns ``seeds`` (the final seeds) and per
    method ``added`` (agents this call trained), ``stored`` and ``mean_final_return``.

    hparams='paper' (``--hparams paper``): the paper's published rows instead, no tuning needed,
    for ``task`` a paper task, a suite or 'paper' (all 14), in studies ``{task}/{method}@paper``;
    ``preset`` must be given (the budget: 'paper' is the paper's) and ``trials`` and
    ``allow_partial`` are refused. Returns ``hparams``, ``preset``, ``seeds`` and ``tasks`` (per
    task and method ``study``, ``added``, ``stored``, ``mean_final_return``; for one task also
    ``methods``)."""
    from sweeper.stages import protocol
    from sweeper.stages.requests import FinalRequest

    with _sweeping(workers, preset, tuning=hparams == "paper", progress=progress, yes=yes) as w:
        request = FinalRequest.of({**locals(), "workers": w}, run)
        return _swept(protocol.check_final, protocol.run_finals, request, progress, yes)


def pipeline(
    task: str,
    *,
    preset: str = "quick",
    storage: str | None = None,
    trials: int | None = None,
    freeze_at: int | None = None,
    seeds: int | None = None,
    chunk: int | str = "auto",
    seed: int = 0,
    overrides: Mapping[str, Any] | None = None,
    max_failures: int | None = None,
    pruner: str = "none",
    with_zero: bool = False,
    also: Sequence[str] = (),
    workers: int | str = 1,
    prefetch: bool | None = None,
    progress: bool = False,
    yes: bool = False,
    **run: Any,
) -> SweepResult:
    """``sweeper pipeline``: the baseline, the paper's three grids, then the finals, each stage
    resuming from what ``storage`` holds; ``also`` (``--with``): opt-in outer methods whose grids
    run after the protocol's, and co-optimisations after those, whose finals run with theirs, e.g.
    ``("outer-adam", "coopt-outer-lr")``. trials / freeze_at / seeds: the preset's where None (quick
    and demo: 3 / 3 / 4; paper and smoke: the paper's 600 / 500 / 64). Returns ``pipeline --json``'s
    document: ``task``, ``preset``, ``storage`` (its label), ``trials``, ``freeze_at`` and
    ``stages`` (``baseline`` and each grid as :func:`baseline` returns, ``finals`` as :func:`final`)."""
    from sweeper.stages import protocol
    from sweeper.stages.requests import PipelineRequest

    with _sweeping(workers, preset, tuning=True, progress=progress, yes=yes) as w:
        request = PipelineRequest.of(
            {**locals(), "sets": _overrides(overrides), "also": _names(also), "workers": w}, run
        )
        return _swept(protocol.check_pipeline, protocol.run_pipeline, request, progress, yes)
