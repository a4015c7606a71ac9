"""A job that ends in an error (a grid chunk, a batch of final seeds) gives its work back through a
database outage: the command reports the training error, not the outage, and leaves no lease
running (the one retry policy, ``Worker.release``; ``settle.fail``'s row deletion too)."""

from __future__ import annotations

import pytest

import db
import sweeper.api as sw
from tests.sweeper.conftest import TINY_SETS

TINY = {s.split("=")[0]: int(s.split("=")[1]) for s in TINY_SETS}
LOST = "(psycopg2.OperationalError) server closed the connection unexpectedly"


@pytest.fixture
def storage(tmp_path, monkeypatch):
    from sweeper.execution import runner
    from sweeper.state import outage
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setattr(outage.time, "sleep", lambda s: None)
    url = f"sqlite:///{tmp_path / 'abort.db'}"
    sw.baseline("cartpole", trials=2, preset="smoke", overrides=TINY, storage=url)
    return url


def _fail_first_training_and_lose_the_database_twice(monkeypatch) -> list[int]:
    from sweeper.execution import runner

    trained, refused = [], []
    real_train, real_release = runner.train, db.LeaseStore.release

    def train(configs, seeds, *args, **kwargs):
        trained.append(len(seeds))
        if len(trained) == 1:
            raise RuntimeError("XLA ran out of memory")
        return real_train(configs, seeds, *args, **kwargs)

    def release(self, keys, owner):
        refused.append(1)
        if len(refused) <= 2:
            raise db.StorageError(LOST)
        return real_release(self, keys, owner)

    monkeypatch.setattr(runner, "train", train)
    monkeypatch.setattr(db.LeaseStore, "release", release)
    return refused


def _running_leases(url: str) -> list:
    from sweeper.state.storage import open_storage

    with open_storage(url, create=False) as st:
        return [
            lease
            for study in st.optuna.get_all_studies()
            for kind in ("trial", "grid", "final")
            for lease in st.leases.leases(study.study_name, kind)
            if lease.state == "running"
        ]


@pytest.mark.parametrize("stage", ["grid", "final"])
def test_a_failed_job_gives_its_work_back_through_an_outage(storage, monkeypatch, stage):
    refused = _fail_first_training_and_lose_the_database_twice(monkeypatch)
    with pytest.raises(RuntimeError, match="out of memory"):
        if stage == "grid":
            sw.grid("outer-lr", "cartpole", freeze_at=2, preset="smoke", storage=storage, chunk=8)
        else:
            sw.final("cartpole", method="baseline", preset="smoke", storage=storage, seeds=2)
    assert len(refused) > 2  # the release was tried again after the outage, not given up
    assert _running_leases(storage) == []
