"""The protocol as a service: a whole ``sweeper.api`` pipeline (the instant fake trainer) through
a storage outage and a pending-file replay prints nothing, and returns the diagnostics with its
summary; the command line prints the same lines on stderr."""

from __future__ import annotations

import optuna
import pytest

import db
import sweeper.api as sw
from sweeper.errors import SweepError
from tests.sweeper.conftest import TINY_SETS

TINY = {s.split("=")[0]: int(s.split("=")[1]) for s in TINY_SETS}
LOST = "(psycopg2.OperationalError) server closed the connection unexpectedly"


def _refuse_first_commits(monkeypatch, times: int) -> None:
    """The storage refuses the first ``times`` result writes (not an outage: kept pending)."""
    real = db.LeaseStore.commit
    calls: list[object] = []

    def refuse(self, keys, owner, records):
        calls.append(keys)
        if len(calls) <= times:
            raise db.StorageError("could not store runs (the server went away)")
        return real(self, keys, owner, records)

    monkeypatch.setattr(db.LeaseStore, "commit", refuse)


def _lose_first_summary(monkeypatch) -> None:
    """The database goes away once while the pipeline reads back its first study's summary."""
    from sweeper.stages import protocol

    real = protocol._study_summary
    lost: list[bool] = []

    def read(*args, **kwargs):
        if not lost:
            lost.append(True)
            raise optuna.exceptions.StorageInternalError(LOST)
        return real(*args, **kwargs)

    monkeypatch.setattr(protocol, "_study_summary", read)


@pytest.mark.integration
def test_an_api_pipeline_through_an_outage_and_a_pending_replay_prints_nothing(
    fake, tmp_path, monkeypatch, capfd
):
    from sweeper.execution import jobs

    monkeypatch.setenv("SWEEPER_PENDING", str(tmp_path / "pending"))
    monkeypatch.setattr(jobs, "WRITE_RETRIES", 2)
    monkeypatch.setattr(jobs.time, "sleep", lambda s: None)
    url = f"sqlite:///{tmp_path / 'api.db'}"
    _refuse_first_commits(monkeypatch, 2)
    with pytest.raises(SweepError, match="kept in"):
        sw.baseline("cartpole", trials=2, preset="smoke", overrides=TINY, storage=url)
    assert list((tmp_path / "pending").rglob("*.json"))
    _lose_first_summary(monkeypatch)
    result = sw.pipeline(
        "cartpole", preset="smoke", trials=2, freeze_at=2, seeds=2, overrides=TINY, storage=url
    )
    assert capfd.readouterr() == ("", "")  # no storage line, no retry, no replay line
    assert not list((tmp_path / "pending").rglob("*.json"))
    assert result["stages"]["baseline"]["complete"] == 2
    said = "\n".join(result.warnings)
    assert "pending agents from" in said, result.warnings
    assert "the database is unreachable" in said, result.warnings


def test_the_command_line_prints_the_same_diagnostics_on_stderr(fake, tmp_path, monkeypatch, capfd):
    from typer.testing import CliRunner

    from sweeper.commands.app import app
    from sweeper.execution import jobs

    monkeypatch.setenv("SWEEPER_PENDING", str(tmp_path / "pending"))
    monkeypatch.setattr(jobs, "WRITE_RETRIES", 2)
    monkeypatch.setattr(jobs.time, "sleep", lambda s: None)
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    _refuse_first_commits(monkeypatch, 2)
    args = ["baseline", "--task", "cartpole", "--preset", "smoke", "--trials", "2"]
    for s in TINY_SETS:
        args += ["--set", s]
    first = CliRunner().invoke(app, [*args, "--storage", url, "--quiet"])
    assert isinstance(first.exception, SweepError)
    assert "storing results failed" in first.stderr and "; retrying" in first.stderr, first.stderr
    again = CliRunner().invoke(app, [*args, "--storage", url, "--quiet"])
    assert again.exit_code == 0, again.output
    assert "stored " in again.stderr and "pending agents from" in again.stderr, again.stderr
