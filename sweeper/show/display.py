"""A sweep's progress as a person sees it: on a terminal, bars (trials done against the target,
and each worker's current batch); otherwise (a batch job's log) or with ``--log-format json``,
one line or JSON object per finished unit and a heartbeat while a long one trains. Used by the
command line, and by the Python API when asked for ``progress``; a ``train``'s bar too."""

from __future__ import annotations

import contextlib
import math
import statistics
import time
from collections.abc import Callable, Iterator

from rich.progress import TaskID

from sweeper.execution import runner
from sweeper.execution.jobs import Progress
from sweeper.show import console


@contextlib.contextmanager
def display(label: str, view: console.View) -> Iterator[Progress]:
    """On a terminal, bars: trials done against the target, and each worker's current batch (its
    segments). Otherwise (a batch job's log) or with ``--log-format json``: one line or JSON
    object per finished unit, and a heartbeat while a long one trains (``console.UnitLog``)."""
    log = console.UnitLog(label, view.log_format) if view.lines else None
    count: dict = {}
    labels: dict[int, str] = {}
    with console.bars(view.bars) as bars:
        outer = bars.add_task(label, total=None, info="")
        slots: dict[int, TaskID] = {}

        def slot_bar(slot: int) -> TaskID:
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
                console.line(
                    f"{console.shown(f['label'])}: {f['units']} {f['unit']}(s) per program "
                    f"({c.agent_bytes / 2**20:.1f} MiB per agent on a device; {c.budget.platform} "
                    f"x{c.budget.devices}, budget {c.budget.source})"
                )
            elif event == "plan" and view.notes:
                console.line(
                    f"{f.get('label', f['method'])}: {f['source']}; {f['have']} final agents stored, "
                    f"{f['todo']} to train"
                )
            elif event == "note" and view.notes:
                console.line(f"warning: {f['text']}")

        yield on


def api_view() -> console.View:
    """How the Python API shows a sweep asked for ``progress``: the command's bars on a terminal,
    else its log lines, and its notes, on stderr (checked at once: ``SWEEPER_LOG_EVERY``)."""
    return console.View(quiet=False, notes=True)


@contextlib.contextmanager
def training_bar(
    evals: int, enabled: bool = True
) -> Iterator[Callable[[runner.SegmentProgress], None]]:
    """A progress bar on stderr over a ``train``'s ``evals`` evaluations (``console.bars``; nothing
    when not ``enabled``), as the ``on_segment`` callback of ``stages.training.train_agents``."""
    with console.bars(enabled) as bars:
        bar = bars.add_task("compiling", total=evals, info="")

        def on_segment(p: runner.SegmentProgress) -> None:
            finite = [r for r in p.mean_returns if r is not None]
            info = (
                f"step {p.step:,}  mean eval return {statistics.fmean(finite):.2f}"
                if finite
                else f"step {p.step:,}"
            )
            bars.update(bar, completed=p.segment, description="training", info=info)

        yield on_segment


@contextlib.contextmanager
def training_log(
    task: str, method: str, log_format: str = "text"
) -> Iterator[Callable[[runner.SegmentProgress], None]]:
    """A ``train``'s batch log: after each evaluation one line (``log_format`` 'json': one JSON
    object, kind 'evaluation') with the evaluations done of all, the env steps per agent, the mean
    evaluation return over the agents (and, in JSON, each agent's), elapsed time and ETA."""
    start = time.monotonic()

    def on_segment(p: runner.SegmentProgress) -> None:
        finite = [r for r in p.mean_returns if r is not None and math.isfinite(r)]
        mean = statistics.fmean(finite) if finite else None
        elapsed = time.monotonic() - start
        eta = elapsed / p.segment * (p.segments - p.segment) if p.segment else None
        if log_format == "json":
            console.json_event(
                {
                    "kind": "evaluation",
                    "task": task,
                    "method": method,
                    "done": p.segment,
                    "total": p.segments,
                    "step": p.step,
                    "value": mean,
                    "returns": list(p.mean_returns),
                    "elapsed_s": round(elapsed, 3),
                    "eta_s": None if eta is None else round(eta, 3),
                }
            )
            return
        value = "" if mean is None else f" mean eval return {mean:.4g}"
        console.line(
            f"{task}/{method} train: evaluation {p.segment}/{p.segments} step {p.step:,}{value} "
            f"elapsed {console.clock(elapsed)} eta {console.clock(eta)}"
        )

    yield on_segment
