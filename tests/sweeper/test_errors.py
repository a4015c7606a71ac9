"""SIGINT / SIGTERM end a command promptly at any point: an ``Interrupted`` that Python swallows (raised
inside a garbage-collector callback, as JAX runs them during compiles) is raised again in the main
thread, and a process whose main thread is inside XLA (a compile) ends within the grace anyway."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sweeper.errors import EXIT_GRACE_SECONDS
from tests.sweeper.conftest import TINY_SETS

pytestmark = pytest.mark.integration  # starts processes

REPO = Path(__file__).resolve().parents[2]
SWALLOWED = textwrap.dedent(
    """
    import gc, os, signal, sys, time
    from sweeper.errors import Interrupted, install_signal_handlers

    install_signal_handlers()
    fired = []

    def callback(phase, info):  # the signal's handler runs here, where an exception is dropped
        if not fired:
            fired.append(True)
            os.kill(os.getpid(), signal.SIGTERM)
            sum(range(1000))

    gc.callbacks.append(callback)
    try:
        gc.collect()
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            sum(range(1000))
        print("lost")
    except Interrupted as e:
        print(f"raised {e}")
    """
)


def test_an_interrupt_swallowed_in_a_gc_callback_is_raised_again():
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run(
        [sys.executable, "-c", SWALLOWED], capture_output=True, text=True, env=env, timeout=60
    )
    assert out.stdout.strip() == "raised SIGTERM", (out.stdout, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr


def test_sigterm_during_a_compile_ends_the_command_within_the_grace(tmp_path):
    sweeper = Path(sys.executable).with_name("sweeper")
    args = [str(sweeper), "train", "--task", "hopper", "--preset", "smoke", "--no-record"]
    for s in TINY_SETS:
        args += ["--set", s]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    assert proc.stderr is not None
    line = proc.stderr.readline()  # printed just before the program is compiled
    assert line.startswith("training 1 agent(s) on hopper"), line
    time.sleep(2.0)  # inside XLA's compile of Brax's hopper (tens of seconds at any level)
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    rest = proc.stderr.read()
    code = proc.wait(timeout=60)
    took = time.monotonic() - sent
    assert code == 128 + signal.SIGTERM, rest
    assert took < EXIT_GRACE_SECONDS + 2.0, (took, rest)
    assert "interrupted by SIGTERM" in rest and "Traceback" not in rest, rest
