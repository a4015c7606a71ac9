"""No silent weeks: a sweep command run without ``--preset`` prices what it would still train.

``pipeline``, ``baseline`` and ``coopt`` default to the paper's budget, ``grid`` and ``final``
inherit the baseline study's; run so, without ``--yes``, a command first estimates its remaining
work here (``sweeper.cost.plan``, as ``sweeper plan`` does): over ``LIMIT_SECONDS`` it asks on a
terminal and refuses off one (exit 2, one line naming the estimate and ``--yes``). An explicit
``--preset`` is a choice made: nothing is priced. The work is what the storage does not hold yet;
it is priced first on ``SLOW``, a deliberately slow machine that needs no measurement, and only
work that does not fit there is priced with this machine's calibration
(``sweeper.cost.calibration``). Details: docs/decisions/sweeper.md.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import typer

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
from sweeper.show import console
from sweeper.stages.grids import grid_status
from sweeper.state.storage import Storage
from sweeper.state.studies import complete_count, load_study, study_name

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
    at; source: why (``the default`` | ``the baseline study's``). sets: the fixed settings the
    calibration is keyed on (``--set``, or the baseline study's). chunk: points per program (None:
    auto); workers: training processes; seeds: final agents per method.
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
"""What a command prices before it starts (``check``): one piece of work, several, or nothing."""


def interactive() -> bool:
    """Whether a person can answer: stdin and stderr are terminals."""
    return sys.stdin.isatty() and sys.stderr.isatty()


def check(work: Priced) -> None:
    """Go on, ask or refuse (see the module's docstring); ``work`` None or empty: nothing to price.
    Several works (one per task: ``final --task SUITE --hparams paper``) are one command's: their
    sum is priced, each task calibrated in turn only until the sum passes the limit ("at least")."""
    works = [] if work is None else [work] if isinstance(work, Work) else list(work)
    if not works:
        return
    first = works[0]
    slow = sum(seconds(replace(w, workers=1), SLOW, cores=1) for w in works)
    if slow <= LIMIT_SECONDS:
        return

    def say(task: str) -> None:
        console.line(
            f"calibrating {task} on this machine to price `{first.command}` without --preset (one small "
            "program, once per host; cached)..."
        )

    where, about = "on this machine (`sweeper plan` shows the stages)", "about"
    try:
        estimate = 0.0
        for i, w in enumerate(works):
            estimate += seconds(
                w, calibration_for(w.task, w.sets, on_measure=say), len(os.sched_getaffinity(0))
            )
            if estimate > LIMIT_SECONDS and i < len(works) - 1:
                about = f"at least ({i + 1} of {len(works)} tasks priced)"
                break
    except SweepError as e:  # the calibration failed: price it as the slow machine would
        estimate, where = slow, f"on a slow machine ({e})"
    if estimate <= LIMIT_SECONDS:
        return
    what = (
        f"`{first.command}` without --preset trains at preset {first.preset} ({first.source}): {about} "
        f"{duration(estimate)} {where}"
    )
    if not interactive():
        raise UsageError(f"{what}; pass --yes to start it anyway, or choose a budget with --preset")
    if typer.confirm(f"{what}. Start it?", default=False, err=True):
        return
    console.line(
        "not started; choose a smaller budget (--preset quick with fewer --trials and --seeds: "
        "`sweeper plan` prices it), or pass --yes"
    )
    raise typer.Exit(1)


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
    done, _, target = grid_status(st, task, method)
    return 1.0 if target <= 0 else max(0, target - done) / target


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
) -> Work | None:
    """``baseline`` (``grids`` False) or ``pipeline`` (True: its grids and finals too, and those
    of ``extra``: ``--with``'s opt-in grids and co-optimisations) at the default ``preset``; None where the
    stored baseline study has another preset (the stage refuses that itself, with its own
    message). ``method``: the TPE study priced, ``coopt-M`` for ``coopt M`` (its trials cost what
    the baseline's do)."""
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
    return Work(command, task, preset, "the default", sets, left, chunk, workers, with_zero, seeds)


def for_grid(
    st: Storage, task: str, method: str, chunk: int | None, workers: int, with_zero: bool
) -> Work | None:
    """``grid METHOD`` at the baseline study's preset; None without one (the stage says so)."""
    preset, sets = _baseline_preset(st, task)
    if preset is None:
        return None
    left = Left(grids=((method, _grid_left(st, task, method)),))
    return Work(
        f"grid {method} --task {task}",
        task,
        preset,
        "the baseline study's",
        sets,
        left,
        chunk,
        workers,
        with_zero,
    )


def for_final(
    st: Storage, task: str, method_names: Sequence[str], seeds: int, workers: int
) -> Work | None:
    """``final`` at the baseline study's preset; None without one (the stage says so)."""
    preset, sets = _baseline_preset(st, task)
    if preset is None:
        return None
    left = Left(finals=_finals_left(st, task, method_names, seeds))
    return Work(
        f"final --task {task}",
        task,
        preset,
        "the baseline study's",
        sets,
        left,
        None,
        workers,
        seeds=seeds,
    )


def for_paper_final(
    st: Storage,
    command: str,
    tasks: Sequence[str],
    method_names: Sequence[str],
    seeds: int,
    preset: str,
    workers: int,
) -> list[Work]:
    """``final --hparams paper`` at the default ``preset``: per task, its paper-row final agents
    not stored, calibrated at the paper row's shapes (the programs they train)."""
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
                "the default",
                shapes,
                left,
                None,
                workers,
                seeds=seeds,
                methods=len(method_names),
            )
        )
    return works
