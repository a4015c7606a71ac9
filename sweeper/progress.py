"""Progress display for long commands (rich progress bars on stderr)."""

from __future__ import annotations

import contextlib
import sys
from typing import Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

console = Console(stderr=True)


@contextlib.contextmanager
def bars(enabled: bool = True) -> Iterator[Progress]:
    """A Progress on stderr (disabled when ``enabled`` is False, e.g. not a terminal and quiet)."""
    progress = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn(),
        console=console, disable=not enabled, transient=False,
    )
    with progress:
        yield progress


def is_tty() -> bool:
    return sys.stderr.isatty()
