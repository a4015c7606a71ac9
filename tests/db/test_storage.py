"""Storage URLs and the one-line StorageError for every unusable storage."""

from __future__ import annotations

import errno
import importlib.util
import sqlite3
from pathlib import Path

import pytest

from db import ResultsDB, StorageError, resolve_url

HAS_PSYCOPG2 = importlib.util.find_spec("psycopg2") is not None


def _open_fails(url: str, match: str, **kwargs: object) -> StorageError:
    with pytest.raises(StorageError, match=match) as info:
        ResultsDB.open(url, **kwargs)
    message = str(info.value)
    assert "\n" not in message and message.strip() == message
    return info.value


def test_resolve_url_default_is_data_sweeps_db_under_cwd(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("SWEEPER_STORAGE", raising=False)
    monkeypatch.chdir(tmp_path)
    assert resolve_url(None) == f"sqlite:///{tmp_path}/data/sweeps.db"
    assert (tmp_path / "data").is_dir()


def test_resolve_url_env_var_and_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SWEEPER_STORAGE", "postgresql://u@host/db")
    assert (
        resolve_url(None) == "postgresql+psycopg2://u@host/db"
    )  # SQLAlchemy 2.1 would pick psycopg 3
    assert resolve_url("postgresql+psycopg2://u@h/d") == "postgresql+psycopg2://u@h/d"
    monkeypatch.setenv("SWEEPER_STORAGE", "")
    monkeypatch.chdir(tmp_path)
    assert resolve_url(None) == f"sqlite:///{tmp_path}/data/sweeps.db"
    assert resolve_url("out/x.db") == f"sqlite:///{tmp_path}/out/x.db"
    assert resolve_url(str(tmp_path / "y.db")) == f"sqlite:///{tmp_path}/y.db"
    assert resolve_url("sqlite:///rel.db") == "sqlite:///rel.db"


def test_open_creates_missing_directories(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "r.db"
    ResultsDB.open(str(path)).close()
    assert path.read_bytes()[:16] == b"SQLite format 3\x00"


def test_empty_file_counts_as_a_new_database(tmp_path: Path) -> None:
    path = tmp_path / "empty.db"
    path.touch()
    with ResultsDB.open(f"sqlite:///{path}") as rdb:
        assert rdb.count_runs() == 0


def test_text_file_is_refused_and_left_unchanged(tmp_path: Path) -> None:
    path = tmp_path / "notes.db"
    content = b"these are my notes, not a database\n" * 3
    path.write_bytes(content)
    _open_fails(str(path), "is not an SQLite database")
    _open_fails(f"sqlite:///{path}", "is not an SQLite database", create=False)
    assert path.read_bytes() == content


def test_directory_is_refused(tmp_path: Path) -> None:
    _open_fails(str(tmp_path), "is a directory")


@pytest.mark.parametrize("where", ["under_a_file", "under_proc"])
def test_uncreatable_directory_is_refused(tmp_path: Path, where: str) -> None:
    if where == "under_a_file":
        afile = tmp_path / "afile"
        afile.write_text("x")
        target = afile / "sub" / "r.db"
    else:
        target = Path("/proc/outer-ppo-no-such/dir/r.db")
    _open_fails(str(target), "cannot create directory")
    assert not target.exists()
    if where == "under_a_file":
        assert afile.read_text() == "x"


def test_missing_file_with_create_false(tmp_path: Path) -> None:
    path = tmp_path / "missing.db"
    _open_fails(str(path), "does not exist", create=False)
    assert not path.exists()


def test_create_false_requires_results_tables_and_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "empty.db"
    path.touch()
    _open_fails(str(path), "has no results tables", create=False)
    assert path.read_bytes() == b""


def test_unsupported_scheme() -> None:
    err = _open_fails("mysql://u:secret@localhost/db", "unsupported storage URL scheme 'mysql'")
    assert "sqlite, postgresql, postgresql+psycopg2" in str(err)
    assert "secret" not in str(err)
    _open_fails("sqlite+pysqlcipher:///x.db", "unsupported storage URL scheme")


def test_unreachable_postgresql_server() -> None:
    # With psycopg2: the connection is refused. Without it: the missing driver is named.
    expected = "cannot open results database" if HAS_PSYCOPG2 else "needs the psycopg2 driver"
    err = _open_fails("postgresql://u:secret@127.0.0.1:1/db", expected)
    assert "secret" not in str(err)


@pytest.mark.parametrize(
    "message, lost",
    [
        # PostgreSQL 15 replaying its log after an immediate stop (the chaos run, 2026-12-20)
        (
            'connection to server at "127.0.0.1", port 5432 failed: FATAL:  the database system is not yet accepting '
            "connections\nDETAIL:  Consistent recovery state has not been yet reached.",
            True,
        ),
        (
            "Can't reconnect until invalid transaction is rolled back.  Please rollback() fully before proceeding",
            True,
        ),
        ("server closed the connection unexpectedly", True),
        ('duplicate key value violates unique constraint "leases_pkey"', False),
        ("no such table: runs", False),
    ],
)
def test_connection_lost_tells_an_outage_from_bad_data(message: str, lost: bool) -> None:
    """What outlast waits out (a lost or refused connection) and what it lets through (an error of
    the data or the schema), from the driver's words wrapped as SQLAlchemy and Optuna wrap them."""
    import optuna
    from sqlalchemy.exc import OperationalError, PendingRollbackError

    from db.storage import connection_lost

    wrapped = OperationalError("SELECT 1", {}, Exception(message))
    assert connection_lost(wrapped) is lost
    try:
        try:
            raise PendingRollbackError(message)
        except PendingRollbackError as e:
            raise optuna.exceptions.StorageInternalError(
                "An exception is raised during the commit."
            ) from e
    except optuna.exceptions.StorageInternalError as e:
        assert connection_lost(e) is lost


@pytest.mark.parametrize(
    "error, full",
    [
        (sqlite3.OperationalError("database or disk is full"), True),  # SQLite's SQLITE_FULL
        (OSError(errno.ENOSPC, "No space left on device"), True),
        (
            Exception('could not extend file "base/16384/2619": No space left on device'),
            True,
        ),  # PostgreSQL
        (sqlite3.OperationalError("database is locked"), False),
        (Exception("server closed the connection unexpectedly"), False),
    ],
)
def test_storage_full_is_told_from_other_errors(error: Exception, full: bool) -> None:
    """A full storage (not retried by claims and stores: sweeper.execution.jobs) from the driver's
    error as SQLAlchemy wraps it and as Optuna wraps that."""
    import optuna
    from sqlalchemy.exc import OperationalError

    from db.storage import storage_full

    wrapped = OperationalError("INSERT INTO runs", {}, error)
    assert storage_full(wrapped) is full
    try:
        try:
            raise wrapped
        except OperationalError as e:
            raise optuna.exceptions.StorageInternalError(
                "An exception is raised during the commit."
            ) from e
    except optuna.exceptions.StorageInternalError as e:
        assert storage_full(e) is full
