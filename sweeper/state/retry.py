"""The one retry policy of every storage call: the same backoff (1, 2, 4, ... 30 s between tries)
for a database blip, retried a bounded number of times (:func:`blips`), and for an outage, waited
out for a bounded time (``sweeper.state.outage.outlast``, built on :func:`backoff`). Each retry
says so, one ``warning:`` line on the diagnostics channel (``sweeper.diagnostics``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from sweeper import diagnostics

T = TypeVar("T")
MAX_WAIT_SECONDS = 30.0
BLIP_RETRIES = 6
"""Tries of a call that a blip refused: 1 + 2 + 4 + ... seconds, about a minute in all."""


def backoff(attempt: int, left: float | None = None) -> float:
    """Seconds to wait before try ``attempt + 1`` (``attempt`` from 0); at most ``left`` (the time
    an outage may still last), though never under 0.1 s."""
    wait = min(2.0**attempt, MAX_WAIT_SECONDS)
    return wait if left is None else min(wait, max(0.1, left))


def brief(error: BaseException) -> str:
    """An error's message on one line, at most 160 characters."""
    return " ".join(str(error).split())[:160]


def blips(
    fn: Callable[[], T],
    *,
    errors: tuple[type[BaseException], ...],
    said: Callable[[BaseException], str],
    passes: Callable[[BaseException], bool] = lambda e: False,
    tries: int = BLIP_RETRIES,
) -> T:
    """``fn()``, called again with ``backoff`` while it raises one of ``errors``, at most ``tries``
    times; ``said(error)``: the warning of each retry. An error for which ``passes`` is true (an
    outage, left to ``outlast``; a full storage, never retried) is raised at once, as is the last."""
    for attempt in range(tries):
        try:
            return fn()
        except errors as e:
            if attempt == tries - 1 or passes(e):
                raise
            diagnostics.warn(said(e))
            time.sleep(backoff(attempt))
    raise AssertionError("unreachable")
