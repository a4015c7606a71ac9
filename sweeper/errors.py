"""Errors the CLI turns into one line and an exit code, without a traceback.

* :class:`UsageError` (exit 2): bad input; the message names what is wrong and what is allowed.
* :class:`SweepError` (exit 1): a sweep that cannot go on (every trial diverging, results that
  could not be stored); the message says what was kept and what to do.
* :class:`Interrupted` (exit 128 + signal): SIGINT or SIGTERM (Slurm's and Kubernetes' preemption
  signal); raised in the main thread by ``install_signal_handlers`` so that running work is
  released before the process ends.
"""

from __future__ import annotations

import _thread
import os
import signal
import sys
import threading
import time
from typing import Any


class UsageError(Exception):
    """Bad input from the user: the message names what is wrong and what is allowed."""


class SweepError(Exception):
    """A sweep stopped for a reason that is not bad input; the message says what to do."""


class Interrupted(BaseException):
    """The process got SIGINT or SIGTERM. A BaseException, so ordinary handlers let it through."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


EXIT_GRACE_SECONDS = 8.0
"""After SIGINT / SIGTERM, the process ends within this long even where the main thread cannot run
Python (an XLA compile, a training segment): the grace a cluster gives (Slurm's default 30 s) and
the 10 s a preemption may take."""


def _raise(signum: int, _frame: object) -> None:
    raise Interrupted(signum)


def _rearm(unraisable: Any) -> None:
    """An :class:`Interrupted` raised where Python cannot propagate it (a garbage-collector callback,
    which JAX runs during compiles) is signalled to the main thread again, never dropped."""
    if isinstance(unraisable.exc_value, Interrupted):  # again from a thread, once this hook is left
        threading.Timer(0.05, _thread.interrupt_main, (unraisable.exc_value.signum,)).start()
        return
    _default_unraisable(unraisable)


_default_unraisable = sys.unraisablehook


def _watch(fd: int) -> None:
    """The deadline: woken by a signal's byte on ``fd`` (``signal.set_wakeup_fd``, written at the
    C level even while the main thread is inside XLA), wait :data:`EXIT_GRACE_SECONDS`; a process
    still running then says so and ends (its leases lapse and are reclaimed, as after a kill)."""
    while True:
        try:
            got = os.read(fd, 1)
        except OSError:
            return
        if not got or got[0] not in (signal.SIGINT, signal.SIGTERM):
            continue
        time.sleep(EXIT_GRACE_SECONDS)
        name = signal.Signals(got[0]).name
        os.write(
            2,
            f"interrupted by {name}: not ended {EXIT_GRACE_SECONDS:g} s after it (inside XLA, or "
            "a clean-up that waits), exiting now; the leases of work still running lapse and are "
            "reclaimed; re-run the command to continue\n".encode(),
        )
        os._exit(128 + got[0])


def install_signal_handlers() -> None:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread (which releases running
    work); an Interrupted swallowed on the way is raised again; and whatever the main thread is
    doing, the process ends within :data:`EXIT_GRACE_SECONDS` of the signal. Call from the main
    thread, once, at the command line's start."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _raise)
    if sys.unraisablehook is _rearm:  # installed already: one deadline thread per process
        return
    sys.unraisablehook = _rearm
    read, write = os.pipe()
    os.set_blocking(write, False)
    signal.set_wakeup_fd(write, warn_on_full_buffer=False)
    threading.Thread(target=_watch, args=(read,), daemon=True, name="exit-deadline").start()
