"""Progress display for long commands (rich progress bars on stderr)."""

from __future__ import annotations

import contextlib
import re
import sys
from typing import Iterator

from rich.console import Console
from rich.markup import escape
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


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


def shown(name: object, limit: int = 120) -> str:
    """A name from the storage or a shared file, safe to print: control characters (terminal
    escape sequences) removed, rich markup escaped, very long names cut."""
    text = _CONTROL.sub("", str(name))
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return escape(text)
