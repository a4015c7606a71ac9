"""Riding out a database that goes away for a while: a PostgreSQL restart, a dropped connection.

``outlast(what, fn)`` calls ``fn`` and, while the database is unreachable, calls it again with
backoff (1, 2, 4, ... 30 s between tries), one line per retry on stderr, for at most
``SWEEPER_DB_OUTAGE_SECONDS`` in a row (default 600); then :class:`~sweeper.errors.SweepError`
(exit 1) says what was going on. Only a lost or refused connection counts (``transient``):
anything else (bad data, a refused login, a database that does not exist) is raised at once.
``fn`` must be safe to call again: a read, or work whose failed transaction undid itself.
Inside a PostgreSQL study lock nothing is waited out: the outage ended the lock with its
connection, so the error goes up to the ``outlast`` around the locked section.

Every phase of a command goes through it (start-up, stage set-up, waiting for the freeze or a
grid, claims, reclaims, progress counts), as training and storing results already did, so a
restart costs a command a wait, never its life. The backoff is the one policy of
``sweeper.state.retry``; rows that cannot be stored go to a pending file (``jobs.store``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import TypeVar

import db
from sweeper import diagnostics
from sweeper.errors import SweepError, UsageError
from sweeper.state import retry

T = TypeVar("T")
ENV_VAR = "SWEEPER_DB_OUTAGE_SECONDS"
OUTAGE_SECONDS = 600.0


def outage_seconds() -> float:
    """``SWEEPER_DB_OUTAGE_SECONDS`` (UsageError naming what is allowed), else the default."""
    text = os.environ.get(ENV_VAR, "").strip()
    if not text:
        return OUTAGE_SECONDS
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise UsageError(
            f"{ENV_VAR}={text!r} is not allowed; allowed: a positive number of seconds"
        )
    return value


def transient(error: BaseException) -> bool:
    """Whether ``error`` (or what it was raised from) is a lost or refused database connection."""
    return db.storage.connection_lost(error)


def out_of_space(error: BaseException) -> bool:
    """Whether ``error`` (or what it was raised from) is a storage out of space: not retried, since
    seconds later it is still full (the message says to free space and re-run)."""
    return db.storage.storage_full(error)


def outlast(
    what: str, fn: Callable[[], T], *, seconds: float | None = None, bound: str | None = None
) -> T:
    """``fn()``, retried through a database outage of up to ``seconds`` (default
    ``outage_seconds()``); ``bound`` names that limit in the final message (default the
    setting's name); see the module docstring."""
    limit = outage_seconds() if seconds is None else seconds
    named = bound or (f"{ENV_VAR}={limit:g} s" if seconds is None else f"{limit:g} s")
    started: float | None = None
    attempt = 0
    while True:
        try:
            return fn()
        except Exception as e:
            if not transient(e) or db.leases.holding_server_lock():
                raise  # under a study lock the outage took the lock: the caller's outlast retries
            now = time.monotonic()
            started = now if started is None else started
            if now - started >= limit:
                raise SweepError(
                    f"{what}: the database has been unreachable for {now - started:.0f} s "
                    f"({_brief(e)}); gave up after {named}. Every result stored so "
                    "far is kept: re-run the command when the database is back"
                ) from None
            wait = retry.backoff(attempt, limit - (now - started))
            diagnostics.warn(
                f"{what}: the database is unreachable ({_brief(e)}); retrying in {wait:.0f} s"
            )
            time.sleep(wait)
            attempt += 1


def _brief(e: BaseException) -> str:
    return db.storage.mask_password(db.storage.one_line(e))  # the driver's whole reason
