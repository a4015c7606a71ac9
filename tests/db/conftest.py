"""Fixtures for the results database tests: temporary SQLite files and record factories."""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from db import ResultsDB, RunRecord

RecordFactory = Callable[..., RunRecord]


@pytest.fixture
def db_path(tmp_path: Path) -> Path:
    return tmp_path / "results.db"


@pytest.fixture
def results_db(db_path: Path) -> Iterator[ResultsDB]:
    rdb = ResultsDB.open(str(db_path))
    yield rdb
    rdb.close()


@pytest.fixture
def make_record() -> RecordFactory:
    """A factory of valid records; keyword arguments override fields."""

    def factory(**overrides: Any) -> RunRecord:
        seed = overrides.get("seed", 7)
        fields: dict[str, Any] = {
            "study_name": "hopper/baseline",
            "trial_number": 0,
            "task": "hopper",
            "suite": "brax",
            "method": "baseline",
            "phase": "sweep",
            "seed": seed,
            "hyperparameters": {
                "actor_lr": 3e-4,
                "gamma": 0.99,
                "num_envs": 64,
                "action_masks": True,
            },
            "total_timesteps": 20_000,
            "final_return": 100.0 + seed,
            "status": "ok",
            "wall_seconds": 1.25,
            "created_at": dt.datetime(2025, 1, 2, 3, 4, 5, 678901, tzinfo=dt.UTC),
            "evaluations": ((1000, 10.0 + seed), (2000, 20.5 + seed)),
        }
        fields.update(overrides)
        return RunRecord(**fields)

    return factory
