"""CLI glue for the sweep commands: argument checks, storage, progress bars, summaries."""

from __future__ import annotations

import contextlib
from typing import Iterator, Sequence

from studies import methods as M
from sweeper.commands import console as P
from sweeper.stages import protocol as sweeps
from sweeper.stages.baseline import check_target
from sweeper.config import get_preset, get_task, parse_sets
from sweeper.errors import UsageError
from sweeper.execution.chunks import parse_chunk
from sweeper.stages.grids import grid_of
from sweeper.execution.jobs import Executor
from sweeper.state.leases import Worker
from sweeper.execution.pool import parse_workers
from sweeper.state.storage import Storage, open_storage


@contextlib.contextmanager
def _display(label: str, view: P.View) -> Iterator[sweeps.Progress]:
    """On a terminal, bars: trials done against the target, and each worker's current batch (its
    segments). Otherwise (a batch job's log) or with ``--log-format json``: one line or JSON
    object per finished unit, and a heartbeat while a long one trains (``P.UnitLog``)."""
    log = P.UnitLog(label, view.log_format) if view.lines else None
    count: dict = {}
    labels: dict[int, str] = {}
    with P.bars(view.bars) as bars:
        outer = bars.add_task(label, total=None, info="")
        slots: dict[int, int] = {}

        def slot_bar(slot: int) -> int:
            if slot not in slots:
                slots[slot] = bars.add_task(f"  worker {slot}" if slot else "  batch", total=None, info="", visible=False)
            return slots[slot]

        def on(event: str, f: dict) -> None:
            if log is not None:
                if event == "finished":
                    log.finished(f)
                elif event == "trials":
                    count.update(f)
                elif event == "batch":
                    labels[f.get("slot", 0)] = f["label"]
                elif event == "segment":
                    log.training({**f, "label": labels.get(f.get("slot", 0))}, count.get("done"), count.get("target"))
            if event == "trials":
                running = f" ({f['running']} running)" if f.get("running") else ""
                bars.update(outer, total=f["target"], completed=f["done"], info=running)
            elif event == "waiting":
                bars.update(outer, info=f.get("reason") or "waiting for other workers' trials")
            elif event == "batch":
                bars.reset(slot_bar(f.get("slot", 0)), total=f["segments"], visible=True,
                           info=f"{f['label']}: {f['agents']} agents (compiling)")
            elif event == "segment":
                finite = [r for r in f["returns"] if r is not None]
                best = f"  best eval {max(finite):.2f}" if finite else ""
                bars.update(slot_bar(f.get("slot", 0)), completed=f["segment"], info=f"step {f['step']:,}{best}")
            elif event == "capacity":
                c = f["capacity"]
                P.line(f"{P.shown(f['label'])}: {f['units']} {f['unit']}(s) per program "
                       f"({c.agent_bytes / 2**20:.1f} MiB per agent on a device; {c.budget.platform} "
                       f"x{c.budget.devices}, budget {c.budget.source})")
            elif event == "plan":
                P.line(f"{f['method']}: {f['source']}; {f['have']} final agents stored, {f['todo']} to train")

        yield on


def _sweep_options(task: str, preset: str, seed: int, sets: Sequence[str],
                   max_failures: int | None = None) -> sweeps.SweepOptions:
    t = get_task(task)
    get_preset(preset)
    return sweeps.SweepOptions(preset=preset, seed=seed, sets=tuple(sorted(parse_sets(sets, t).items())),
                               max_failures=max_failures)


@contextlib.contextmanager
def _storage(url: str | None, command: str, workers: str = "1",
             prefetch: bool | None = None) -> Iterator[tuple[Storage, Worker, Executor]]:
    """Open the storage, say which one it is (the default depends on the current directory), hold
    it for this sweep command (``sweeps.session``), and start its training processes."""
    k = parse_workers(workers)
    with open_storage(url) as st:
        P.line(f"storage: {st.results.label}" + (f"; {k} worker processes" if k > 1 else ""))
        with sweeps.session(st, command) as worker, sweeps.executor_for(k, prefetch) as executor:
            yield st, worker, executor


def _best_line(study) -> str:
    complete = sweeps.complete_trials(study)
    if not complete:
        return f"{study.study_name}: no complete trial"
    best = max(complete, key=lambda t: t.value)
    return f"{study.study_name}: {len(complete)} complete trials; best value {best.value:.3f} (trial {best.number})"


def baseline(task: str, trials: int, storage: str | None, preset: str, seed: int, sets: Sequence[str], view: P.View,
             max_failures: int | None = None, workers: str = "1", prefetch: bool | None = None) -> None:
    options = _sweep_options(task, preset, seed, sets, max_failures)
    check_target(trials)
    with _storage(storage, f"baseline --task {task}", workers, prefetch) as (st, worker, ex), \
            _display(f"{task}/baseline trials", view) as on:
        study = sweeps.run_baseline(st, task, trials, options, on, worker, ex)
        P.line(_best_line(study))


def grid(method: str, task: str, freeze_at: int, storage: str | None, preset: str | None, chunk: str | int | None,
         view: P.View, seed: int | None = None, with_zero: bool = False, workers: str = "1") -> None:
    get_task(task)
    grid_of(method)
    chunk = parse_chunk(chunk)
    with _storage(storage, f"grid {method} --task {task}", workers) as (st, worker, ex), \
            _display(f"{task}/{method} grid points", view) as on:
        study = sweeps.run_grid(st, task, method, freeze_at, preset, chunk, seed, with_zero, on, worker, ex)
        P.line(_best_line(study))


def final(task: str, method: str, seeds: int, trials: int, storage: str | None, preset: str | None, view: P.View,
          allow_partial: bool = False, workers: str = "1") -> None:
    get_task(task)
    methods = sweeps.methods_arg(method)
    with _storage(storage, f"final --task {task}", workers) as (st, worker, ex), _display(f"{task} finals", view) as on:
        added = sweeps.run_final(st, task, methods, seeds, trials, preset, allow_partial, on, worker, ex)
        P.line(f"{task}: final agents added per method: {added}")


def pipeline_targets(preset: str, trials: int | None, freeze_at: int | None, seeds: int | None,
                     chunk: str | int | None) -> tuple[int, int, int]:
    """(trials, freeze_at, seeds) of ``pipeline`` (and ``plan``): the preset's defaults where not
    given, every value checked before anything runs (not when its stage is reached)."""
    from studies import search_space as S

    p = get_preset(preset)
    trials = check_target(trials if trials is not None else p.pipeline_trials or S.BASELINE_TRIALS)
    freeze_at = freeze_at if freeze_at is not None else p.pipeline_freeze_at or S.FREEZE_AT
    seeds = seeds if seeds is not None else p.pipeline_final_seeds or S.FINAL_SEEDS
    if not 0 < freeze_at <= trials:
        raise UsageError(f"--freeze-at {freeze_at} is not allowed; allowed: 1..{trials} (the baseline trials)")
    if seeds <= 0:
        raise UsageError(f"--seeds {seeds} is not allowed; allowed: a positive integer")
    parse_chunk(chunk)
    return trials, freeze_at, seeds


def pipeline(task: str, preset: str, storage: str | None, trials: int | None, freeze_at: int | None, seeds: int | None,
             chunk: str | int | None, seed: int, sets: Sequence[str], view: P.View, max_failures: int | None = None,
             with_zero: bool = False, workers: str = "1", prefetch: bool | None = None) -> None:
    """baseline -> the three grids -> finals; every stage resumes from what storage holds."""
    from studies import search_space as S

    options = _sweep_options(task, preset, seed, sets, max_failures)
    trials, freeze_at, seeds = pipeline_targets(preset, trials, freeze_at, seeds, chunk)
    chunk = parse_chunk(chunk)
    with _storage(storage, f"pipeline --task {task}", workers, prefetch) as (st, worker, ex):
        with _display(f"{task}/baseline trials", view) as on:
            sweeps.run_baseline(st, task, trials, options, on, worker, ex)
        for method in M.GRIDS:
            with _display(f"{task}/{method} grid points", view) as on:
                sweeps.run_grid(st, task, method, freeze_at, preset, chunk, options.seed, with_zero, on, worker, ex)
        with _display(f"{task} finals", view) as on:
            added = sweeps.run_final(st, task, sweeps.methods_arg("all"), seeds, trials, preset, progress=on,
                                     worker=worker, executor=ex,
                                     chunk=None if chunk is None else chunk * S.SEEDS_PER_TRIAL)
        P.line(f"{task}: pipeline complete (preset {preset}); final agents added: {added}; "
               f"storage {st.results.label}")
