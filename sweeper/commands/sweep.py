"""The sweep commands' printing: a request (``sweeper.stages.requests``) goes to the protocol
(``sweeper.stages.protocol``); progress goes to stderr, each command ends with its summary on
stdout (``--json``: one JSON document, the summary's ``document()``). Run without ``--yes``, a
command first prices its remaining work, whatever its preset (``sweeper.commands.budget``)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator

from studies import methods
from sweeper.commands import budget
from sweeper.cost import budget as pricing
from sweeper.execution.jobs import Progress
from sweeper.show import console
from sweeper.show.display import display as _display
from sweeper.stages import protocol, requests
from sweeper.state.outage import outlast
from sweeper.state.storage import Storage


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
    return f"{console.shown(s['study'])}: {s['complete']}/{s['target']} complete {unit}{new}{pruned}{best}"


def _shown(doc: dict, as_json: bool, lines: Callable[[dict], Iterable[str]]) -> None:
    """A command's summary ``doc`` on stdout: its ``lines``, or with ``as_json`` one JSON document."""
    if as_json:
        console.document(doc)
    else:
        for text in lines(doc):
            console.data(text)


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


class _Hooks:
    """The command line's view of a run (``protocol.Hooks``): the work left priced once the
    storage is open (``budget.check``: it may ask, or refuse) where ``work`` is given, the storage
    named on stderr, and each stage's bars or log lines (``_display``)."""

    def __init__(self, view: console.View, work: Callable[[Storage, int], pricing.Priced] | None):
        self.view, self.work = view, work

    def opened(self, storage: Storage, workers: int) -> None:
        work = self.work
        if work is not None:
            budget.check(outlast("pricing the work left", lambda: work(storage, workers)))
        console.line(
            f"storage: {storage.results.label}"
            + (f"; {workers} worker processes" if workers > 1 else "")
        )

    def stage(self, label: str) -> contextlib.AbstractContextManager[Progress]:
        return _display(label, self.view)


def baseline(
    request: requests.TuningRequest, view: console.View, yes: bool = False, as_json: bool = False
) -> None:
    """``baseline`` or ``coopt METHOD`` (``request.outer``). ``preset`` None: the default,
    paper; whatever the preset, priced first unless ``yes`` (``budget``). Ends with the study's
    line on stdout, or with ``as_json`` one JSON document (and nothing else on stdout)."""
    c = protocol.check_tuning(request)
    with console.data_to_stderr(as_json), console.json_lines(view.log_format == "json"):
        hooks = _Hooks(view, None if yes else pricing.work_for(c))
        s = protocol.run_tuning(c, hooks).document()
    _shown(s, as_json, lambda d: [_study_line(d)])


def grid(
    request: requests.GridRequest, view: console.View, yes: bool = False, as_json: bool = False
) -> None:
    """``preset`` None: the baseline study's; priced first unless ``yes`` (``budget``). Shows the
    grid study's summary as ``baseline`` does (``complete`` / ``target``: points)."""
    c = protocol.check_grid(request)
    with console.data_to_stderr(as_json), console.json_lines(view.log_format == "json"):
        hooks = _Hooks(view, None if yes else pricing.work_for(c))
        s = protocol.run_grid_request(c, hooks).document()
    _shown(s, as_json, lambda d: [_study_line(d, "points")])


def final(
    request: requests.FinalRequest, view: console.View, yes: bool = False, as_json: bool = False
) -> None:
    """``preset`` None: the baseline study's (``--hparams paper``: the default, paper); priced
    first unless ``yes`` (``budget``). Shows the finals' summary (``as_json``: one JSON document)."""
    c = protocol.check_final(request)
    r = c.request
    lines: Callable[[dict], Iterable[str]] = (
        paper_finals_lines
        if isinstance(c, protocol.CheckedPaperFinal)
        else lambda d: _finals_lines(r.task, d)
    )
    with console.data_to_stderr(as_json), console.json_lines(view.log_format == "json"):
        hooks = _Hooks(view, None if yes else pricing.work_for(c))
        s = protocol.run_finals(c, hooks).document()
    _shown(s, as_json, lines)


def pipeline(
    request: requests.PipelineRequest, view: console.View, yes: bool = False, as_json: bool = False
) -> None:
    """``protocol.run_pipeline``. ``preset`` None: the default, paper; whatever the preset,
    priced first unless ``yes`` (``budget``). Ends with a summary on stdout (``as_json``: the
    pipeline's document)."""
    c = protocol.check_pipeline(request)
    with console.data_to_stderr(as_json), console.json_lines(view.log_format == "json"):
        hooks = _Hooks(view, None if yes else pricing.work_for(c))
        doc = protocol.run_pipeline(c, hooks).document()
    _shown(doc, as_json, pipeline_lines)


def paper_finals_lines(doc: dict) -> list[str]:
    lines = []
    for task, by_method in doc["tasks"].items():
        lines += _finals_lines(
            f"{task} paper-row (preset {doc['preset']})",
            {"seeds": doc["seeds"], "methods": by_method},
        )
    return lines


def pipeline_lines(doc: dict) -> Iterator[str]:
    """The readable summary: one line per tuning study, then the finals per method (a pipeline
    stopped early says so, and why, in its first line)."""
    ended = "complete" if doc.get("stopped") is None else f"stopped {doc['stopped']}"
    yield (
        f"{doc['task']}: pipeline {ended} (preset {doc['preset']}, freeze at {doc['freeze_at']}); "
        f"storage {console.shown(doc['storage'])}"
    )
    for method, s in doc["stages"].items():
        if method != "finals":
            yield "  " + _study_line(s, "points" if method in methods.GRIDS else "trials")
    for text in _finals_lines(doc["task"], doc["stages"]["finals"]):
        yield "  " + text
