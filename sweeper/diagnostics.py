"""One channel for what a run has to say besides its results: a warning (a retry through a
storage outage, a lease taken over) or a note (pending results stored), one line of text each.

Where the lines go is the caller's choice: by default to stderr, as the command line shows them
(and a script that drives the stages itself sees them); the Python API collects them
(:func:`collecting`) and returns them with its summary, printing nothing."""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Iterator

Sink = Callable[[str], None]
"""Receives one diagnostic line, without its newline."""


def _stderr(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


_sinks: list[Sink] = [_stderr]
_lock = threading.Lock()


def emit(text: str) -> None:
    """One line to the current sink (stderr unless a caller installed another)."""
    _sinks[-1](text)


def warn(text: str) -> None:
    """A ``warning: text`` line."""
    emit(f"warning: {text}")


@contextlib.contextmanager
def to(sink: Sink) -> Iterator[None]:
    """Within the block, diagnostics go to ``sink`` (from every thread of this process)."""
    with _lock:
        _sinks.append(sink)
    try:
        yield
    finally:
        with _lock:
            _sinks.remove(sink)


@contextlib.contextmanager
def collecting() -> Iterator[list[str]]:
    """Within the block, diagnostics are kept, in order, in the list yielded; none is printed."""
    lines: list[str] = []
    with to(lines.append):
        yield lines
