"""The public results schema: tables, columns, constraints, indexes and the schema version."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
import sqlalchemy as sa

from db import SCHEMA_VERSION, ResultsDB, StorageError

RUNS_COLUMNS = {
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
}
OPTUNA_TABLES = {
    "studies",
    "trials",
    "trial_values",
    "trial_params",
    "version_info",
    "alembic_version",
}


def _engine(path: Path) -> sa.Engine:
    return sa.create_engine(f"sqlite:///{path}")


def test_tables_have_exactly_the_public_columns(results_db: ResultsDB, db_path: Path) -> None:
    insp = sa.inspect(_engine(db_path))
    tables = set(insp.get_table_names())
    assert {"runs", "evaluations", "schema_meta"} <= tables
    assert not tables & OPTUNA_TABLES
    assert {c["name"] for c in insp.get_columns("runs")} == RUNS_COLUMNS
    assert [c["name"] for c in insp.get_columns("evaluations")] == ["run_id", "step", "mean_return"]
    nullable = {c["name"]: c["nullable"] for c in insp.get_columns("runs")}
    assert {name for name, ok in nullable.items() if ok} == {
        "study_name",
        "trial_number",
        "final_return",
        "diverged_step",
    }
    assert insp.get_pk_constraint("evaluations")["constrained_columns"] == ["run_id", "step"]
    (fk,) = insp.get_foreign_keys("evaluations")
    assert (fk["referred_table"], fk["referred_columns"], fk["options"].get("ondelete")) == (
        "runs",
        ["id"],
        "CASCADE",
    )
    indexes = {tuple(ix["column_names"]) for ix in insp.get_indexes("runs")}
    assert {("task", "phase"), ("phase",), ("study_name", "trial_number")} <= indexes
    unique = {tuple(ix["column_names"]) for ix in insp.get_indexes("runs") if ix["unique"]}
    assert unique == {("study_name", "trial_number", "seed"), ("study_name", "seed")}
    assert {"workers", "leases"} <= tables


def test_unique_keys_one_row_per_trial_seed_and_per_final_seed(
    results_db: ResultsDB, make_record
) -> None:
    results_db.add_runs(
        [make_record(seed=1), make_record(seed=2), make_record(seed=1, trial_number=1)]
    )
    with pytest.raises(StorageError, match="UNIQUE"):
        results_db.add_runs([make_record(seed=1)])
    final = dict(phase="final", trial_number=None)
    results_db.add_runs(
        [
            make_record(seed=5, **final),
            make_record(seed=5, study_name="hopper/outer-lr", method="outer-lr", **final),
        ]
    )
    with pytest.raises(StorageError, match="UNIQUE"):
        results_db.add_runs([make_record(seed=5, **final)])
    adhoc = dict(phase="adhoc", trial_number=None, study_name=None)  # ad-hoc runs have no key
    results_db.add_runs([make_record(seed=9, **adhoc), make_record(seed=9, **adhoc)])
    assert results_db.count_runs() == 7


def _version_1(path: Path, rows: list[tuple]) -> None:
    """A results database as version 1 of this code wrote it (no diverged_step, no unique keys)."""
    with sqlite3.connect(path) as conn:
        conn.executescript("""
            CREATE TABLE runs (id INTEGER PRIMARY KEY, study_name VARCHAR, trial_number INTEGER, task VARCHAR NOT NULL,
              suite VARCHAR NOT NULL, method VARCHAR NOT NULL, phase VARCHAR NOT NULL, seed BIGINT NOT NULL,
              hyperparameters JSON NOT NULL, total_timesteps BIGINT NOT NULL, final_return FLOAT, status VARCHAR NOT NULL,
              wall_seconds FLOAT NOT NULL, created_at DATETIME NOT NULL);
            CREATE TABLE evaluations (run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE, step BIGINT NOT NULL,
              mean_return FLOAT, PRIMARY KEY (run_id, step));
            CREATE TABLE schema_meta (key VARCHAR(64) PRIMARY KEY, value VARCHAR NOT NULL);
            INSERT INTO schema_meta VALUES ('schema_version', '1');
        """)
        conn.executemany(
            "INSERT INTO runs (study_name, trial_number, task, suite, method, phase, seed, hyperparameters, "
            "total_timesteps, final_return, status, wall_seconds, created_at) "
            "VALUES (?, ?, 'hopper', 'brax', 'baseline', ?, ?, '{}', 10, 1.5, 'ok', 1.0, '2025-01-01 00:00:00.000000')",
            rows,
        )


def test_version_1_is_read_as_is_and_upgraded_for_writing(db_path: Path, make_record) -> None:
    _version_1(db_path, [("hopper/baseline", 0, "sweep", 1), ("hopper/baseline", 0, "sweep", 2)])
    before = db_path.read_bytes()
    with ResultsDB.open(str(db_path), create=False) as old:
        frame = old.runs_frame()
    assert len(frame) == 2 and frame.diverged_step.isna().all()
    assert db_path.read_bytes() == before  # reading writes nothing
    with ResultsDB.open(str(db_path)) as upgraded:
        upgraded.add_runs([make_record(seed=3, diverged_step=640, status="diverged")])
        frame = upgraded.runs_frame()
        assert frame.diverged_step.tolist()[-1] == 640
        with pytest.raises(StorageError, match="UNIQUE"):
            upgraded.add_runs([make_record(seed=1)])
    with sqlite3.connect(db_path) as conn:
        assert conn.execute("SELECT value FROM schema_meta").fetchall() == [(SCHEMA_VERSION,)]


def test_version_1_with_duplicate_seeds_is_refused_unchanged(db_path: Path) -> None:
    _version_1(db_path, [("hopper/baseline", 0, "sweep", 1), ("hopper/baseline", 0, "sweep", 1)])
    before = db_path.read_bytes()
    with pytest.raises(StorageError, match="cannot be upgraded.*stored twice"):
        ResultsDB.open(str(db_path))
    assert db_path.read_bytes() == before


def test_schema_version_recorded_once(db_path: Path) -> None:
    ResultsDB.open(str(db_path)).close()
    ResultsDB.open(str(db_path)).close()  # reopening neither fails nor duplicates the row
    with sqlite3.connect(db_path) as conn:
        rows = conn.execute("SELECT key, value FROM schema_meta").fetchall()
    assert rows == [("schema_version", SCHEMA_VERSION)]


@pytest.mark.parametrize(("column", "value"), [("phase", "bogus"), ("status", "exploded")])
def test_check_constraints_reject_other_writers(
    results_db: ResultsDB, db_path: Path, column: str, value: str
) -> None:
    row = {
        "task": "hopper",
        "suite": "brax",
        "method": "baseline",
        "phase": "sweep",
        "seed": 1,
        "hyperparameters": "{}",
        "total_timesteps": 1,
        "status": "ok",
        "wall_seconds": 0.0,
        "created_at": "2025-01-01 00:00:00.000000",
    }
    row[column] = value
    sql = sa.text(f"INSERT INTO runs ({', '.join(row)}) VALUES ({', '.join(':' + k for k in row)})")
    with pytest.raises(sa.exc.IntegrityError, match="CHECK"):
        with _engine(db_path).begin() as conn:
            conn.execute(sql, row)
    assert results_db.count_runs() == 0


def test_newer_schema_version_refused_without_touching_the_file(db_path: Path) -> None:
    ResultsDB.open(str(db_path)).close()
    with sqlite3.connect(db_path) as conn:
        conn.execute("UPDATE schema_meta SET value = '3' WHERE key = 'schema_version'")
    before = db_path.read_bytes()
    with pytest.raises(
        StorageError, match=r"schema_version 3, newer than this code supports \(2\)"
    ) as info:
        ResultsDB.open(str(db_path))
    assert "\n" not in str(info.value)
    assert db_path.read_bytes() == before


def test_foreign_runs_table_is_refused(db_path: Path) -> None:
    with sqlite3.connect(db_path) as conn:  # e.g. another tool's 'runs' table
        conn.execute("CREATE TABLE runs (run_uuid TEXT PRIMARY KEY, name TEXT)")
    before = db_path.read_bytes()
    with pytest.raises(StorageError, match="not a results table"):
        ResultsDB.open(str(db_path))
    assert db_path.read_bytes() == before
