"""One storage URL for both Optuna's studies and the per-agent results tables.

``sqlite:///PATH`` (default ``data/sweeps.db``, one process at a time: Optuna warns that SQLite
is unsafe for parallel writers), ``postgresql://...`` for many machines. A bad URL, an unwritable
path, a file that is not a database or an unreachable server is a :class:`UsageError`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import optuna

import db
from sweeper.errors import SweepError, UsageError
from sweeper.state.outage import outlast, transient

optuna.logging.set_verbosity(optuna.logging.WARNING)

CREATE_ATTEMPTS = 6


@dataclass
class Storage:
    url: str
    results: db.ResultsDB = field(repr=False)
    optuna: optuna.storages.RDBStorage = field(repr=False)
    leases: db.LeaseStore = field(repr=False)
    inode: int | None = None  # an SQLite file's, as opened (``leases.sqlite_file_lock`` checks it)

    def __repr__(self) -> str:
        return f"Storage({db.storage.display_url(self.url)!r})"

    @property
    def is_sqlite(self) -> bool:
        return self.url.startswith("sqlite")

    def close(self) -> None:
        self.results.close()

    def __enter__(self) -> Storage:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


STARTUP_SECONDS = (
    30.0  # a server that refuses connections this long at start-up counts as unreachable
)
STARTUP_BOUND = f"{STARTUP_SECONDS:g} s, the wait for a server at a command's start"


def open_storage(url: str | None, create: bool = True) -> Storage:
    """Open (and with ``create`` make) the storage; raises UsageError with a one-line message.

    A server that is restarting (connections refused or dropped) is waited for, up to
    ``STARTUP_SECONDS``, one line per retry (``sweeper.state.outage``); one still unreachable then, or
    any other failure, is bad input (exit 2)."""
    try:
        results = outlast(
            "opening the storage",
            lambda: db.ResultsDB.open(url, create=create),
            seconds=STARTUP_SECONDS,
            bound=STARTUP_BOUND,
        )
    except db.StorageError as e:
        raise UsageError(f"storage: {e}") from None
    except SweepError as e:
        raise UsageError(f"storage: {e}") from None
    resolved = results.url
    # PostgreSQL: test pooled connections before use, so a connection the server dropped (a restart,
    # pg_terminate_backend) is replaced instead of failing the next heartbeat or tell.
    kwargs = (
        {"connect_args": {"timeout": 60}}
        if resolved.startswith("sqlite")
        else {"pool_pre_ping": True}
    )

    def make_optuna() -> optuna.storages.RDBStorage:
        for attempt in range(CREATE_ATTEMPTS):
            try:
                # workers starting together on a new database create Optuna's tables one at a time
                with results.schema_lock():
                    return optuna.storages.RDBStorage(resolved, engine_kwargs=kwargs)
            except (
                db.storage.DatabaseError,
                ValueError,
                RuntimeError,
                optuna.exceptions.StorageInternalError,
            ) as e:
                if transient(e):
                    raise  # the server is away: outlast waits for it
                if attempt == CREATE_ATTEMPTS - 1 or isinstance(e, ValueError):
                    raise UsageError(
                        f"storage {results.label}: Optuna cannot use it: "
                        f"{db.storage.mask_password(' '.join(str(e).split())[:300])}"
                    ) from None
                time.sleep(0.3 * (attempt + 1))
        raise AssertionError("unreachable")

    try:
        storage = outlast(
            "opening Optuna's tables", make_optuna, seconds=STARTUP_SECONDS, bound=STARTUP_BOUND
        )
    except (UsageError, SweepError) as e:
        results.close()
        raise UsageError(
            str(e) if isinstance(e, UsageError) else f"storage {results.label}: {e}"
        ) from None
    except BaseException:
        results.close()
        raise
    return Storage(resolved, results, storage, db.LeaseStore(results.engine), _inode(resolved))


def _inode(url: str) -> int | None:
    """The inode of an SQLite storage's file now (-1 when it is gone), None for other storages."""
    try:
        path = db.storage.sqlite_path(db.storage.parse_url(url))
    except db.StorageError:
        return None
    if path is None:
        return None
    try:
        return os.stat(path).st_ino
    except OSError:
        return -1


def study_names(storage: Storage) -> list[str]:
    return sorted(optuna.get_all_study_names(storage.optuna))


def new_sqlite_file(url: str | None) -> Path | None:
    """The file an SQLite storage ``url`` would be made in, when it does not exist yet (None when
    it exists, or for other and in-memory storages, or a URL that opening will refuse)."""
    try:
        path = db.storage.sqlite_path(db.storage.parse_url(db.storage.resolve_url(url)))
    except db.StorageError:
        return None
    return path if path is not None and not path.exists() else None


def discard_unused(path: Path) -> bool:
    """Remove ``path``, an SQLite file a refused command made, with the files beside it, when no
    other command holds it (``leases.sqlite_file_lock``) and it holds no study. True if removed.

    A command that opened the file meanwhile finds another file, or none, when it takes the lock
    (``Storage.inode``), and stops."""
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False  # another command holds it: it is that command's now
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
            names = optuna.get_all_study_names(f"sqlite:///{path}") if same else ["?"]
        except Exception:
            return False
        if names:
            return False
        for leftover in (path, *(path.with_name(path.name + s) for s in SQLITE_SIDE_FILES)):
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()
        return True
    finally:
        os.close(fd)


SQLITE_SIDE_FILES: tuple[str, ...] = (".lock", "-journal", "-wal", "-shm")
"""What a command leaves beside an SQLite file: its lock note and SQLite's own files."""
