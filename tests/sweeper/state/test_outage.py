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
