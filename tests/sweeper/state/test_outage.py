"""The message of an outage waited out too long: the driver's whole reason, and the bound that
really applied (the setting's name only when the setting set it)."""

from __future__ import annotations

import pytest

import db
from sweeper.errors import SweepError
from sweeper.state import outage

REASON = (
    'connection to server at "127.0.0.1", port 1 failed: Connection refused '
    + "(padding the driver's reason) " * 6
    + "Is the server running on that host and accepting TCP/IP connections?"
)


def _refused():
    raise db.StorageError(f"cannot open results database: OperationalError: {REASON}")


def test_the_message_keeps_the_drivers_whole_reason_and_names_the_setting():
    assert outage.transient(db.StorageError(f"x: {REASON}"))
    with pytest.raises(SweepError) as e:
        outage.outlast("opening", _refused, seconds=0.0)
    text = str(e.value)
    assert "accepting TCP/IP connections?" in text, text
    assert outage.ENV_VAR not in text and "gave up after 0 s" in text, text


def test_a_start_up_wait_is_named_as_such(monkeypatch):
    from sweeper.state import storage

    monkeypatch.setattr(storage, "STARTUP_SECONDS", 0.0)
    monkeypatch.setattr(db.ResultsDB, "open", classmethod(lambda cls, url, create=True: _refused()))
    with pytest.raises(Exception) as e:
        storage.open_storage("postgresql://u@127.0.0.1:1/x")
    text = str(e.value)
    assert "the wait for a server at a command's start" in text and outage.ENV_VAR not in text, text
    assert "accepting TCP/IP connections?" in text, text


def test_the_default_bound_names_its_setting(monkeypatch):
    monkeypatch.setenv(outage.ENV_VAR, "0.001")
    monkeypatch.setattr(outage.time, "sleep", lambda s: None)
    with pytest.raises(SweepError, match=f"gave up after {outage.ENV_VAR}=0.001 s"):
        outage.outlast("claiming", _refused)


@pytest.mark.integration
def test_an_outage_inside_a_study_lock_is_raised_not_waited_out(postgres, monkeypatch):
    """A PostgreSQL study lock lives on its connection: when that connection is lost, another
    worker takes the lock at once, so the section must not wait the outage out and go on."""
    from sqlalchemy import text

    monkeypatch.setattr(outage.time, "sleep", lambda s: None)
    calls: list[int] = []

    def refused_once():
        calls.append(1)
        if len(calls) == 1:
            _refused()
        return "done"

    assert outage.outlast("claiming", refused_once) == "done" and len(calls) == 2  # waited out

    url = postgres.create_database()
    with db.ResultsDB.open(url) as mine, db.ResultsDB.open(url) as theirs:
        calls.clear()
        with db.LeaseStore(mine.engine).study_lock("task/baseline"):
            assert db.leases.holding_server_lock()
            with theirs.engine.connect() as conn:  # the lock's session ends (a restart would too)
                conn.execute(
                    text(
                        "SELECT pg_terminate_backend(pid) FROM pg_locks "
                        "WHERE locktype = 'advisory' AND pid <> pg_backend_pid()"
                    )
                )
            with db.LeaseStore(theirs.engine).study_lock("task/baseline"):
                pass  # taken at once: the first holder no longer holds it
            with pytest.raises(db.StorageError):
                outage.outlast("claiming", refused_once)
        assert calls == [1] and not db.leases.holding_server_lock()
