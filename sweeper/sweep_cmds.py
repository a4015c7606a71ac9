"""CLI glue for the sweep commands: argument checks, storage, progress bars, summaries."""

from __future__ import annotations

import contextlib
from typing import Iterator, Sequence

from sweeper import progress as P
from sweeper import sweeps
from sweeper.config import get_preset, get_task, parse_sets
from sweeper.errors import UsageError
from sweeper.storage import open_storage


@contextlib.contextmanager
def _display(label: str, quiet: bool) -> Iterator[sweeps.Progress]:
    """Two bars: trials done against the target, and the current batch's segments."""
    with P.bars(not quiet) as bars:
        outer = bars.add_task(label, total=None, info="")
        inner = bars.add_task("  batch", total=None, info="", visible=False)

        def on(event: str, f: dict) -> None:
            if event == "trials":
                bars.update(outer, total=f["target"], completed=f["done"])
            elif event == "batch":
                what = f"{f['agents']} agents" + (f", {f['trials']} trial(s)" if "trials" in f else f", {', '.join(f['methods'])}")
                bars.reset(inner, total=f["segments"], visible=True, info=f"{what} (compiling)")
            elif event == "segment":
                finite = [r for r in f["returns"] if r is not None]
                best = f"  best eval {max(finite):.2f}" if finite else ""
                bars.update(inner, completed=f["segment"], info=f"step {f['step']:,}{best}")
            elif event == "plan":
                P.console.print(f"{f['method']}: {f['source']}; {f['have']} final agents stored, {f['todo']} to train")

        yield on


def _sweep_options(task: str, preset: str, seed: int, sets: Sequence[str]) -> sweeps.SweepOptions:
    t = get_task(task)
    get_preset(preset)
    return sweeps.SweepOptions(preset=preset, seed=seed, sets=tuple(sorted(parse_sets(sets, t).items())))


def baseline(task: str, trials: int, storage: str | None, preset: str, seed: int, sets: Sequence[str], quiet: bool) -> None:
    options = _sweep_options(task, preset, seed, sets)
    if trials <= 0:
        raise UsageError(f"--trials {trials} is not allowed; allowed: a positive integer")
    with open_storage(storage) as st, _display(f"{task}/baseline trials", quiet) as on:
        study = sweeps.run_baseline(st, task, trials, options, on)
        best = study.best_trial
        P.console.print(f"{study.study_name}: {len(sweeps.complete_trials(study))} complete trials; best value "
                        f"{best.value:.3f} (trial {best.number}); storage {st.results.label}")


def grid(method: str, task: str, freeze_at: int, storage: str | None, preset: str | None, chunk: int, quiet: bool) -> None:
    get_task(task)
    with open_storage(storage) as st, _display(f"{task}/{method} grid points", quiet) as on:
        study = sweeps.run_grid(st, task, method, freeze_at, preset, chunk, progress=on)
        best = study.best_trial
        point = {k: best.params[k] for k in best.params}
        P.console.print(f"{study.study_name}: best grid point {point} with value {best.value:.3f}")


def final(task: str, method: str, seeds: int, trials: int, storage: str | None, preset: str | None, quiet: bool) -> None:
    get_task(task)
    methods = sweeps.methods_arg(method)
    with open_storage(storage) as st, _display(f"{task} finals", quiet) as on:
        added = sweeps.run_final(st, task, methods, seeds, trials, preset, on)
        P.console.print(f"{task}: final agents added per method: {added}")


def pipeline(task: str, preset: str, storage: str | None, trials: int | None, freeze_at: int | None, seeds: int | None,
             chunk: int, seed: int, sets: Sequence[str], quiet: bool) -> None:
    """baseline -> the three grids -> finals; every stage resumes from what storage holds."""
    from studies import search_space as S

    options = _sweep_options(task, preset, seed, sets)
    p = get_preset(preset)
    trials = trials or p.pipeline_trials or S.BASELINE_TRIALS
    freeze_at = freeze_at or p.pipeline_freeze_at or S.FREEZE_AT
    seeds = seeds or p.pipeline_final_seeds or S.FINAL_SEEDS
    if not 0 < freeze_at <= trials:
        raise UsageError(f"--freeze-at {freeze_at} is not allowed; allowed: 1..{trials} (the baseline trials)")
    with open_storage(storage) as st:
        with _display(f"{task}/baseline trials", quiet) as on:
            sweeps.run_baseline(st, task, trials, options, on)
        for method in S.GRIDS:
            with _display(f"{task}/{method} grid points", quiet) as on:
                sweeps.run_grid(st, task, method, freeze_at, preset, chunk, options.seed, progress=on)
        with _display(f"{task} finals", quiet) as on:
            added = sweeps.run_final(st, task, sweeps.methods_arg("all"), seeds, trials, preset, on)
        P.console.print(f"{task}: pipeline complete (preset {preset}); final agents added: {added}; storage {st.results.label}")
