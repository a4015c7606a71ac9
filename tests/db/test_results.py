"""add_runs / runs_frame / evaluations_frame / count / delete / seeds."""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
import sqlite3
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from db import ResultsDB, StorageError
from tests.db.conftest import RecordFactory


def test_round_trip_of_runs_and_evaluations(
    results_db: ResultsDB, make_record: RecordFactory
) -> None:
    records = [
        make_record(seed=1),
        make_record(
            seed=2,
            study_name=None,
            trial_number=None,
            phase="adhoc",
            method="outer-lr",
            hyperparameters={"outer_lr": 1.6, "sizes": [256, 256], "nested": {"a": None}},
        ),
    ]
    ids = results_db.add_runs(records)
    assert len(ids) == 2 and ids[0] < ids[1]

    frame = results_db.runs_frame()
    assert list(frame.columns) == [
        "id",
        "study_name",
        "trial_number",
        "task",
        "suite",
        "method",
        "phase",
        "seed",
        "hyperparameters",
        "total_timesteps",
        "final_return",
        "status",
        "wall_seconds",
        "created_at",
        "diverged_step",
    ]
    assert frame["id"].tolist() == ids
    for rec, (_, row) in zip(records, frame.iterrows(), strict=True):
        for name in (
            "task",
            "suite",
            "method",
            "phase",
            "seed",
            "total_timesteps",
            "final_return",
            "status",
            "wall_seconds",
        ):
            assert row[name] == getattr(rec, name), name
        assert isinstance(row["hyperparameters"], dict)
        assert row["hyperparameters"] == rec.hyperparameters
        assert row["created_at"] == pd.Timestamp(rec.created_at)
    assert frame.loc[0, "study_name"] == "hopper/baseline" and frame.loc[0, "trial_number"] == 0
    assert frame.loc[1, "study_name"] is None and pd.isna(frame.loc[1, "trial_number"])
    assert str(frame["created_at"].dt.tz) == "UTC"

    evals = results_db.evaluations_frame()
    assert list(evals.columns) == ["run_id", "step", "mean_return"]
    assert list(evals.itertuples(index=False, name=None)) == [
        (ids[0], 1000, 11.0),
        (ids[0], 2000, 21.5),
        (ids[1], 1000, 12.0),
        (ids[1], 2000, 22.5),
    ]
    only_second = results_db.evaluations_frame(run_ids=[ids[1]])
    assert only_second["run_id"].tolist() == [ids[1], ids[1]]


def test_filters_and_counts(results_db: ResultsDB, make_record: RecordFactory) -> None:
    results_db.add_runs([make_record(seed=s, trial_number=t) for t in (0, 1) for s in (10, 11)])
    results_db.add_runs([make_record(seed=5000, phase="final", trial_number=None, study_name=None)])
    results_db.add_runs([make_record(task="ant", seed=3, study_name="ant/baseline")])
    assert results_db.count_runs() == 6
    assert results_db.count_runs(study_name="hopper/baseline") == 4
    assert results_db.count_runs(study_name="hopper/baseline", trial_number=1) == 2
    assert results_db.count_runs(phase="final") == 1
    assert len(results_db.runs_frame(task="hopper")) == 5
    assert len(results_db.runs_frame(task="hopper", phase="sweep")) == 4
    assert results_db.runs_frame(study_name="ant/baseline")["seed"].tolist() == [3]
    assert results_db.seeds("hopper") == {10, 11, 5000}
    assert results_db.seeds("hopper", phase="final") == {5000}
    assert results_db.seeds("walker") == set()


def test_empty_frames_keep_their_columns(results_db: ResultsDB) -> None:
    assert (
        len(results_db.runs_frame()) == 0 and "hyperparameters" in results_db.runs_frame().columns
    )
    assert list(results_db.evaluations_frame(run_ids=[]).columns) == [
        "run_id",
        "step",
        "mean_return",
    ]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_returns_are_stored_as_null(
    results_db: ResultsDB, db_path: Path, make_record: RecordFactory, bad: float
) -> None:
    (run_id,) = results_db.add_runs(
        [make_record(final_return=bad, status="diverged", evaluations=((1000, 5.0), (2000, bad)))]
    )
    with sqlite3.connect(db_path) as conn:
        assert conn.execute("SELECT final_return FROM runs WHERE id = ?", (run_id,)).fetchall() == [
            (None,)
        ]
        stored = conn.execute("SELECT step, mean_return FROM evaluations ORDER BY step").fetchall()
    assert stored == [(1000, 5.0), (2000, None)]
    assert math.isnan(results_db.runs_frame()["final_return"].iloc[0])


@pytest.mark.parametrize(("field", "value"), [("phase", "bogus"), ("status", "exploded")])
def test_a_batch_violating_a_check_constraint_writes_nothing(
    results_db: ResultsDB, make_record: RecordFactory, field: str, value: str
) -> None:
    results_db.add_runs([make_record(seed=1)])
    bad = make_record(seed=3)
    object.__setattr__(bad, field, value)  # bypass RunRecord validation: the database must refuse
    with pytest.raises(StorageError, match="nothing written") as info:
        results_db.add_runs([make_record(seed=2), bad, make_record(seed=4)])
    assert "\n" not in str(info.value)
    assert results_db.count_runs() == 1
    assert results_db.evaluations_frame()["run_id"].nunique() == 1


def test_a_batch_failing_on_its_evaluations_writes_nothing(
    results_db: ResultsDB, make_record: RecordFactory
) -> None:
    bad = make_record(seed=3)
    object.__setattr__(bad, "evaluations", ((1000, 1.0), (1000, 2.0)))  # duplicate primary key
    with pytest.raises(StorageError):
        results_db.add_runs([make_record(seed=2), bad])
    assert results_db.count_runs() == 0 and len(results_db.evaluations_frame()) == 0


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"phase": "bogus"}, r"phase='bogus' is not allowed; allowed: sweep, final, adhoc"),
        ({"status": "nan"}, r"status='nan' is not allowed; allowed: ok, diverged, failed"),
        (
            {"method": "adam"},
            r"method='adam' is not allowed; allowed: baseline, outer-lr, outer-nesterov, biased-init",
        ),
        ({"seed": 1.5}, r"seed=1.5 is not an integer"),
        ({"hyperparameters": {"f": object()}}, r"not JSON-serialisable"),
        ({"created_at": dt.datetime(2025, 1, 1)}, r"timezone-aware"),
        ({"evaluations": ((1, 0.0), (1, 1.0))}, r"duplicate steps"),
    ],
)
def test_records_are_validated_on_construction(
    make_record: RecordFactory, overrides: dict, message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        make_record(**overrides)


def test_numpy_values_are_normalised(results_db: ResultsDB, make_record: RecordFactory) -> None:
    rec = make_record(
        seed=np.int64(9),
        final_return=np.float32(1.5),
        hyperparameters={
            "lr": np.float64(0.25),
            "n": np.int32(4),
            "masks": np.bool_(True),
            "v": np.arange(2),
        },
        evaluations=[(np.int64(10), np.float32(2.0))],
        created_at=dt.datetime(2025, 6, 1, 12, tzinfo=dt.timezone(dt.timedelta(hours=2))),
    )
    assert type(rec.seed) is int and rec.hyperparameters == {
        "lr": 0.25,
        "n": 4,
        "masks": True,
        "v": [0, 1],
    }
    assert rec.created_at == dt.datetime(2025, 6, 1, 10, tzinfo=dt.UTC)
    results_db.add_runs([rec])
    row = results_db.runs_frame().iloc[0]
    assert row["hyperparameters"] == rec.hyperparameters and row["seed"] == 9
    assert row["created_at"] == pd.Timestamp("2025-06-01 10:00", tz="UTC")


def test_missing_created_at_is_filled_with_now(
    results_db: ResultsDB, make_record: RecordFactory
) -> None:
    before = dt.datetime.now(dt.UTC)
    results_db.add_runs([make_record(created_at=None)])
    stored = results_db.runs_frame()["created_at"].iloc[0]
    assert before <= stored.to_pydatetime() <= dt.datetime.now(dt.UTC)


def test_delete_runs_removes_only_those_trials_and_their_evaluations(
    results_db: ResultsDB, make_record: RecordFactory
) -> None:
    results_db.add_runs([make_record(trial_number=t, seed=s) for t in (0, 1, 2) for s in (1, 2)])
    results_db.add_runs([make_record(study_name="ant/baseline", task="ant", trial_number=1)])
    assert results_db.delete_runs("hopper/baseline", [1, 2, 99]) == 4
    frame = results_db.runs_frame()
    assert sorted(zip(frame["study_name"], frame["trial_number"])) == [
        ("ant/baseline", 1),
        ("hopper/baseline", 0),
        ("hopper/baseline", 0),
    ]
    assert set(results_db.evaluations_frame()["run_id"]) == set(frame["id"])
    assert results_db.delete_runs("hopper/baseline", []) == 0


def test_records_are_frozen(make_record: RecordFactory) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        make_record().seed = 3  # type: ignore[misc]


def test_add_runs_rejects_non_records(results_db: ResultsDB) -> None:
    with pytest.raises(TypeError, match=r"records\[0\] is a dict"):
        results_db.add_runs([{"task": "hopper"}])  # type: ignore[list-item]
    assert results_db.add_runs([]) == []


def test_in_memory_database(make_record: RecordFactory) -> None:
    with ResultsDB.open("sqlite://") as rdb:
        rdb.add_runs([make_record()])
        assert rdb.count_runs() == 1
        assert isinstance(rdb.runs_frame().loc[0, "hyperparameters"], dict)
