"""Where a command's output goes, one rule for every command: data (result tables, summaries,
``--json`` documents) on stdout (``out``, ``data``, ``table``, ``document``), diagnostics and
progress on stderr (``console``, ``line``).

Progress of long commands: rich bars on a terminal, and for batch jobs (Slurm, nohup, CI: stderr
not a terminal) one plain line per finished unit, or one JSON object per event with
``--log-format json`` (:class:`UnitLog`)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TextIO

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table
from rich.text import Text

from sweeper.errors import UsageError

console = Console(stderr=True)
"""Diagnostics and progress: stderr."""
out = Console()
"""Data: stdout (rich finds the file when printing, so a redirected or captured stdout is used)."""


def line(text: str) -> None:
    """One line of a command's progress on stderr; off a terminal printed whole (no wrapping at 80
    columns, no cut), since a batch log is read later and searched line by line. Within
    :func:`json_lines`, a JSON object ``{"kind": "line", "text"}`` (the text without markup)."""
    if _JSON_LINES:
        json_event({"kind": "line", "text": Text.from_markup(text).plain})
        return
    console.print(text, highlight=False, soft_wrap=not is_tty())


_JSON_LINES: list[bool] = []  # non-empty within json_lines


def json_event(event: dict) -> None:
    """One JSON object on one line of stderr (``--log-format json``)."""
    sys.stderr.write(json.dumps(_strict(event), allow_nan=False) + "\n")
    sys.stderr.flush()


@contextlib.contextmanager
def json_lines(enabled: bool = True) -> Iterator[None]:
    """Within the block (a command run with ``--log-format json``), everything the command writes
    on stderr is a JSON object per line: its progress events, its lines (``line``: kind 'line')
    and the diagnostics channel's warnings and notes (kind 'diagnostic'). What native libraries
    print themselves (XLA's C++ logging) is beyond it."""
    if not enabled:
        yield
        return
    from sweeper import diagnostics

    _JSON_LINES.append(True)
    try:
        with diagnostics.to(lambda text: json_event({"kind": "diagnostic", "text": text})):
            yield
    finally:
        _JSON_LINES.pop()


def wants_json_log(argv: list[str]) -> bool:
    """Whether a command line asks for ``--log-format json`` (read before typer parses it, so
    that the exit line of a failing command is JSON too)."""
    for i, arg in enumerate(argv):
        if arg == "--log-format" and i + 1 < len(argv) and argv[i + 1] == "json":
            return True
        if arg == "--log-format=json":
            return True
    return False


def data(text: str) -> None:
    """One line of a command's result on stdout (rich markup allowed); off a terminal printed
    whole, so that a pipe or a file gets it as one line."""
    out.print(text, highlight=False, soft_wrap=not out.is_terminal)


def table(t: Table) -> None:
    """A result table on stdout, never cut: at the console's width (a terminal's, else ``COLUMNS``
    or 80) when it fits, else as wide as it needs (the terminal then wraps long lines, but no
    cell loses characters to an ellipsis)."""
    need = Console(width=10_000).measure(t).maximum
    if need <= out.width:
        out.print(t)
        return
    Console(
        file=out.file,
        width=need,
        highlight=False,
        force_terminal=out.is_terminal,
        # rich annotates Console.color_system as str, but it is one of the names Console accepts
        color_system=out.color_system,  # type: ignore[arg-type]
    ).print(t)


def document(doc: object) -> None:
    """One JSON document on stdout (``--json``; nothing else goes there), strict JSON: a NaN or an
    infinity becomes null, a numpy value its Python one, anything else json cannot write its text."""
    sys.stdout.write(json.dumps(_strict(doc), indent=1, allow_nan=False) + "\n")
    sys.stdout.flush()


def _strict(value: object) -> object:
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    tolist = getattr(value, "tolist", None)  # numpy scalars and arrays
    if callable(tolist):
        return _strict(tolist())
    return str(value)


@contextlib.contextmanager
def data_to_stderr(enabled: bool = True) -> Iterator[None]:
    """While a ``--json`` command works, anything printed on stdout (a library's print) goes to
    stderr instead, so that stdout holds only the document printed after the block."""
    if not enabled:
        yield
        return
    with contextlib.redirect_stdout(sys.stderr):
        yield


LOG_FORMATS: tuple[str, ...] = ("text", "json")
HEARTBEAT_SECONDS = 300.0
"""While one unit trains, a batch log gets a line at most this often (``log_every``: $SWEEPER_LOG_EVERY, s)."""
LOG_EVERY_ENV = "SWEEPER_LOG_EVERY"


def log_every() -> float:
    """$SWEEPER_LOG_EVERY, the seconds between a batch log's lines while one unit trains (default
    HEARTBEAT_SECONDS); a UsageError (one line) unless a positive finite number. Read where a
    batch log is made (``View``: a command that logs checks it before anything is opened)."""
    text = os.environ.get(LOG_EVERY_ENV, "").strip()
    if not text:
        return HEARTBEAT_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise UsageError(
            f"${LOG_EVERY_ENV}={text!r} is not allowed; allowed: a positive number of seconds "
            f"(default {HEARTBEAT_SECONDS:g})"
        )
    return value


@dataclass(frozen=True)
class View:
    """How a sweep command shows progress.

    quiet: no progress at all (summaries still print).
    log_format: 'text' (bars on a terminal, one line per finished unit otherwise) | 'json' (one
      JSON object per event, on a terminal too).
    notes: the stages' notes on stderr, with or without progress (the units a compiled program
      holds, each final method's configuration and what it still trains); off for the Python API
      (``sweeper.api``) unless it shows progress.
    """

    quiet: bool = False
    log_format: str = "text"
    notes: bool = True

    def __post_init__(self) -> None:
        if self.log_format not in LOG_FORMATS:
            raise UsageError(
                f"--log-format {self.log_format!r} is not allowed; allowed: {' | '.join(LOG_FORMATS)}"
            )
        if (
            self.lines
        ):  # it writes a batch log: its line interval is checked before the command starts
            log_every()

    @property
    def bars(self) -> bool:
        return not self.quiet and self.log_format == "text" and is_tty()

    @property
    def lines(self) -> bool:
        return not self.quiet and not self.bars


def clock(seconds: float | None) -> str:
    """``H:MM:SS`` (``-:--:--`` when unknown)."""
    if seconds is None:
        return "-:--:--"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


@dataclass
class UnitLog:
    """Batch-log events of one stage: a line (or JSON object) per finished unit, and a heartbeat
    at most every ``heartbeat_s`` while a unit trains.

    A unit is what a stage counts: a baseline trial, a grid point, a final agent (finals are
    claimed in chunks of seeds; their line counts agents). Fields of every event: ``study``,
    ``kind`` ('trial' | 'point' | 'final' | 'training' | 'pruned'), ``done`` and ``total`` (the stage's count
    after this unit, all commands together), ``value`` (the unit's mean final return over its
    agents; for 'training', the best evaluation so far, with ``unit`` (the batch) and ``step``), ``elapsed_s`` (since this stage began in
    this command) and ``eta_s`` (the rest at this command's rate; null before its first unit).
    """

    label: str
    log_format: str = "text"
    out: TextIO | None = None
    heartbeat_s: float = field(default_factory=log_every)
    now: Callable[[], float] = time.monotonic
    _start: float = field(default=0.0, init=False)
    _finished: int = field(default=0, init=False)  # units this command finished (weights)
    _last: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        self._start = self._last = self.now()

    def _emit(self, event: dict) -> None:
        out = self.out or sys.stderr
        if self.log_format == "json":
            out.write(json.dumps(event) + "\n")
        else:
            name = "best eval" if event["kind"] == "training" else "value"
            value = "" if event["value"] is None else f" {name} {event['value']:.4g}"
            step = f" step {event['step']:,}" if "step" in event else ""
            what = {"final": "final agents"}.get(event["kind"], event["kind"] + "s")
            if event["kind"] == "training":
                what = f"{_plain(event['unit'])[len(event['study']) :].lstrip(': ')} training, done"
            elif event["kind"] == "pruned":
                what = (
                    f"{_plain(event['unit'])[len(event['study']) :].lstrip(': ')} pruned after evaluation "
                    f"{event['segment']}/{event['segments']}, done"
                )
            out.write(
                f"{_plain(event['study'])} {what} {event['done']}/{event['total']}:{step}{value} "
                f"elapsed {clock(event['elapsed_s'])} eta {clock(event['eta_s'])}\n"
            )
        out.flush()
        self._last = self.now()

    def _times(self, done: int, total: int) -> tuple[float, float | None]:
        elapsed = self.now() - self._start
        eta = elapsed / self._finished * max(total - done, 0) if self._finished else None
        return round(elapsed, 3), None if eta is None else round(eta, 3)

    def finished(self, f: dict) -> None:
        """A job was stored: ``f`` = {"units": [{"study", "kind", "value", "weight"}], "done", "total"}."""
        units = f["units"]
        later = sum(u["weight"] for u in units)
        for u in units:
            later -= u["weight"]
            self._finished += u["weight"]
            done = max(f["done"] - later, 0)
            elapsed, eta = self._times(done, f["total"])
            self._emit(
                {
                    "study": u["study"],
                    "kind": u["kind"],
                    "done": done,
                    "total": f["total"],
                    "value": u["value"],
                    "elapsed_s": elapsed,
                    "eta_s": eta,
                }
            )

    def pruned(self, f: dict, done: int | None, total: int | None) -> None:
        """A trial was pruned (a "pruned" event, ``--pruner``): kind 'pruned', with ``unit`` (the
        batch), ``segment`` and ``segments`` (the evaluations it trained, of its budget's)."""
        elapsed, eta = self._times(done or 0, total or 0)
        unit = f.get("label") or self.label
        self._emit(
            {
                "study": unit.split(" ")[0].rstrip(":"),
                "unit": unit,
                "kind": "pruned",
                "done": done or 0,
                "total": total or 0,
                "value": None,
                "segment": f.get("segment", 0),
                "segments": f.get("segments", 0),
                "elapsed_s": elapsed,
                "eta_s": eta,
            }
        )

    def training(self, f: dict, done: int | None, total: int | None) -> None:
        """An evaluation interval ended (a "segment" event): a heartbeat if the log was quiet long enough."""
        if self.now() - self._last < self.heartbeat_s:
            return
        finite = [r for r in f.get("returns", ()) if r is not None]
        elapsed, eta = self._times(done or 0, total or 0)
        unit = f.get("label") or self.label
        self._emit(
            {
                "study": unit.split(" ")[0].rstrip(":"),
                "unit": unit,
                "kind": "training",
                "done": done or 0,
                "total": total or 0,
                "value": max(finite) if finite else None,
                "step": f.get("step", 0),
                "elapsed_s": elapsed,
                "eta_s": eta,
            }
        )


def _plain(name: object) -> str:
    return _CONTROL.sub("", str(name))


@contextlib.contextmanager
def bars(enabled: bool = True) -> Iterator[Progress]:
    """A Progress on stderr (disabled when ``enabled`` is False, e.g. not a terminal and quiet)."""
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=not enabled,
        transient=False,
    )
    with progress:
        yield progress


def is_tty() -> bool:
    return sys.stderr.isatty()


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def shown(name: object, limit: int = 120) -> str:
    """A name from the storage or a shared file, safe to print: control characters (terminal
    escape sequences) removed, rich markup escaped, very long names cut."""
    text = _CONTROL.sub("", str(name))
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return escape(text)
