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
}
OPTUNA_TABLES = {"studies", "trials", "trial_values", "trial_params", "version_info", "alembic_version"}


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
    assert {name for name, ok in nullable.items() if ok} == {"study_name", "trial_number", "final_return"}
    assert insp.get_pk_constraint("evaluations")["constrained_columns"] == ["run_id", "step"]
    (fk,) = insp.get_foreign_keys("evaluations")
    assert (fk["referred_table"], fk["referred_columns"], fk["options"].get("ondelete")) == ("runs", ["id"], "CASCADE")
    indexes = {tuple(ix["column_names"]) for ix in insp.get_indexes("runs")}
    assert {("task", "phase"), ("phase",), ("study_name", "trial_number")} <= indexes


def test_schema_version_recorded_once(db_path: Path) -> None:
    ResultsDB.open(str(db_path)).close()
    ResultsDB.open(str(db_path)).close()  # reopening neither fails nor duplicates the row
    with sqlite3.connect(db_path) as conn:
        rows = conn.execute("SELECT key, value FROM schema_meta").fetchall()
    assert rows == [("schema_version", SCHEMA_VERSION)]


@pytest.mark.parametrize(
    ("column", "value"), [("phase", "bogus"), ("status", "exploded")]
)
def test_check_constraints_reject_other_writers(results_db: ResultsDB, db_path: Path, column: str, value: str) -> None:
    row = {
        "task": "hopper", "suite": "brax", "method": "baseline", "phase": "sweep", "seed": 1,
        "hyperparameters": "{}", "total_timesteps": 1, "status": "ok", "wall_seconds": 0.0,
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
        conn.execute("UPDATE schema_meta SET value = '2' WHERE key = 'schema_version'")
    before = db_path.read_bytes()
    with pytest.raises(StorageError, match=r"schema_version 2, newer than this code supports \(1\)") as info:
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
