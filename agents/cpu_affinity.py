"""Which CPU core this process's XLA:CPU thread pool is pinned to (see ``agents/_xla.py``).

Each process pins its XLA pool to one core. Several processes on one machine (pytest-xdist
workers, one sweep worker per core on a shared storage) must not all pick the same core, or they
run one at a time. :func:`choose_core` therefore takes, among the cores this process may use, the
one that the fewest threads on the machine are already pinned to (a thread whose affinity is a
single core), counted under a file lock so that processes starting together see each other's
choice. Ties go to the lowest core. ``SWEEPER_XLA_CPU_CORE=N`` picks core N explicitly, and a
process started under ``taskset -c N`` can only pick N.

Pure Python (no JAX): it is used before the CPU client exists.
"""

from __future__ import annotations

import contextlib
import glob
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping

LOCK_PATH = os.path.join(tempfile.gettempdir(), "sweeper-xla-cpu-core.lock")


def pinned_thread_counts(cores: Iterable[int], proc: str = "/proc") -> dict[int, int]:
    """Number of threads on the machine whose affinity is exactly one core, for each of ``cores``.

    Threads that vanish or cannot be inspected while scanning are skipped.
    """
    counts = {int(c): 0 for c in cores}
    for task in glob.glob(os.path.join(proc, "[0-9]*", "task", "[0-9]*")):
        try:
            affinity = os.sched_getaffinity(int(os.path.basename(task)))
        except (OSError, ValueError):
            continue
        if len(affinity) == 1:
            (core,) = affinity
            if core in counts:
                counts[core] += 1
    return counts


def least_claimed(counts: dict[int, int]) -> int:
    """The core with the fewest pinned threads; the lowest such core on ties."""
    if not counts:
        raise ValueError("no cores to choose from")
    return min(counts, key=lambda c: (counts[c], c))


def choose_core(allowed: set[int], env: Mapping[str, str] | None = None) -> int:
    """The core to pin XLA's pool to, among ``allowed`` (this process's affinity).

    ``SWEEPER_XLA_CPU_CORE`` (in ``env``, default ``os.environ``) overrides; it must be one of
    ``allowed``, else ``ValueError`` names the allowed cores.
    """
    env = os.environ if env is None else env
    if not allowed:
        raise ValueError("the process may run on no core")
    explicit = env.get("SWEEPER_XLA_CPU_CORE")
    if explicit is not None:
        try:
            core = int(explicit)
        except ValueError:
            core = -1
        if core not in allowed:
            raise ValueError(
                f"SWEEPER_XLA_CPU_CORE={explicit!r} is not a core this process may "
                f"use; allowed: {', '.join(map(str, sorted(allowed)))}"
            )
        return core
    if len(allowed) == 1:
        return next(iter(allowed))
    return least_claimed(pinned_thread_counts(allowed))


@contextlib.contextmanager
def machine_lock(path: str = LOCK_PATH) -> Iterator[None]:
    """An exclusive advisory lock shared by every process on the machine (no-op if unavailable)."""
    try:
        import fcntl

        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def thread_ids(pid: int | None = None, proc: str = "/proc") -> set[int]:
    """The ids of process ``pid``'s threads (default this process)."""
    pid = os.getpid() if pid is None else pid
    out = set()
    for task in glob.glob(os.path.join(proc, str(pid), "task", "[0-9]*")):
        try:
            out.add(int(os.path.basename(task)))
        except ValueError:
            continue
    return out


def release_helper_threads(
    before: set[int],
    affinity: set[int],
    keep_prefix: str = "tf_",
    pid: int | None = None,
    proc: str = "/proc",
) -> list[int]:
    """Give the threads that started since ``before`` (thread ids) back ``affinity``, except those
    whose name starts with ``keep_prefix``; returns the ids released.

    Creating the XLA:CPU client starts the pool that runs programs (TSL threads, named ``tf_...``:
    ``tf_XLAEigen``) and helper threads (unnamed: they take the creator's name) on which XLA
    compiles. Created while the process is pinned, the helpers stay on the training core, so a
    program compiled on a background thread (``--prefetch``) took that core from the training one
    instead of using a spare core (benchmarks/README.md, "Why the overlap stayed partial, and the fix").
    """
    pid = os.getpid() if pid is None else pid
    released = []
    for tid in sorted(thread_ids(pid, proc) - before):
        try:
            with open(os.path.join(proc, str(pid), "task", str(tid), "comm")) as f:
                name = f.read().strip()
            if name.startswith(keep_prefix):
                continue
            os.sched_setaffinity(tid, affinity)
        except OSError:
            continue  # the thread ended meanwhile
        released.append(tid)
    return released
