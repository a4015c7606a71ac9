"""Who owns sweep work, and whether that owner is still alive (the storage side is ``db.leases``).

Every sweep command registers itself as a *worker*: host, pid and the process start time, and a
heartbeat that a background thread refreshes every ``HEARTBEAT_SECONDS`` for the whole command,
through compilation, training and the final evaluation alike. An owner is dead when

* it stopped (a clean exit releases its running work first, so this only matters after a crash
  in the middle of releasing), or
* it ran on this host and its process is gone (or the pid now belongs to a younger process):
  noticed at once, which is what heals a SIGKILLed worker on the next command, or
* its heartbeat is older than ``stale_seconds`` on the database server's clock (another host).

SQLite storages are used by one process at a time: sweep commands hold an exclusive lock on a
``<database>.lock`` file next to the database (``sqlite_file_lock``).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
import threading
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import db
from sweeper import diagnostics
from sweeper.errors import UsageError
from sweeper.state.outage import outlast

HEARTBEAT_SECONDS = 15.0
STALE_SECONDS = 300.0  # 20 missed heartbeats
HOST_ENV, HEARTBEAT_ENV, STALE_ENV = (
    "SWEEPER_HOSTNAME",
    "SWEEPER_HEARTBEAT_SECONDS",
    "SWEEPER_STALE_SECONDS",
)


def stale_seconds() -> float:
    """After how long without a heartbeat a lease is reclaimable ($SWEEPER_STALE_SECONDS)."""
    return _env_seconds(STALE_ENV, STALE_SECONDS)


def _env_seconds(name: str, default: float) -> float:
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise UsageError(
            f"${name}={text!r} is not a number of seconds; allowed: a positive number"
        ) from None
    if not value > 0:
        raise UsageError(f"${name}={text!r} is not allowed; allowed: a positive number of seconds")
    return value


@dataclass(frozen=True)
class Identity:
    host: str
    pid: int
    started: int | None  # process start time in clock ticks since boot (Linux), None elsewhere


def process_started(pid: int) -> int | None:
    """The start time of process ``pid`` (field 22 of /proc/PID/stat), or None if unknown."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            stat = f.read()
    except OSError:
        return None
    try:
        return int(stat[stat.rindex(")") + 2 :].split()[19])  # fields after the command name
    except (ValueError, IndexError):
        return None


def this_process() -> Identity:
    """This process. ``$SWEEPER_HOSTNAME`` overrides the host name: set it where several machines
    (containers, say) share one, so that none takes another's live worker for a dead local one."""
    host = os.environ.get(HOST_ENV, "").strip() or socket.gethostname()
    return Identity(host, os.getpid(), process_started(os.getpid()))


def process_alive(pid: int, started: int | None) -> bool:
    """True if ``pid`` runs here and, where known, is the same process (same start time)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, another user's
    if started is None:
        return True
    now = process_started(pid)
    return now is None or now == started


def is_dead(row: db.WorkerRow | None, now: float, stale_seconds: float, me: Identity) -> bool:
    """Whether the owner described by ``row`` (None: never registered) can be taken for dead."""
    if row is None or row.stopped:
        return True
    if row.host == me.host and not process_alive(row.pid, row.started):
        return True
    return now - row.heartbeat > stale_seconds


def check_timing(
    heartbeat_seconds: float | None = None, stale_seconds: float | None = None
) -> tuple[float, float]:
    """(heartbeat, stale) seconds of a worker: the arguments, else $SWEEPER_HEARTBEAT_SECONDS and
    $SWEEPER_STALE_SECONDS, else HEARTBEAT_SECONDS and STALE_SECONDS; a UsageError (one line)
    for a value that is not a positive number or a stale time that would reclaim live workers.
    The sweep commands check it before they open a storage (a refused command writes nothing)."""
    heartbeat = heartbeat_seconds or _env_seconds(HEARTBEAT_ENV, HEARTBEAT_SECONDS)
    stale = stale_seconds or _env_seconds(STALE_ENV, STALE_SECONDS)
    if stale <= 2 * heartbeat:
        raise UsageError(
            f"stale after {stale:g} s with a heartbeat every {heartbeat:g} s "
            "would reclaim live workers; allowed: stale seconds above twice the heartbeat"
        )
    return heartbeat, stale


class Worker:
    """This command as an owner of leases: registered on enter, heartbeating, stopped on exit."""

    def __init__(
        self,
        store: db.LeaseStore,
        command: str,
        heartbeat_seconds: float | None = None,
        stale_seconds: float | None = None,
    ) -> None:
        """``heartbeat_seconds`` / ``stale_seconds`` default to $SWEEPER_HEARTBEAT_SECONDS and
        $SWEEPER_STALE_SECONDS, else HEARTBEAT_SECONDS and STALE_SECONDS."""
        self.store = store
        self.command = command
        self.identity = this_process()
        self.heartbeat_seconds, self.stale_seconds = check_timing(heartbeat_seconds, stale_seconds)
        self.id = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._warned = False

    def __enter__(self) -> Worker:
        self.id = outlast(
            "registering this command as a worker",
            lambda: self.store.register(
                self.identity.host, self.identity.pid, self.identity.started, self.command
            ),
        )
        self._thread = threading.Thread(target=self._beat, name="sweeper-heartbeat", daemon=True)
        self._thread.start()
        return self

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_seconds):
            try:
                self.store.heartbeat(self.id)
                self._warned = False
            except db.StorageError as e:  # a blip: try again next beat, say so once
                if not self._warned:
                    diagnostics.warn(f"heartbeat not written ({e}); retrying")
                    self._warned = True

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with contextlib.suppress(db.StorageError):
            self.store.stop(self.id)

    def release(self, keys: Sequence[db.leases.LeaseKey], what: str) -> list[db.LeaseRow]:
        """Release this worker's running leases ``keys`` (``db.LeaseStore.release``: the rows
        released), through a database outage (``outlast``): a job that ends in an outage (a pruned
        trial, say) must not end the command and leave its lease behind."""
        return outlast(what, lambda: self.store.release(keys, self.id))

    def dead(self, owners: Iterable[str]) -> set[str]:
        """The owners among ``owners`` that are dead (never this worker)."""
        wanted = {o for o in owners if o != self.id}
        if not wanted:
            return set()
        rows = self.store.workers(wanted)
        now = self.store.now()
        return {o for o in wanted if is_dead(rows.get(o), now, self.stale_seconds, self.identity)}


@contextlib.contextmanager
def sqlite_file_lock(url: str, inode: int | None = None) -> Iterator[None]:
    """Hold ``<database>.lock`` exclusively for a sweep command on an SQLite storage.

    Raises UsageError, naming the holder's pid, when another command holds it, and when the file
    is no longer the one the command opened (``inode``, ``Storage.inode``). Nothing for other
    storages (PostgreSQL coordinates many writers itself).
    """
    path = _sqlite_path(url)
    if path is None:
        yield
        return
    real = Path(os.path.realpath(path))
    # the lock is on the database file itself (flock is per inode, so every symlink and hard link
    # to it meets the same lock; SQLite's own locks are fcntl ranges, which flock does not touch);
    # the holder's pid is noted beside the real file
    fd = os.open(real, os.O_RDWR | os.O_CREAT, 0o644)
    note = real.with_name(real.name + ".lock")
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = note.read_text(errors="replace").strip()[:64] or "?"
            except OSError:
                holder = "?"
            raise UsageError(
                f"{path} is in use by another sweeper command (pid {holder}); an SQLite storage takes one "
                "command at a time: run one command with --workers K, or use a PostgreSQL --storage for several"
            ) from None
        if inode is not None and os.fstat(fd).st_ino != inode:
            # removed by a command refused on this new storage (``storage.discard_unused``)
            raise UsageError(
                f"{path} was removed while this command started (another command refused on a new "
                "storage removes the file it made); run this command again"
            )
        with contextlib.suppress(OSError):
            note.write_text(str(os.getpid()))
        yield
    finally:
        os.close(fd)  # releases the lock


def _sqlite_path(url: str) -> Path | None:
    try:
        return db.storage.sqlite_path(db.storage.parse_url(url))
    except db.StorageError:
        return None
