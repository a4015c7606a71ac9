"""Errors the CLI turns into one line and an exit code, without a traceback.

* :class:`UsageError` (exit 2): bad input; the message names what is wrong and what is allowed.
* :class:`SweepError` (exit 1): a sweep that cannot go on (every trial diverging, results that
  could not be stored); the message says what was kept and what to do.
* :class:`Interrupted` (exit 128 + signal): SIGINT or SIGTERM (Slurm's and Kubernetes' preemption
  signal); raised in the main thread by ``install_signal_handlers`` so that running work is
  released before the process ends.
"""

from __future__ import annotations

import signal


class UsageError(Exception):
    """Bad input from the user: the message names what is wrong and what is allowed."""


class SweepError(Exception):
    """A sweep stopped for a reason that is not bad input; the message says what to do."""


class Interrupted(BaseException):
    """The process got SIGINT or SIGTERM. A BaseException, so ordinary handlers let it through."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise(signum: int, _frame: object) -> None:
    raise Interrupted(signum)


def install_signal_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _raise)
