"""Choosing the core of XLA's CPU pool: least-claimed core, explicit override, the lock; and that
only that pool stays pinned."""

import ast
import os
import subprocess
import sys
import threading

import pytest

from agents import cpu_affinity
from tests.sweeper.workers import REPO


def test_least_claimed_takes_fewest_then_lowest():
    assert cpu_affinity.least_claimed({0: 5, 1: 2, 2: 2}) == 1
    assert cpu_affinity.least_claimed({3: 0}) == 3
    with pytest.raises(ValueError):
        cpu_affinity.least_claimed({})


def test_explicit_core_must_be_allowed():
    assert cpu_affinity.choose_core({0, 1}, {"SWEEPER_XLA_CPU_CORE": "1"}) == 1
    with pytest.raises(ValueError, match="allowed: 0, 1"):
        cpu_affinity.choose_core({0, 1}, {"SWEEPER_XLA_CPU_CORE": "7"})
    with pytest.raises(ValueError, match="allowed"):
        cpu_affinity.choose_core({0, 1}, {"SWEEPER_XLA_CPU_CORE": "one"})


def test_a_single_allowed_core_is_taken_as_is():
    assert cpu_affinity.choose_core({5}, {}) == 5


def test_counts_a_thread_pinned_to_one_core(tmp_path):
    """A fake /proc holding only this process: pinning one thread adds exactly one to its core."""
    os.symlink(f"/proc/{os.getpid()}", tmp_path / str(os.getpid()))
    allowed = os.sched_getaffinity(0)
    core = max(allowed)
    before = cpu_affinity.pinned_thread_counts(allowed, proc=str(tmp_path))
    pinned, release = threading.Event(), threading.Event()

    def pin():
        os.sched_setaffinity(0, {core})  # this thread only
        pinned.set()
        release.wait(10)

    t = threading.Thread(target=pin)
    t.start()
    try:
        assert pinned.wait(10)
        after = cpu_affinity.pinned_thread_counts(allowed, proc=str(tmp_path))
    finally:
        release.set()
        t.join()
    assert after[core] == before[core] + 1
    assert all(after[c] == before[c] for c in allowed if c != core)


def test_machine_lock_is_exclusive(tmp_path):
    import fcntl

    path = str(tmp_path / "lock")
    with cpu_affinity.machine_lock(path):
        fd = os.open(path, os.O_RDWR)
        try:
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free again
    finally:
        os.close(fd)


@pytest.mark.integration
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")
def test_only_the_pool_that_runs_programs_stays_pinned():
    """A one-device process pins the XLA pool that runs programs (``tf_`` threads) to its core and
    gives the helper threads, on which XLA compiles, the process's cores back."""
    code = (
        "import os, glob\n"
        "import agents._xla\n"
        "rows = []\n"
        "for t in glob.glob(f'/proc/{os.getpid()}/task/*'):\n"
        "    tid = int(t.rsplit('/', 1)[1])\n"
        "    try:\n"  # a thread may end between the listing and the read
        "        rows.append((open(t + '/comm').read().strip(), sorted(os.sched_getaffinity(tid))))\n"
        "    except OSError:\n"
        "        pass\n"
        "print(repr(rows))\n"
    )
    env = dict(os.environ, SWEEPER_XLA_CPU_DEVICES="1", SWEEPER_XLA_CPU_CORE="0")
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    rows = ast.literal_eval(out.stdout.strip().splitlines()[-1])
    everything = sorted(os.sched_getaffinity(0))
    pool = [aff for name, aff in rows if name.startswith("tf_")]
    assert pool and all(aff == [0] for aff in pool)
    assert all(aff == everything for name, aff in rows if not name.startswith("tf_")), rows
