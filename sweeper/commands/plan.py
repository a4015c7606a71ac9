"""``sweeper plan``: what ``pipeline`` would train, and for how long, before anything is trained."""

from __future__ import annotations

import os

from rich.table import Table

from studies import coopt, methods, reference, search_space
from studies.formatting import duration
from sweeper import limits
from sweeper.config import get_preset, get_task, parse_sets
from sweeper.cost.calibration import calibration_for
from sweeper.cost.plan import (
    SHAPE_NAMES,
    STARTUP_SECONDS,
    PipelinePlan,
    StagePlan,
    plan_finals,
    plan_pipeline,
)
from sweeper.errors import UsageError
from sweeper.execution import levels
from sweeper.execution.chunks import parse_chunk
from sweeper.execution.pool import gpu_count, parse_workers
from sweeper.show import console
from sweeper.stages.paper import paper_targets
from sweeper.stages.requests import HPARAMS, PipelineRequest, pipeline_targets, with_methods


def _count(n: int) -> str:
    if n >= 10_000_000_000:
        return f"{n / 1e9:.0f}G"
    if n >= 10_000_000:
        return f"{n / 1e6:.0f}M"
    if n >= 100_000:
        return f"{n / 1e3:.0f}k"
    return f"{n:,}"


def run_plan(
    request: PipelineRequest,
    hparams: str = "tuned",
    method: str = "all",
    as_json: bool = False,
    recalibrate: bool = False,
) -> None:
    """What ``pipeline`` with ``request`` would train (``method`` must be 'all'); ``hparams``
    'paper': ``run_paper_plan`` (the finals of ``final --task task --method method --hparams
    paper``). ``request.preset`` None: paper."""
    r = request
    if hparams not in HPARAMS:
        raise UsageError(f"--hparams {hparams!r} is not allowed; allowed: {' | '.join(HPARAMS)}")
    if hparams == "paper":
        given = [
            name
            for name, v in (
                ("--trials", r.trials),
                ("--freeze-at", r.freeze_at),
                ("--set", list(r.sets)),
                ("--with", list(r.also)),
                ("--with-zero", r.with_zero),
            )
            if v
        ]
        if given:
            raise UsageError(
                f"{given[0]} is not allowed with --hparams paper: `final --hparams paper` trains the "
                "paper's rows with no baseline or grids; allowed: --seeds, --method, --chunk, --workers"
            )
        run_paper_plan(r, method, as_json, recalibrate)
        return
    if method != "all":
        raise UsageError(
            f"--method {method} is not allowed without --hparams paper: the pipeline trains every "
            "method of the protocol; allowed: --method with --hparams paper"
        )
    task, preset = r.task, r.preset or "paper"
    t = get_task(task)
    p = get_preset(preset)
    fixed = parse_sets(list(r.sets), t)
    trials, freeze_at, seeds = pipeline_targets(preset, r.trials, r.freeze_at, r.seeds, r.chunk)
    also = with_methods(r.also)
    extra_grids, coopts = coopt.split_extras(also)
    chunk = parse_chunk(r.chunk)
    k = parse_workers(r.workers)

    def say(name: str) -> None:  # on stderr, --json or not: stdout gets only the plan
        console.console.print(
            f"calibrating {name} on this machine (one small program, once per host; cached)...",
            highlight=False,
        )

    cal = calibration_for(t.name, fixed, recalibrate, say)
    plans = {
        n: plan_pipeline(
            t.name,
            p,
            fixed,
            cal,
            trials=trials,
            freeze_at=freeze_at,
            final_seeds=seeds,
            chunk=chunk,
            workers=n,
            with_zero=r.with_zero,
            cores=len(os.sched_getaffinity(0)),
            level=levels.setting(),
            grids=(*methods.PROTOCOL_GRIDS, *extra_grids),
            coopts=coopts,
            final_methods=len(methods.PROTOCOL_METHODS) + len(also),
        )
        for n in sorted({1, k, len(os.sched_getaffinity(0))})
    }
    plan = plans[k]
    notes = r.plan_notes([(st.stage, st.wall_seconds) for st in plan.stages])
    if as_json:
        out = plan.as_dict()
        out["wall_seconds_by_workers"] = {
            str(n): round(q.wall_seconds, 1) for n, q in plans.items()
        }
        console.document({**out, **{said.key: said.value for said in notes}})
        return
    _print(plan, plans)
    for said in notes:
        console.data(said.text)


LEVELS = {"default": "-", "low": "low"}
"""The compile level column, short (``sweeper.execution.levels``): '-' the default, 'low' the low one."""
COLUMNS = ("jobs", "progs", "agents", "steps", "level", "compile", "train", "eval", "wall")
"""The plan table's columns after the first (a stage, or a task of ``--hparams paper``)."""


def _table(
    title: str,
    first: str,
    rows: list[tuple[str, StagePlan]],
    agents: int,
    env_steps: int,
    wall_seconds: float,
) -> Table:
    """One row per stage (or task), then the total row: the programs, agents and steps summed
    and ``wall_seconds`` elapsed (at most 80 columns: one space between columns, short durations,
    the level abbreviated)."""
    table = Table(title=title, title_justify="left", box=None, pad_edge=False, padding=(0, 1, 0, 0))
    for col in (first, *COLUMNS):
        table.add_column(col, justify="left" if col in (first, "level") else "right", no_wrap=True)
    for name, s in rows:
        table.add_row(
            name,
            f"{s.jobs:,}",
            f"{s.programs:,}",
            f"{s.agents:,}",
            _count(s.env_steps),
            LEVELS.get(s.level, s.level),
            duration(s.compile_seconds, True),
            duration(s.train_seconds, True),
            duration(s.eval_seconds, True),
            duration(s.wall_seconds, True),
        )
    table.add_row(
        "total",
        f"{sum(s.jobs for _, s in rows):,}",
        f"{sum(s.programs for _, s in rows):,}",
        f"{agents:,}",
        _count(env_steps),
        "",
        "",
        "",
        "",
        duration(wall_seconds, True),
        style="bold",
    )
    return table


def _print(plan: PipelinePlan, plans: dict[int, PipelinePlan]) -> None:
    """The table and the estimate on stdout (at most 80 columns: one space between columns, short
    durations, the level abbreviated); the calibration and the notes on stderr."""
    cal = plan.calibration
    title = (
        f"sweeper pipeline --task {plan.task} --preset {plan.preset}: {plan.trials} trials, "
        f"freeze at {plan.freeze_at}, {plan.final_seeds} final seeds, {plan.timesteps:,} steps per agent"
    )
    rows = [(s.stage.removesuffix(" grid"), s) for s in plan.stages]
    table = _table(title, "stage", rows, plan.agents, plan.env_steps, plan.wall_seconds)
    console.table(table)
    console.data(
        f"estimated wall time with --workers {plan.workers}: {duration(plan.wall_seconds)} "
        f"(steps: env steps trained; level: compile level, - default; compile, train and eval: work summed over "
        f"workers; wall: elapsed; the grids are "
        f"{', '.join(st.stage.removesuffix(' grid') for st in plan.stages if st.stage.endswith(' grid'))})"
    )
    others = ", ".join(
        f"--workers {n}: {duration(q.wall_seconds)}" for n, q in plans.items() if n != plan.workers
    )
    if others:
        console.data(f"on this machine, {others}")
    console.console.print(
        f"calibration ({cal.device}, host {cal.host}): compile {cal.compile_seconds:.1f} s per program, "
        f"{cal.train_rate:,.0f} env steps/s training (low compile level: {cal.low_compile_seconds:.1f} s, "
        f"{cal.low_train_rate:,.0f} env steps/s), {cal.episode_cost * 1e3:.1f} ms per evaluation episode "
        "per agent; the compilation cache makes repeated programs load in seconds",
        highlight=False,
    )
    for s in plan.stages:
        if s.note:
            console.console.print(f"{s.stage}: {s.note}", highlight=False)
    for note in plan.notes:
        console.console.print(f"note: {note}", highlight=False)
    if not gpu_count():
        console.console.print(
            "with a GPU: the agents of one program train side by side, so a job costs about as much as its "
            f"slowest agent and compiling ({sum(s.programs for s in plan.stages):,} programs) is most of a sweep; "
            "run `sweeper plan` on that machine to measure it there",
            highlight=False,
        )


def run_paper_plan(request: PipelineRequest, method: str, as_json: bool, recalibrate: bool) -> None:
    """What ``final --task target --method method --hparams paper --preset preset --seeds seeds``
    would train (``request``'s task, preset, seeds, chunk, workers), per task (each calibrated at
    the paper row's shapes, the programs it trains): the table on stdout (``as_json``: one JSON
    document: ``hparams``, ``preset``, ``workers``, ``final_seeds``, ``methods``, ``tasks`` (each
    task's plan, as ``plan --json``), ``agents``, ``env_steps``, ``wall_seconds``,
    ``wall_seconds_by_workers``)."""
    target, preset, seeds = request.task, request.preset or "paper", request.seeds
    tasks, paper_methods = paper_targets(target, method)
    p = get_preset(preset)
    seeds = limits.seeds(search_space.FINAL_SEEDS if seeds is None else seeds)
    chunk = parse_chunk(request.chunk)
    k = parse_workers(request.workers)

    def say(name: str) -> None:
        console.console.print(
            f"calibrating {name} on this machine at the paper row's shapes (one small program, once "
            "per host; cached)...",
            highlight=False,
        )

    cores = len(os.sched_getaffinity(0))
    counts = sorted({1, k, cores})
    per: dict[int, dict[str, PipelinePlan]] = {n: {} for n in counts}
    for task in tasks:
        shapes = {name: reference.PAPER_BASE[task][name] for name in SHAPE_NAMES}
        cal = calibration_for(task, shapes, recalibrate, say)
        for n in counts:
            per[n][task] = plan_finals(
                task,
                p,
                cal,
                methods=len(paper_methods),
                final_seeds=seeds,
                chunk=chunk,
                workers=n,
                cores=cores,
                level=levels.setting(),
            )
    wall = {
        n: STARTUP_SECONDS + sum(q.stages[0].wall_seconds for q in plans.values())
        for n, plans in per.items()
    }
    plans = per[k]
    notes = request.plan_notes([(t, q.stages[0].wall_seconds) for t, q in plans.items()])
    if as_json:
        console.document(
            {
                "hparams": "paper",
                "preset": preset,
                "workers": k,
                "final_seeds": seeds,
                "methods": list(paper_methods),
                "tasks": {t: q.as_dict() for t, q in plans.items()},
                "agents": sum(q.agents for q in plans.values()),
                "env_steps": sum(q.env_steps for q in plans.values()),
                "wall_seconds": round(wall[k], 1),
                "wall_seconds_by_workers": {str(n): round(w, 1) for n, w in wall.items()},
                **{said.key: said.value for said in notes},
            }
        )
        return
    title = (
        f"sweeper final --task {target} --hparams paper --preset {preset}: {len(paper_methods)} methods x "
        f"{seeds} seeds per task"
    )
    rows = [(task, q.stages[0]) for task, q in plans.items()]
    agents = sum(q.agents for q in plans.values())
    table = _table(title, "task", rows, agents, sum(q.env_steps for q in plans.values()), wall[k])
    console.table(table)
    console.data(
        f"estimated wall time with --workers {k}: {duration(wall[k])} (the paper's rows: no baseline, no grids; "
        "each task's agents share one program's shapes)"
    )
    others = ", ".join(f"--workers {n}: {duration(w)}" for n, w in wall.items() if n != k)
    if others:
        console.data(f"on this machine, {others}")
    for said in notes:
        console.data(said.text)
    for note in next(iter(plans.values())).notes:
        console.console.print(f"note: {note}", highlight=False)
