"""CLI glue for the sweep commands: argument checks, storage, progress bars, summaries.

Progress goes to stderr; each command ends with its summary on stdout (``pipeline --json``: one
JSON document, ``pipeline_document``). Run without ``--preset`` and without ``--yes``, a command
first prices its remaining work (``sweeper.commands.budget``)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

from studies import coopt as C
from studies import methods as M
from studies import paper_finals as PF
from studies import search_space as S
from studies import tasks as T
from sweeper import limits
from sweeper.commands import budget
from sweeper.commands import console as P
from sweeper.config import check_sets, get_preset, get_task, parse_sets, resolve
from sweeper.errors import UsageError
from sweeper.execution.chunks import parse_chunk
from sweeper.execution.jobs import Executor
from sweeper.execution.pool import parse_workers
from sweeper.stages import protocol as sweeps
from sweeper.stages.baseline import check_target
from sweeper.stages.coopt import coopt_method
from sweeper.stages.grids import grid_of
from sweeper.stages.paper import paper_targets
from sweeper.state import studies as O
from sweeper.state.leases import Worker, check_timing
from sweeper.state.outage import outlast
from sweeper.state.pruning import check_pruner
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
                slots[slot] = bars.add_task(
                    f"  worker {slot}" if slot else "  batch", total=None, info="", visible=False
                )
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
                    log.training(
                        {**f, "label": labels.get(f.get("slot", 0))},
                        count.get("done"),
                        count.get("target"),
                    )
                elif event == "pruned":
                    log.pruned(f, count.get("done"), count.get("target"))
            if event == "trials":
                running = f" ({f['running']} running)" if f.get("running") else ""
                bars.update(outer, total=f["target"], completed=f["done"], info=running)
            elif event == "waiting":
                bars.update(outer, info=f.get("reason") or "waiting for other workers' trials")
            elif event == "batch":
                bars.reset(
                    slot_bar(f.get("slot", 0)),
                    total=f["segments"],
                    visible=True,
                    info=f"{f['label']}: {f['agents']} agents (compiling)",
                )
            elif event == "segment":
                finite = [r for r in f["returns"] if r is not None]
                best = f"  best eval {max(finite):.2f}" if finite else ""
                bars.update(
                    slot_bar(f.get("slot", 0)),
                    completed=f["segment"],
                    info=f"step {f['step']:,}{best}",
                )
            elif event == "capacity" and view.notes:
                c = f["capacity"]
                P.line(
                    f"{P.shown(f['label'])}: {f['units']} {f['unit']}(s) per program "
                    f"({c.agent_bytes / 2**20:.1f} MiB per agent on a device; {c.budget.platform} "
                    f"x{c.budget.devices}, budget {c.budget.source})"
                )
            elif event == "plan" and view.notes:
                P.line(
                    f"{f.get('label', f['method'])}: {f['source']}; {f['have']} final agents stored, "
                    f"{f['todo']} to train"
                )
            elif event == "note" and view.notes:
                P.line(f"warning: {f['text']}")

        yield on


def api_view(progress: bool) -> P.View:
    """How a sweep called from the Python API (``sweeper.api``) shows itself: nothing, or with
    ``progress`` the command's bars or batch-log lines and its notes, on stderr."""
    return P.View(quiet=not progress, notes=progress)


def _sweep_options(
    task: str,
    preset: str,
    seed: int,
    sets: Sequence[str] | Mapping[str, Any],
    max_failures: int | None = None,
    pruner: str = "none",
    methods: Sequence[str] = ("baseline",),
) -> sweeps.SweepOptions:
    """A tuning sweep's options, every one checked before anything is opened or written (what a
    trial would only find when it is made: a seed out of range, a ``--set`` of a hyperparameter
    that a method of ``methods`` does not own). ``sets``: ``--set``'s ``name=value`` strings, or a
    mapping name -> value (``sweeper.api``)."""
    t = get_task(limits.text(task, "--task", "a task name (see `sweeper tasks`)"))
    get_preset(limits.text(preset, "--preset", "a budget preset"))
    seed = limits.seed(seed)
    if max_failures is not None:
        max_failures = limits.count(max_failures, "--max-failures", limits.MAX_TRIALS)
    fixed = check_sets(sets, t) if isinstance(sets, Mapping) else parse_sets(sets, t)
    for method in methods:  # the values every trial starts from, as a trial resolves them
        resolve(task, method, preset, fixed)
    return sweeps.SweepOptions(
        preset=preset,
        seed=seed,
        sets=tuple(sorted(fixed.items())),
        max_failures=max_failures,
        pruner=check_pruner(limits.text(pruner, "--pruner", "none | median | hyperband")),
    )


def _check_run(storage: str | None, prefetch: bool | None = None, **switches: Any) -> None:
    """The options every sweep command shares, checked before the storage is opened: ``storage``
    (a string or None), ``prefetch`` (True, False or None), ``switches`` (``--flag`` name with
    underscores -> True or False), and the environment's timing settings (``check_timing``)."""
    limits.storage(storage)
    limits.optional_switch(prefetch, "--prefetch")
    for name, value in switches.items():
        limits.switch(value, "--" + name.replace("_", "-"))
    check_timing()


@contextlib.contextmanager
def _storage(
    url: str | None,
    command: str,
    workers: str = "1",
    prefetch: bool | None = None,
    work: Callable[[Storage], budget.Work | None] | None = None,
    show: bool = True,
) -> Iterator[tuple[Storage, Worker, Executor]]:
    """Open the storage, price the ``work`` left where given (``budget.check``: it may ask, or
    refuse), say which storage it is unless not ``show`` (the default depends on the current
    directory), hold it for this sweep command (``sweeps.session``), and start its training
    processes."""
    k = parse_workers(workers)
    with open_storage(url) as st:
        if work is not None:
            budget.check(outlast("pricing the work left", lambda: work(st)))
        if show:
            P.line(f"storage: {st.results.label}" + (f"; {k} worker processes" if k > 1 else ""))
        with sweeps.session(st, command) as worker, sweeps.executor_for(k, prefetch) as executor:
            yield st, worker, executor


def study_summary(st: Storage, study, new: int | None = None) -> dict:
    """What a baseline or grid study holds: ``study``, ``complete`` / ``target`` trials (a grid's
    target: its points), ``failed``, ``new`` (the COMPLETE trials this command trained, given by
    the caller: ``_own_complete``; None: not counted), ``pruned`` (``--pruner``), ``best_value`` and
    ``best_trial`` (None before a COMPLETE trial) and ``best_params`` (its Optuna parameters). Read
    by counts and the best trial alone (``sweeps.overview``), through an outage (``outlast``): the
    stage's work is stored by then, and a restart must not turn it into exit 1."""
    return outlast(f"summarising {study.study_name}", lambda: _study_summary(st, study, new))


def _study_summary(st: Storage, study, new: int | None) -> dict:
    seen = sweeps.overview(st, study)
    complete, best = seen.counts.get("COMPLETE", 0), seen.best
    try:
        target = int(study.user_attrs.get("target", complete))
    except (TypeError, ValueError):
        target = complete
    return {
        "study": study.study_name,
        "complete": complete,
        "target": target,
        "failed": seen.counts.get("FAIL", 0),
        "pruned": seen.counts.get("PRUNED", 0),
        "new": new,
        "best_value": None if best is None else best.value,
        "best_trial": None if best is None else best.number,
        "best_params": {} if best is None else dict(best.params),
    }


def _own_complete(st: Storage, name: str, worker: Worker) -> int:
    """COMPLETE trials of study ``name`` that this command (``worker``) trained, not the ones other
    workers completed meanwhile (0 before the study exists), read through an outage."""

    def count() -> int:
        study = sweeps.load_study(st, name)
        return 0 if study is None else O.owned_complete(study, worker.id)

    return outlast(f"counting {name}'s trials", count)


def _counted(st: Storage, name: str, worker: Worker, run: Callable[[], Any]) -> dict:
    """Run the stage of study ``name`` (``run`` returns its study): its ``study_summary``, ``new``
    counting the COMPLETE trials (or points) this command trained in it."""
    study = run()
    return study_summary(st, study, _own_complete(st, name, worker))


def finals_summary(
    st: Storage, task: str, methods: Sequence[str], seeds: int, added: dict[str, int]
) -> dict:
    """The finals of ``methods``: ``seeds`` (the final seeds asked for) and per method ``added``
    (agents this command trained), ``stored`` (final agents in the storage) and
    ``mean_final_return`` (their mean over finite final returns; None without one). Read through
    an outage, as ``study_summary``."""
    frame = outlast(
        f"summarising the {task} finals", lambda: st.results.runs_frame(task=task, phase="final")
    )
    frame = frame[~frame["study_name"].map(PF.is_paper_study).astype(bool)]  # the tuned finals only
    out = {}
    for m in methods:
        rows = frame[frame["method"] == m]
        finite = rows["final_return"].dropna()
        out[m] = {
            "added": int(added.get(m, 0)),
            "stored": len(rows),
            "mean_final_return": float(finite.mean()) if len(finite) else None,
        }
    return {"seeds": [S.FINAL_SEED_START + i for i in range(seeds)], "methods": out}


def _value(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _study_line(s: dict, unit: str = "trials") -> str:
    best = (
        ""
        if s["best_trial"] is None
        else f"; best value {s['best_value']:.3f} (trial {s['best_trial']})"
    )
    new = "" if s["new"] is None else f", {s['new']} new"
    pruned = f", {s['pruned']} pruned" if s.get("pruned") else ""
    return (
        f"{P.shown(s['study'])}: {s['complete']}/{s['target']} complete {unit}{new}{pruned}{best}"
    )


def _shown(doc: dict, show: bool, as_json: bool, lines: Callable[[dict], Iterable[str]]) -> dict:
    """A command's summary ``doc``, printed on stdout when ``show``: its ``lines``, or with
    ``as_json`` as one JSON document; returned."""
    if show and as_json:
        P.document(doc)
    elif show:
        for text in lines(doc):
            P.data(text)
    return doc


def _finals_lines(task: str, f: dict) -> list[str]:
    seeds = f["seeds"]
    lines = [f"{task} finals, seeds {seeds[0]}..{seeds[-1]}:"]
    width = max(len(m) for m in f["methods"])
    for m, r in f["methods"].items():
        lines.append(
            f"  {m:<{width}}  {r['added']} added, {r['stored']} stored, "
            f"mean final return {_value(r['mean_final_return'])}"
        )
    return lines


def baseline(
    task: str,
    trials: int,
    storage: str | None,
    preset: str | None,
    seed: int,
    sets: Sequence[str],
    view: P.View,
    max_failures: int | None = None,
    workers: str = "1",
    prefetch: bool | None = None,
    yes: bool = False,
    pruner: str = "none",
    show: bool = True,
    as_json: bool = False,
) -> dict:
    """``preset`` None: the default, paper, priced first unless ``yes`` (``budget``). Returns the
    study's summary (``study_summary``, ``new``: the trials this command completed), printed on
    stdout unless not ``show`` (then the storage line is not printed either): its line, or with
    ``as_json`` one JSON document (and nothing else on stdout)."""
    options = _sweep_options(task, preset or "paper", seed, sets, max_failures, pruner)
    check_target(trials)
    _check_run(storage, prefetch)
    work = (
        None
        if preset is not None or yes
        else (
            lambda st: budget.for_tuning(
                st,
                f"baseline --task {task}",
                task,
                options.preset,
                dict(options.sets),
                trials,
                workers=parse_workers(workers),
            )
        )
    )
    with (
        P.data_to_stderr(as_json),
        _storage(storage, f"baseline --task {task}", workers, prefetch, work, show) as (
            st,
            worker,
            ex,
        ),
        _display(f"{task}/baseline trials", view) as on,
    ):
        s = _counted(
            st,
            sweeps.study_name(task, "baseline"),
            worker,
            lambda: sweeps.run_baseline(st, task, trials, options, on, worker, ex),
        )
    return _shown(s, show, as_json, lambda d: [_study_line(d)])


def coopt(
    method: str,
    task: str,
    trials: int,
    storage: str | None,
    preset: str | None,
    seed: int,
    sets: Sequence[str],
    view: P.View,
    max_failures: int | None = None,
    workers: str = "1",
    prefetch: bool | None = None,
    yes: bool = False,
    pruner: str = "none",
    show: bool = True,
    as_json: bool = False,
) -> dict:
    """``coopt METHOD``: the baseline command's options and protocol on ``{task}/coopt-{method}``.
    ``preset`` None: the default, paper, priced first unless ``yes`` (``budget``). Returns and
    shows its summary as ``baseline`` does."""
    name = coopt_method(limits.text(method, "METHOD", "an outer method"))
    options = _sweep_options(
        task, preset or "paper", seed, sets, max_failures, pruner, methods=(name,)
    )
    check_target(trials)
    _check_run(storage, prefetch)
    command = f"coopt {method} --task {task}"
    work = (
        None
        if preset is not None or yes
        else (
            lambda st: budget.for_tuning(
                st,
                command,
                task,
                options.preset,
                dict(options.sets),
                trials,
                workers=parse_workers(workers),
                method=name,
            )
        )
    )
    with (
        P.data_to_stderr(as_json),
        _storage(storage, command, workers, prefetch, work, show) as (st, worker, ex),
        _display(f"{task}/{name} trials", view) as on,
    ):
        s = _counted(
            st,
            sweeps.study_name(task, name),
            worker,
            lambda: sweeps.run_coopt(st, task, method, trials, options, on, worker, ex),
        )
    return _shown(s, show, as_json, lambda d: [_study_line(d)])


def grid(
    method: str,
    task: str,
    freeze_at: int,
    storage: str | None,
    preset: str | None,
    chunk: str | int | None,
    view: P.View,
    seed: int | None = None,
    with_zero: bool = False,
    workers: str = "1",
    yes: bool = False,
    show: bool = True,
    as_json: bool = False,
) -> dict:
    """``preset`` None: the baseline study's, priced first unless ``yes`` (``budget``). Returns and
    shows the grid study's summary as ``baseline`` does (``complete`` / ``target``: points)."""
    get_task(limits.text(task, "--task", "a task name (see `sweeper tasks`)"))
    grid_of(limits.text(method, "METHOD", "an outer method"))
    limits.optional_text(preset, "--preset", "a budget preset, or None for the baseline study's")
    freeze_at = limits.trials(freeze_at, "--freeze-at")
    seed = limits.optional_seed(seed)
    chunk = parse_chunk(chunk)
    _check_run(storage, with_zero=with_zero)
    work = (
        None
        if preset is not None or yes
        else (
            lambda st: budget.for_grid(st, task, method, chunk, parse_workers(workers), with_zero)
        )
    )
    with (
        P.data_to_stderr(as_json),
        _storage(storage, f"grid {method} --task {task}", workers, work=work, show=show) as (
            st,
            worker,
            ex,
        ),
        _display(f"{task}/{method} grid points", view) as on,
    ):
        s = _counted(
            st,
            sweeps.study_name(task, method),
            worker,
            lambda: sweeps.run_grid(
                st, task, method, freeze_at, preset, chunk, seed, with_zero, on, worker, ex
            ),
        )
    return _shown(s, show, as_json, lambda d: [_study_line(d, "points")])


HPARAMS: tuple[str, ...] = ("tuned", "paper")
"""``final --hparams``: tuned (the storage's own baseline study and grids choose each method's
configuration) | paper (the paper's published rows, ``sweeper.stages.paper``)."""


def final(
    task: str,
    method: str,
    seeds: int,
    trials: int | None,
    storage: str | None,
    preset: str | None,
    view: P.View,
    allow_partial: bool = False,
    workers: str = "1",
    yes: bool = False,
    show: bool = True,
    as_json: bool = False,
    hparams: str = "tuned",
) -> dict:
    """``preset`` None: the baseline study's, priced first unless ``yes`` (``budget``). ``trials``
    None: the protocol's 600. ``hparams`` 'paper': ``paper_final``. Returns the finals' summary
    (``finals_summary``), printed on stdout unless not ``show`` (``as_json``: as one JSON document)."""
    if not isinstance(hparams, str) or hparams not in HPARAMS:
        raise UsageError(
            f"--hparams {hparams!r} is not allowed; allowed: tuned (the configurations this storage's "
            "baseline study and grids chose) | paper (the paper's published rows)"
        )
    limits.text(task, "--task", "a task name (see `sweeper tasks`)")
    limits.text(method, "--method", "a method name, all or coopt-METHOD")
    limits.optional_text(preset, "--preset", "a budget preset")
    _check_run(storage, allow_partial=allow_partial)
    if hparams == "paper":
        return paper_final(
            task,
            method,
            seeds,
            trials,
            storage,
            preset,
            view,
            allow_partial,
            workers,
            yes,
            show,
            as_json,
        )
    if PF.is_target(task):
        raise UsageError(
            f"--task {task} names several tasks, which only --hparams paper trains in one command; "
            f"allowed here: one task ({', '.join(T.TASKS)})"
        )
    trials = S.BASELINE_TRIALS if trials is None else limits.trials(trials, "--trials")
    get_task(task)
    methods = sweeps.methods_arg(method)
    seeds = limits.seeds(seeds)
    work = (
        None
        if preset is not None or yes
        else (lambda st: budget.for_final(st, task, methods, seeds, parse_workers(workers)))
    )
    with (
        P.data_to_stderr(as_json),
        _storage(storage, f"final --task {task}", workers, work=work, show=show) as (
            st,
            worker,
            ex,
        ),
        _display(f"{task} finals", view) as on,
    ):
        added = sweeps.run_final(
            st, task, methods, seeds, trials, preset, allow_partial, on, worker, ex
        )
        summary = finals_summary(st, task, methods, seeds, added)
    return _shown(summary, show, as_json, lambda d: _finals_lines(task, d))


def paper_final(
    target: str,
    method: str,
    seeds: int,
    trials: int | None,
    storage: str | None,
    preset: str | None,
    view: P.View,
    allow_partial: bool = False,
    workers: str = "1",
    yes: bool = False,
    show: bool = True,
    as_json: bool = False,
) -> dict:
    """``final --hparams paper``: ``seeds`` fresh agents per task of ``target`` (a paper task, a
    suite or ``paper``) and method at the paper's published rows, in studies ``{task}/{method}@paper``.
    ``preset`` None: the default, paper, priced first unless ``yes`` (``budget``). Returns
    ``paper_finals_summary``, printed as ``final`` prints its summary."""
    tasks, methods = paper_targets(target, method)
    if trials is not None:
        raise UsageError(
            f"--trials {trials} is not allowed with --hparams paper: it picks a baseline study's trial, "
            "and the paper's rows need no study; allowed: --trials with --hparams tuned"
        )
    if allow_partial:
        raise UsageError(
            "--allow-partial is not allowed with --hparams paper: there is no grid to finish; allowed: "
            "--allow-partial with --hparams tuned"
        )
    seeds = limits.seeds(seeds)
    chosen = preset is not None
    preset = preset or "paper"
    get_preset(preset)
    command = f"final --task {target} --hparams paper"
    work = (
        None
        if chosen or yes
        else (
            lambda st: budget.for_paper_final(
                st, command, tasks, methods, seeds, preset, parse_workers(workers)
            )
        )
    )
    with (
        P.data_to_stderr(as_json),
        _storage(storage, command, workers, work=work, show=show) as (st, worker, ex),
        _display(f"{target} paper-row finals", view) as on,
    ):
        added = sweeps.run_paper_final(st, tasks, methods, seeds, preset, on, worker, ex)
        summary = paper_finals_summary(st, tasks, methods, seeds, preset, added)
    return _shown(summary, show, as_json, paper_finals_lines)


def paper_finals_summary(
    st: Storage,
    tasks: Sequence[str],
    methods: Sequence[str],
    seeds: int,
    preset: str,
    added: Mapping[str, Mapping[str, int]],
) -> dict:
    """``final --hparams paper``'s summary: ``hparams`` ('paper'), ``preset``, ``seeds`` (the final
    seeds asked for) and ``tasks``: per task and method its ``study`` ({task}/{method}@paper),
    ``added``, ``stored`` and ``mean_final_return``, as ``finals_summary``; for one task also
    ``methods``, that task's entry (the document of a tuned ``final``). Read through an outage."""
    out: dict[str, dict] = {}
    for task in tasks:
        frame = outlast(
            f"summarising the {task} paper-row finals",
            lambda: st.results.runs_frame(task=task, phase="final"),  # noqa: B023
        )
        out[task] = {}
        for m in methods:
            name = PF.study_name(task, m)
            finite = frame.loc[frame["study_name"] == name, "final_return"].dropna()
            out[task][m] = {
                "study": name,
                "added": int(added.get(task, {}).get(m, 0)),
                "stored": int((frame["study_name"] == name).sum()),
                "mean_final_return": float(finite.mean()) if len(finite) else None,
            }
    doc = {
        "hparams": "paper",
        "preset": preset,
        "seeds": [S.FINAL_SEED_START + i for i in range(seeds)],
        "tasks": out,
    }
    if len(tasks) == 1:
        doc["methods"] = out[tasks[0]]
    return doc


def paper_finals_lines(doc: dict) -> list[str]:
    lines = []
    for task, methods in doc["tasks"].items():
        lines += _finals_lines(
            f"{task} paper-row (preset {doc['preset']})",
            {"seeds": doc["seeds"], "methods": methods},
        )
    return lines


def with_methods(names: Sequence[str]) -> tuple[str, ...]:
    """``pipeline --with``: what the pipeline runs beside the protocol, each once, in the order
    given: opt-in outer methods (their grids after the protocol's) and co-optimised variants
    ``coopt-METHOD`` (their TPE studies after the grids, toward the baseline's target); the
    finals of all of them with the protocol's. UsageError naming the allowed ones."""
    allowed = C.pipeline_extras()
    out: list[str] = []
    for name in names:
        if name not in allowed:
            raise UsageError(
                f"--with {name!r} is not allowed; allowed: {' | '.join(allowed)} (an opt-in method's "
                "grid, or a co-optimisation, and its finals; the protocol's run anyway)"
            )
        if name not in out:
            out.append(name)
    return tuple(out)


def pipeline_targets(
    preset: str,
    trials: int | None,
    freeze_at: int | None,
    seeds: int | None,
    chunk: str | int | None,
) -> tuple[int, int, int]:
    """(trials, freeze_at, seeds) of ``pipeline`` (and ``plan``): the preset's defaults where not
    given, every value checked before anything runs (not when its stage is reached)."""
    from studies import search_space as S

    p = get_preset(preset)
    trials = check_target(trials if trials is not None else p.pipeline_trials or S.BASELINE_TRIALS)
    freeze_at = limits.trials(
        freeze_at if freeze_at is not None else p.pipeline_freeze_at or S.FREEZE_AT, "--freeze-at"
    )
    seeds = limits.seeds(seeds if seeds is not None else p.pipeline_final_seeds or S.FINAL_SEEDS)
    if freeze_at > trials:
        raise UsageError(
            f"--freeze-at {freeze_at} is not allowed; allowed: 1..{trials} (the baseline trials)"
        )
    parse_chunk(chunk)
    return trials, freeze_at, seeds


def pipeline(
    task: str,
    preset: str | None,
    storage: str | None,
    trials: int | None,
    freeze_at: int | None,
    seeds: int | None,
    chunk: str | int | None,
    seed: int,
    sets: Sequence[str],
    view: P.View,
    max_failures: int | None = None,
    with_zero: bool = False,
    workers: str = "1",
    prefetch: bool | None = None,
    yes: bool = False,
    as_json: bool = False,
    pruner: str = "none",
    show: bool = True,
    also: Sequence[str] = (),
) -> dict:
    """baseline -> the protocol's grids (the paper's three) -> finals; every stage resumes from what storage holds.
    ``also`` (``--with``, ``with_methods``): opt-in outer methods whose grids run after the
    protocol's and co-optimisations (``coopt-METHOD``) after those, their finals with the
    protocol's.
    ``preset`` None: the default, paper, priced first unless ``yes`` (``budget``). Ends with a
    summary on stdout (``as_json``: ``pipeline_document`` as one JSON document; nothing unless
    ``show``), and returns it."""
    chosen = preset is not None
    preset = preset or "paper"
    also = with_methods(limits.texts(also, "--with", "method names, e.g. ('outer-adam',)"))
    extra_grids, coopts = C.split_extras(also)
    options = _sweep_options(
        task, preset, seed, sets, max_failures, pruner, methods=("baseline", *coopts)
    )
    trials, freeze_at, seeds = pipeline_targets(preset, trials, freeze_at, seeds, chunk)
    chunk = parse_chunk(chunk)
    _check_run(storage, prefetch, with_zero=with_zero)
    work = (
        None
        if chosen or yes
        else (
            lambda st: budget.for_tuning(
                st,
                f"pipeline --task {task}",
                task,
                preset,
                dict(options.sets),
                trials,
                grids=True,
                seeds=seeds,
                chunk=chunk,
                workers=parse_workers(workers),
                with_zero=with_zero,
                extra=also,
            )
        )
    )
    stages: dict[str, dict] = {}
    with (
        P.data_to_stderr(as_json),
        _storage(storage, f"pipeline --task {task}", workers, prefetch, work, show) as (
            st,
            worker,
            ex,
        ),
    ):
        with _display(f"{task}/baseline trials", view) as on:
            stages["baseline"] = _counted(
                st,
                sweeps.study_name(task, "baseline"),
                worker,
                lambda: sweeps.run_baseline(st, task, trials, options, on, worker, ex),
            )
        for method in (
            *M.PROTOCOL_GRIDS,
            *extra_grids,
        ):  # the paper's grids, then the opt-in ones asked for
            with _display(f"{task}/{method} grid points", view) as on:
                stages[method] = _counted(
                    st,
                    sweeps.study_name(task, method),
                    worker,
                    lambda: sweeps.run_grid(
                        st,
                        task,
                        method,  # noqa: B023
                        freeze_at,
                        preset,
                        chunk,
                        options.seed,
                        with_zero,
                        on,
                        worker,
                        ex,
                    ),
                )
        for (
            name
        ) in coopts:  # co-optimisations: the baseline's protocol and target on {task}/coopt-M
            with _display(f"{task}/{name} trials", view) as on:
                stages[name] = _counted(
                    st,
                    sweeps.study_name(task, name),
                    worker,
                    lambda: sweeps.run_coopt(
                        st,
                        task,
                        C.base_of(name),  # noqa: B023
                        trials,
                        options,
                        on,
                        worker,
                        ex,
                    ),
                )
        with _display(f"{task} finals", view) as on:
            methods = [*sweeps.methods_arg("all"), *extra_grids, *coopts]  # in the stages' order
            added = sweeps.run_final(
                st,
                task,
                methods,
                seeds,
                trials,
                preset,
                progress=on,
                worker=worker,
                executor=ex,
                chunk=None if chunk is None else chunk * S.SEEDS_PER_TRIAL,
            )
            stages["finals"] = finals_summary(st, task, methods, seeds, added)
        doc = pipeline_document(task, preset, st.results.label, trials, freeze_at, stages)
    return _shown(doc, show, as_json, pipeline_lines)


def pipeline_document(
    task: str, preset: str, storage: str, trials: int, freeze_at: int, stages: dict
) -> dict:
    """``pipeline --json``: ``task, preset, storage`` (its label), ``trials`` (the baseline
    target), ``freeze_at``, and ``stages``: ``baseline`` and one per grid method (``study_summary``:
    counts, new trials, best value, trial and parameters), ``finals`` (``finals_summary``: the
    final seeds, per method the agents added and stored and their mean final return)."""
    return {
        "task": task,
        "preset": preset,
        "storage": storage,
        "trials": trials,
        "freeze_at": freeze_at,
        "stages": stages,
    }


def pipeline_lines(doc: dict) -> Iterator[str]:
    """The readable summary: one line per tuning study, then the finals per method."""
    yield (
        f"{doc['task']}: pipeline complete (preset {doc['preset']}, freeze at {doc['freeze_at']}); "
        f"storage {P.shown(doc['storage'])}"
    )
    for method, s in doc["stages"].items():
        if method != "finals":
            yield "  " + _study_line(s, "points" if method in M.GRIDS else "trials")
    for text in _finals_lines(doc["task"], doc["stages"]["finals"]):
        yield "  " + text
