"""Export the results of some tasks into one SQLite file, and merge such a file into a database.

The exported file is meant to also hold the Optuna studies (copied by the caller with
``optuna.copy_study``, before or after :func:`export_results`): the results tables coexist with
Optuna's. Importing merges runs idempotently: a run whose natural key
(:func:`natural_key`) is already in the destination is skipped, so importing the same file twice
adds nothing. Run ids are reassigned by the destination; evaluations follow their run.
"""

from __future__ import annotations

import datetime as dt
import os
from collections import Counter, defaultdict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import ColumnElement, select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from db.models import EVALUATION_COLUMNS, RUN_COLUMNS, Evaluation, Run
from db.results import ResultsDB, chunks, canonical_json, insert_runs
from db.storage import (
    StorageError,
    create_results_engine,
    describe_error,
    display_url,
    has_runs_table,
    parse_url,
    prepare_schema,
    resolve_url,
    run_columns,
    sqlite_path,
)

NATURAL_KEY_COLUMNS: tuple[str, ...] = (
    "study_name",
    "trial_number",
    "task",
    "method",
    "phase",
    "seed",
    "created_at",
    "hyperparameters",
)
"""The columns that identify a run across databases (ids differ between databases)."""


@dataclass(frozen=True)
class ImportSummary:
    """What :func:`import_results` did.

    ``added``: runs inserted; ``skipped``: runs already present (same natural key);
    ``missing_results_tables``: the file has no ``runs`` table (e.g. a plain Optuna storage), so
    nothing was imported.
    """

    added: int
    skipped: int
    missing_results_tables: bool = False


def natural_key(row: Mapping[str, Any]) -> tuple[Any, ...]:
    """A run's identity across databases: its key columns, ``created_at`` as a UTC ISO string
    and the hyperparameters as key-sorted JSON."""
    created = row["created_at"]
    if isinstance(created, dt.datetime):
        if created.tzinfo is None:
            created = created.replace(tzinfo=dt.timezone.utc)
        created = created.astimezone(dt.timezone.utc).isoformat()
    return (
        row["study_name"],
        row["trial_number"],
        row["task"],
        row["method"],
        row["phase"],
        row["seed"],
        created,
        canonical_json(row["hyperparameters"]),
    )


def _sqlite_file(path_or_url: str, what: str) -> tuple[str, Path]:
    url = resolve_url(path_or_url)
    path = sqlite_path(parse_url(url))
    if path is None:
        raise StorageError(f"{what} must be an SQLite file path, not {display_url(url)}")
    return url, path


def _is_file_of(db: ResultsDB, path: Path) -> bool:
    url = db._engine.url
    if not url.drivername.startswith("sqlite") or not url.database or url.database == ":memory:":
        return False
    own = Path(url.database).absolute()
    if own == path:
        return True
    try:
        return own.exists() and path.exists() and os.path.samefile(own, path)
    except OSError:
        return False


def _iter_runs(
    read: Session, where: Sequence[ColumnElement[bool]], columns: Sequence[str] = RUN_COLUMNS
) -> Iterator[tuple[list[dict[str, Any]], dict[int, list[tuple[int, float | None]]]]]:
    """Runs (as dicts of ``columns``, those the source has) and their evaluations, in chunks, ordered by id."""
    ids = list(read.execute(select(Run.id).where(*where).order_by(Run.id)).scalars())
    run_cols = [Run.__table__.c[name] for name in columns]
    eval_cols = [Evaluation.__table__.c[name] for name in EVALUATION_COLUMNS]
    for chunk in chunks(ids):
        rows = [dict(r._mapping) for r in read.execute(select(*run_cols).where(Run.id.in_(chunk)).order_by(Run.id))]
        evals: dict[int, list[tuple[int, float | None]]] = defaultdict(list)
        stmt = select(*eval_cols).where(Evaluation.run_id.in_(chunk)).order_by(Evaluation.run_id, Evaluation.step)
        for run_id, step, mean in read.execute(stmt):
            evals[run_id].append((step, mean))
        yield rows, evals


def export_results(src: ResultsDB, dst_path: str, tasks: Sequence[str] | None = None) -> int:
    """Copy the runs (and evaluations) of ``tasks`` (None: all) into the SQLite file ``dst_path``.

    ``dst_path`` may be new or a file holding only other data (e.g. Optuna studies just copied
    there); a file that already holds runs is refused. Run ids are kept. One transaction; a
    destination file created by a failed export is removed. Returns the number of runs copied.
    """
    if isinstance(tasks, str):
        raise TypeError(f"tasks must be a sequence of task names, not the string {tasks!r}")
    dst_url, path = _sqlite_file(dst_path, "the export destination")
    if _is_file_of(src, path):
        raise StorageError(f"{path} is the source database itself; export into a new file")
    existed = path.exists()
    try:
        with ResultsDB.open(dst_url, create=True) as dst:
            present = dst.count_runs()
            if present:
                raise StorageError(
                    f"{path} already holds {present} runs; export into a new file, or merge with import_results"
                )
            where = [] if tasks is None else [Run.task.in_(list(tasks))]
            copied = 0
            try:
                with src._sessions() as read, dst._write_sessions.begin() as write:
                    for rows, evals in _iter_runs(read, where, src._run_columns):
                        insert_runs(write, rows, [evals[r["id"]] for r in rows])
                        copied += len(rows)
            except SQLAlchemyError as exc:
                raise StorageError(
                    f"could not export runs from {src.label} to {path} (nothing written): {describe_error(exc)}"
                ) from None
            return copied
    except BaseException:
        if not existed and path.exists():
            path.unlink()
        raise


def import_results(src_path: str, dst: ResultsDB) -> ImportSummary:
    """Merge the runs of the SQLite file ``src_path`` (an export) into ``dst``, in one transaction.

    Runs whose natural key is already in ``dst`` are skipped (counted as a multiset, so
    duplicates within a file survive a merge but not a second import). The source is opened
    read-only and never modified. A source without a ``runs`` table (a plain Optuna storage)
    gives ``missing_results_tables=True`` and adds nothing; a file that is not an SQLite
    database raises StorageError.
    """
    src_url, path = _sqlite_file(src_path, "the import source")
    if _is_file_of(dst, path):
        raise StorageError(f"{path} is the destination database itself; import another file")
    engine = create_results_engine(src_url, create=False, readonly=True)
    try:
        if not has_runs_table(engine):
            return ImportSummary(added=0, skipped=0, missing_results_tables=True)
        prepare_schema(engine, create=False)
        with engine.connect() as conn:
            src_columns = run_columns(conn)
        key_cols = [Run.__table__.c[name] for name in NATURAL_KEY_COLUMNS]
        added = skipped = 0
        try:
            with Session(engine) as read, dst._write_sessions.begin() as write:
                tasks = list(read.execute(select(Run.task).distinct()).scalars())
                existing: Counter[tuple[Any, ...]] = Counter()
                for chunk in chunks(tasks):
                    for r in write.execute(select(*key_cols).where(Run.task.in_(chunk))):
                        existing[natural_key(r._mapping)] += 1
                for rows, evals in _iter_runs(read, [], src_columns):
                    new = []
                    for row in rows:
                        key = natural_key(row)
                        if existing[key] > 0:
                            existing[key] -= 1
                            skipped += 1
                        else:
                            new.append(row)
                    insert_runs(
                        write,
                        [{k: v for k, v in row.items() if k != "id"} for row in new],
                        [evals[row["id"]] for row in new],
                    )
                    added += len(new)
        except SQLAlchemyError as exc:
            raise StorageError(
                f"could not import {path} into {dst.label} (nothing written): {describe_error(exc)}"
            ) from None
        return ImportSummary(added=added, skipped=skipped, missing_results_tables=False)
    finally:
        engine.dispose()
