"""No silent weeks: every sweep command prices what it would still train before it starts.

``pipeline``, ``baseline``, ``coopt``, ``grid`` and ``final``, at the default preset, the baseline
study's or an explicit ``--preset`` (whatever the budget), first price their remaining work
(``sweeper.cost.budget``, as ``sweeper plan`` does): over ``LIMIT_SECONDS`` a command asks on a
terminal and refuses off one (exit 2, one line naming the estimate, ``--yes`` and counts that try
it small). Details: docs/decisions/sweeper.md.
"""

from __future__ import annotations

import sys

import typer

from sweeper.cost.budget import Priced, Work, price
from sweeper.cost.calibration import calibration_for
from sweeper.errors import UsageError
from sweeper.show import console


def interactive() -> bool:
    """Whether a person can answer: stdin and stderr are terminals."""
    return sys.stdin.isatty() and sys.stderr.isatty()


def check(work: Priced) -> None:
    """The command line's guard: go on, ask on a terminal, or refuse off one (``UsageError``,
    exit 2) where ``work`` is priced over the limit (see the module's docstring)."""

    first = work if isinstance(work, Work) else next(iter(work or ()), None)
    command = "" if first is None else first.command

    def say(task: str) -> None:
        console.line(
            f"calibrating {task} on this machine to price `{command}` (one small program, once "
            "per host; cached)..."
        )

    p = price(work, say, calibration_for)
    if p is None:
        return
    if not interactive():
        raise UsageError(p.refusal())
    if typer.confirm(f"{p.text}. Start it?", default=False, err=True):
        return
    console.line(f"not started; try it small: {p.small()}, or pass --yes")
    raise typer.Exit(1)
