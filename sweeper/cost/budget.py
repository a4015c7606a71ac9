"""What a sweep command would still train, and its price: the guard that no long run starts
unasked, whatever its preset.

``work_for`` reads a checked request's remaining work from the storage (``Work``: the trials
short of the target, the grid points not done, the final agents not stored); ``price`` estimates
it as ``sweeper plan`` does (``sweeper.cost.plan``), first on ``SLOW``, a deliberately slow
machine that needs no measurement, and only where that does not fit within ``LIMIT_SECONDS``
with this machine's calibration (``sweeper.cost.calibration``): a ``Price`` where it exceeds the
limit. The command line asks or refuses (``sweeper.commands.budget``); the Python API refuses
(``refuse``) unless ``yes=True``. Details: docs/decisions/sweeper.md.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from studies import coopt, methods
from studies.formatting import duration
from sweeper.config import get_preset
from sweeper.cost.calibration import calibration_for
from sweeper.cost.plan import (
    FINAL_METHODS,
    SHAPE_NAMES,
    STARTUP_SECONDS,
    plan_finals,
    plan_pipeline,
)
from sweeper.errors import SweepError, UsageError
from sweeper.execution import levels
from sweeper.execution.calibrations import Calibration
from sweeper.state.storage import Storage
from sweeper.state.studies import complete_count, load_study, study_name

if TYPE_CHECKING:  # the checked requests priced (``work_for``); the stages sit beside this wing
    from sweeper.stages import protocol

LIMIT_SECONDS = 3600.0
"""Work above this (estimated wall seconds on this machine) is not started without a word."""

SLOW = Calibration(
    task="",
    host="slow",
    device="cpu x1",
    compile_seconds=120.0,
    train_rate=1_000.0,
    episode_cost=0.02,
    agents=4,
    timesteps=4096,
)
"""A slow machine, one core: 120 s per compile, 1,000 env steps/s, 20 ms per evaluation episode
(this 2-core machine's cartpole calibration: 16 s, 125,000 steps/s, 2 ms). Work it prices within
``LIMIT_SECONDS`` goes on without measuring this one."""

SMALL_PIPELINE = (("trials", 3), ("freeze-at", 3), ("seeds", 4))
"""The counts a refused pipeline is told to try first (the quick and demo presets' own)."""


@dataclass(frozen=True)
class Left:
    """What a command would still train, stage by stage of ``plan_pipeline``.

    trials: baseline trials short of the target (COMPLETE ones count).
    grids: (method, fraction of its grid's points not done: 0.0 .. 1.0) per grid it runs.
    finals: the finals' agents not stored, as a fraction of the protocol's finals stage (its
      methods x ``seeds``; above 1 with ``pipeline --with``'s methods too).
    """

    trials: int = 0
    grids: tuple[tuple[str, float], ...] = ()
    finals: float = 0.0


@dataclass(frozen=True)
class Work:
    """One command's remaining work, priced by :func:`seconds`.

    command: how the messages name it (``grid outer-lr --task hopper``). preset: the budget it runs
    at; source: why (``the default`` | ``the baseline study's`` | ``--preset``: given). sets: the
    fixed settings the calibration is keyed on (``--set``, or the baseline study's). chunk: points
    per program (None: auto); workers: training processes; seeds: final agents per method.
    smaller: the counts that try it small, as (option, value) pairs (empty: a smaller preset).
    """

    command: str
    task: str
    preset: str
    source: str
    sets: dict[str, Any]
    left: Left
    chunk: int | None = None
    workers: int = 1
    with_zero: bool = False
    seeds: int = 1
    methods: int = (
        0  # finals alone, of this many methods sharing one program (``final --hparams paper``)
    )
    smaller: tuple[tuple[str, int], ...] = ()


def seconds(work: Work, cal: Calibration, cores: int) -> float:
    """Estimated wall seconds of ``work`` on a machine that ``cal`` describes, with ``cores`` cores."""
    if work.methods:  # paper-row finals: no baseline, no grids; ``sets`` only key the calibration
        plan = plan_finals(
            work.task,
            get_preset(work.preset),
            cal,
            methods=work.methods,
            final_seeds=max(work.seeds, 1),
            chunk=work.chunk,
            workers=work.workers,
            cores=cores,
            level=levels.setting(),
        )
        total = work.left.finals * plan.stages[0].wall_seconds
        return STARTUP_SECONDS + total if total > 0 else 0.0
    plan = plan_pipeline(
        work.task,
        get_preset(work.preset),
        work.sets,
        cal,
        trials=work.left.trials,
        freeze_at=1,
        final_seeds=max(work.seeds, 1),
        chunk=work.chunk,
        workers=work.workers,
        with_zero=work.with_zero,
        cores=cores,
        level=levels.setting(),
        grids=tuple(m for m, _ in work.left.grids) or None,
    )
    by = {s.stage: s.wall_seconds for s in plan.stages}
    total = by["baseline"] if work.left.trials > 0 else 0.0
    total += sum(fraction * by[f"{method} grid"] for method, fraction in work.left.grids)
    total += work.left.finals * by["finals"]
    return STARTUP_SECONDS + total if total > 0 else 0.0


Priced = Work | Sequence[Work] | None
"""What a command prices before it starts (``price``): one piece of work, several, or nothing."""


@dataclass(frozen=True)
class Price:
    """Work over ``LIMIT_SECONDS``: its estimate, the sentence naming it (the command, its preset
    and why, the estimate and where it was made) and the counts that try it small (``Work.smaller``)."""

    seconds: float
    text: str
    smaller: tuple[tuple[str, int], ...]

    def refusal(self, api: bool = False) -> str:
        """The one-line refusal: the price, then how to go on (``api``: as the Python API's
        arguments, ``yes=True`` and ``trials=3``, rather than the command's flags)."""
        yes = "yes=True" if api else "--yes"
        return f"{self.text}; pass {yes} to start it anyway, or try it small: {self.small(api)}"

    def small(self, api: bool = False) -> str:
        """How to try it small: its counts as flags (``api``: as keywords), or a smaller preset."""
        if not self.smaller:
            return (
                "a grid runs at its baseline study's preset, so run it on a storage whose baseline "
                "runs at preset quick or demo (grids at every 5th value)"
            )
        if api:
            return ", ".join(f"{k.replace('-', '_')}={v}" for k, v in self.smaller)
        flags = " ".join(f"--{k} {v}" for k, v in self.smaller)
        return f"{flags} (`sweeper plan` prices them)"


def price(
    work: Priced,
    on_measure: Callable[[str], None] = lambda task: None,
    calibrate: Callable[..., Calibration] | None = None,
) -> Price | None:
    """``work``'s price where it exceeds ``LIMIT_SECONDS`` (None: within it, or nothing to price).
    Several works (one per task: ``final --task SUITE --hparams paper``) are one command's: their
    sum is priced, each task calibrated in turn only until the sum passes the limit ("at least").
    ``on_measure(task)`` is called before a calibration is measured (none is cached);
    ``calibrate``: how a task is calibrated (default ``calibration_for``)."""
    calibrate = calibrate or calibration_for
    works = [] if work is None else [work] if isinstance(work, Work) else list(work)
    if not works:
        return None
    first = works[0]
    slow = sum(seconds(replace(w, workers=1), SLOW, cores=1) for w in works)
    if slow <= LIMIT_SECONDS:
        return None
    where, about = "on this machine, as `sweeper plan` prices it", "about"
    try:
        estimate = 0.0
        for i, w in enumerate(works):
            estimate += seconds(
                w,
                calibrate(w.task, w.sets, on_measure=on_measure),
                len(os.sched_getaffinity(0)),
            )
            if estimate > LIMIT_SECONDS and i < len(works) - 1:
                about = f"at least ({i + 1} of {len(works)} tasks priced)"
                break
    except SweepError as e:  # the calibration failed: price it as the slow machine would
        estimate, where = slow, f"on a slow machine ({e})"
    if estimate <= LIMIT_SECONDS:
        return None
    at = (
        f"at --preset {first.preset}"
        if first.source == "--preset"
        else f"at preset {first.preset} ({first.source})"
    )
    text = f"`{first.command}` trains {at}: {about} {duration(estimate)} {where}"
    return Price(estimate, text, first.smaller)


def refuse(work: Priced) -> None:
    """The Python API's guard (it never asks): a ``UsageError`` naming the price where ``work``
    is priced over the limit, which ``yes=True`` skips; nothing is printed, even to calibrate."""
    p = price(work)
    if p is not None:
        raise UsageError(p.refusal(api=True))


def work_for(
    checked: protocol.CheckedTuning
    | protocol.CheckedGrid
    | protocol.CheckedFinal
    | protocol.CheckedPaperFinal
    | protocol.CheckedPipeline,
) -> Callable[[Storage, int], Priced]:
    """What a checked request would still train, read once its storage is open (``storage``,
    ``workers``): the work that :func:`price` prices for the command line
    (``sweeper.commands.budget.check``) and :func:`refuse` for the API, whatever its preset."""
    c: Any = checked  # told apart by their fields: this wing imports no stage
    if hasattr(c, "outer"):  # CheckedTuning
        tuning = c
        return lambda st, workers: for_tuning(
            st,
            tuning.command,
            tuning.request.task,
            tuning.options.preset,
            dict(tuning.options.sets),
            tuning.request.trials,
            workers=workers,
            method=tuning.name,
            given=tuning.request.preset is not None,
        )
    if hasattr(c, "spec"):  # CheckedGrid
        spec, given = c.spec, c.request.preset is not None
        return lambda st, workers: for_grid(
            st, spec.task, spec.method, spec.chunk, workers, spec.with_zero, given
        )
    if hasattr(c, "tasks"):  # CheckedPaperFinal
        paper = c
        return lambda st, workers: for_paper_final(
            st,
            paper.command,
            paper.tasks,
            paper.methods,
            paper.seeds,
            paper.preset,
            workers,
            given=paper.request.preset is not None,
        )
    if hasattr(c, "trials"):  # CheckedFinal
        tuned = c
        return lambda st, workers: for_final(
            st,
            tuned.request.task,
            list(tuned.methods),
            tuned.seeds,
            workers,
            given=tuned.request.preset is not None,
        )
    pipe, t = c, c.targets
    return lambda st, workers: for_tuning(
        st,
        pipe.command,
        pipe.request.task,
        pipe.preset,
        dict(pipe.options.sets),
        t.trials,
        grids=True,
        seeds=t.seeds,
        chunk=t.chunk,
        workers=workers,
        with_zero=pipe.request.with_zero,
        extra=t.also,
        given=pipe.request.preset is not None,
    )


# -- the work left, read from the storage -------------------------------------------------------


def _baseline_preset(st: Storage, task: str) -> tuple[str | None, dict[str, Any]]:
    """The preset and fixed settings the baseline study of ``task`` records (None: no study, or
    none of the registry's presets: the stage refuses such a study itself)."""
    study = load_study(st, study_name(task, "baseline"))
    if study is None:
        return None, {}
    preset = study.user_attrs.get("preset")
    try:
        get_preset(str(preset))
        fixed = {str(k): v for k, v in study.user_attrs.get("sets") or []}
    except (UsageError, TypeError, ValueError):
        return None, {}
    return preset, fixed


def _trials_left(st: Storage, task: str, trials: int, method: str = "baseline") -> int:
    study = load_study(st, study_name(task, method))
    return max(0, trials - (complete_count(st, study) if study is not None else 0))


def _grid_left(st: Storage, task: str, method: str) -> float:
    """The fraction of the grid study's points not done (leases 'done'; its recorded ``target``)."""
    study = load_study(st, study_name(task, method))
    target = 0 if study is None else int(study.user_attrs.get("target", 0) or 0)
    if study is None or target <= 0:
        return 1.0
    done = sum(lease.state == "done" for lease in st.leases.leases(study.study_name, "grid"))
    return max(0, target - done) / target


def _finals_left(st: Storage, task: str, method_names: Sequence[str], seeds: int) -> float:
    stored = sum(
        min(seeds, st.results.count_runs(study_name=study_name(task, m), phase="final"))
        for m in method_names
    )
    return max(0, len(method_names) * seeds - stored) / (FINAL_METHODS * seeds)


def for_tuning(
    st: Storage,
    command: str,
    task: str,
    preset: str,
    sets: dict[str, Any],
    trials: int,
    grids: bool = False,
    seeds: int = 1,
    chunk: int | None = None,
    workers: int = 1,
    with_zero: bool = False,
    method: str = "baseline",
    extra: Sequence[str] = (),
    given: bool = False,
) -> Work | None:
    """``baseline`` (``grids`` False) or ``pipeline`` (True: its grids and finals too, and those
    of ``extra``: ``--with``'s opt-in grids and co-optimisations) at ``preset`` (``given``: named with
    ``--preset``, else the default); None where the stored baseline study has another preset (the
    stage refuses that itself, with its own message). ``method``: the TPE study priced, ``coopt-M``
    for ``coopt M`` (its trials cost what the baseline's do)."""
    stored, _ = _baseline_preset(st, task)
    if stored is not None and stored != preset:
        return None
    extra_grids, coopts = coopt.split_extras(extra)
    # a co-optimisation's trials cost what the baseline's do
    left = Left(trials=sum(_trials_left(st, task, trials, m) for m in (method, *coopts)))
    if grids:
        left = replace(
            left,
            grids=tuple(
                (m, _grid_left(st, task, m)) for m in (*methods.PROTOCOL_GRIDS, *extra_grids)
            ),
            finals=_finals_left(st, task, [*methods.PROTOCOL_METHODS, *extra], seeds),
        )
    return Work(
        command,
        task,
        preset,
        "--preset" if given else "the default",
        sets,
        left,
        chunk,
        workers,
        with_zero,
        seeds,
        smaller=SMALL_PIPELINE if grids else (("trials", 3),),
    )


def for_grid(
    st: Storage,
    task: str,
    method: str,
    chunk: int | None,
    workers: int,
    with_zero: bool,
    given: bool = False,
) -> Work | None:
    """``grid METHOD`` at the baseline study's preset (``given``: also named with ``--preset``);
    None without one (the stage says so)."""
    preset, sets = _baseline_preset(st, task)
    if preset is None:
        return None
    left = Left(grids=((method, _grid_left(st, task, method)),))
    return Work(
        f"grid {method} --task {task}",
        task,
        preset,
        "--preset" if given else "the baseline study's",
        sets,
        left,
        chunk,
        workers,
        with_zero,
    )


def for_final(
    st: Storage,
    task: str,
    method_names: Sequence[str],
    seeds: int,
    workers: int,
    given: bool = False,
) -> Work | None:
    """``final`` at the baseline study's preset (``given``: also named with ``--preset``); None
    without one (the stage says so)."""
    preset, sets = _baseline_preset(st, task)
    if preset is None:
        return None
    left = Left(finals=_finals_left(st, task, method_names, seeds))
    return Work(
        f"final --task {task}",
        task,
        preset,
        "--preset" if given else "the baseline study's",
        sets,
        left,
        None,
        workers,
        seeds=seeds,
        smaller=(("seeds", 4),),
    )


def for_paper_final(
    st: Storage,
    command: str,
    tasks: Sequence[str],
    method_names: Sequence[str],
    seeds: int,
    preset: str,
    workers: int,
    given: bool = False,
) -> list[Work]:
    """``final --hparams paper`` at ``preset`` (``given``: named with ``--preset``, else the
    default): per task, its paper-row final agents not stored, calibrated at the paper row's shapes (the programs they train)."""
    from studies import paper_finals, reference

    works = []
    for task in tasks:
        stored = sum(
            min(
                seeds,
                st.results.count_runs(study_name=paper_finals.study_name(task, m), phase="final"),
            )
            for m in method_names
        )
        left = Left(finals=max(0, len(method_names) * seeds - stored) / (len(method_names) * seeds))
        shapes = {k: reference.PAPER_BASE[task][k] for k in SHAPE_NAMES}
        works.append(
            Work(
                command,
                task,
                preset,
                "--preset" if given else "the default",
                shapes,
                left,
                None,
                workers,
                seeds=seeds,
                methods=len(method_names),
                smaller=(("seeds", 4),),
            )
        )
    return works
