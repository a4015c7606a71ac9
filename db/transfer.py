"""Export the results of some tasks into one SQLite file, and merge such a file into a database.

A shared file is untrusted input. :func:`snapshot` copies it (through SQLite's backup API, from a
read-only connection, so the file itself is never written and a file being written meanwhile is
copied consistently); :func:`validate_source` then checks every run and evaluation of the copy
with the same rules as :class:`~db.results.RunRecord` (known tasks and their suites, phases,
statuses, JSON that parses, numbers that are numbers) before anything is written anywhere.


The exported file is meant to also hold the Optuna studies (copied by the caller with
``optuna.copy_study``, before or after :func:`export_results`): the results tables coexist with
Optuna's. Importing merges runs idempotently: a run whose natural key
(:func:`natural_key`) is already in the destination is skipped, so importing the same file twice
adds nothing. Run ids are reassigned by the destination; evaluations follow their run.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import shutil
import sqlite3
from collections import Counter, defaultdict
from collections.abc import Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard
from urllib.parse import quote

from sqlalchemy import ColumnElement, RowMapping, select, text
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from db.models import EVALUATION_COLUMNS, RUN_COLUMNS, Evaluation, Run
from db.optuna_rows import StudyCopy, copy_studies
from db.results import ResultsDB, RunRecord, canonical_json, chunks, insert_runs
from db.storage import (
    SQLITE_TIMEOUT_S,
    StorageError,
    check_sqlite_file,
    create_results_engine,
    describe_error,
    display_url,
    has_runs_table,
    one_line,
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

RowValues = Mapping[str, Any] | RowMapping
"""A run's row by column name: a dict, or SQLAlchemy's RowMapping (keyed by its columns too)."""


@dataclass(frozen=True)
class ImportSummary:
    """What :func:`import_results` did.

    ``added``: runs inserted; ``skipped``: runs already present (same natural key); ``left_out``:
    runs of the trials the caller left out;
    ``missing_results_tables``: the file has no ``runs`` table (e.g. a plain Optuna storage), so
    nothing was imported.
    """

    added: int
    skipped: int
    missing_results_tables: bool = False
    left_out: int = 0
    """Runs of ``skip_trials`` (not written)."""


def snapshot(path: str | Path, into: str | Path) -> Path:
    """Copy the SQLite file ``path`` into the new file ``into`` without writing to ``path``.

    Raises StorageError (one line) for a missing file, a file that is not an SQLite database, or
    one SQLite cannot read.
    """
    src = Path(path).absolute()
    check_sqlite_file(src, create=False, readonly=True)
    try:
        source = sqlite3.connect(
            f"file:{quote(str(src))}?mode=ro", uri=True, timeout=SQLITE_TIMEOUT_S
        )
        try:
            target = sqlite3.connect(str(into))
            try:
                source.backup(target)
            finally:
                target.close()
        finally:
            source.close()
    except sqlite3.Error as exc:
        Path(into).unlink(missing_ok=True)
        raise StorageError(
            f"{src} cannot be read as an SQLite database ({exc}); give a file made by `sweeper export`"
        ) from None
    return Path(into)


def copy_untouched(path: str | Path, into: str | Path) -> Path:
    """Copy the SQLite file ``path`` (with its ``-wal`` and ``-journal`` files, where present) into
    the new file ``into`` byte for byte, without opening ``path`` as a database: nothing is
    created or written next to it (opening a WAL-mode file, even read-only, makes ``-shm`` and
    ``-wal`` files). For a finished file, such as an import source; a file that a process is
    writing meanwhile may copy torn, which then reads as broken (``snapshot`` is for live storages).
    Raises StorageError (one line) for a missing file or one that is not an SQLite database."""
    src = Path(path).absolute()
    check_sqlite_file(src, create=False, readonly=True)
    dst = Path(into)
    try:
        shutil.copyfile(src, dst)
        for suffix in ("-wal", "-journal"):
            side = src.with_name(src.name + suffix)
            if side.exists():
                shutil.copyfile(side, dst.with_name(dst.name + suffix))
        conn = sqlite3.connect(str(dst))
        try:
            conn.execute("PRAGMA trusted_schema = OFF")
            conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
        finally:
            conn.close()
    except OSError as exc:
        raise StorageError(f"cannot read {src}: {exc.strerror or exc}") from None
    except sqlite3.Error as exc:
        raise StorageError(
            f"{src} cannot be read as an SQLite database ({exc}); give a file made by `sweeper export`"
        ) from None
    return dst


def tables_of(path: str | Path) -> set[str]:
    """The table names of an SQLite file (opened read-only, untrusted schema off)."""
    try:
        conn = sqlite3.connect(f"file:{quote(str(Path(path).absolute()))}?mode=ro", uri=True)
        try:
            conn.execute("PRAGMA trusted_schema = OFF")
            return {
                r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
            }
        finally:
            conn.close()
    except sqlite3.Error as exc:
        raise StorageError(f"{path} cannot be read as an SQLite database ({exc})") from None


@dataclass(frozen=True)
class SourceRun:
    """One checked run of an import source: its id in the file and its validated record."""

    id: int
    record: RunRecord


def _strict_json(text_value: str) -> Any:
    """json.loads that refuses NaN and infinities (PostgreSQL's JSON has neither)."""

    def bad(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text_value, parse_constant=bad)


MAX_TIMESTEPS = 10**12
"""The most env steps a run may record (``total_timesteps``, ``diverged_step``): the paper's
budgets are 1e7 per agent, and 1e12 steps would take a device decades."""
MAX_WALL_SECONDS = 1e8
"""The most wall-clock seconds a run may record (about three years)."""


def _is_int(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_bounds(where: str, row: RowValues) -> None:
    """Steps and seconds a run could have taken: ``total_timesteps`` and ``diverged_step`` up to
    ``MAX_TIMESTEPS`` (a run diverges within its steps), ``wall_seconds`` 0 to ``MAX_WALL_SECONDS``."""
    for name in ("total_timesteps", "diverged_step"):
        value = row.get(name)
        if _is_int(value) and value > MAX_TIMESTEPS:
            raise StorageError(
                f"{where}: {name} {value} is too large; allowed: 0 to {MAX_TIMESTEPS:,} env steps"
            )
    steps, diverged = row.get("total_timesteps"), row.get("diverged_step")
    if _is_int(steps) and _is_int(diverged) and diverged > steps:
        raise StorageError(
            f"{where}: diverged_step {diverged} is after its total_timesteps {steps}; "
            "allowed: a diverged_step of at most total_timesteps"
        )
    seconds = row.get("wall_seconds")
    if (
        isinstance(seconds, (int, float))
        and not isinstance(seconds, bool)
        and not 0 <= seconds <= MAX_WALL_SECONDS
    ):
        raise StorageError(
            f"{where}: wall_seconds {seconds} is out of range; allowed: 0 to {MAX_WALL_SECONDS:,.0f} seconds"
        )


def _check_values(
    where: str, row: RowValues, hp_text: str, evals: Sequence[tuple[Any, Any]]
) -> None:
    """What RunRecord admits but no export writes: negative ids, steps and seconds out of bounds
    (``_check_bounds``), infinite returns, NUL characters."""
    for name in ("trial_number", "seed", "total_timesteps", "diverged_step"):
        value = row.get(name)
        if _is_int(value) and value < 0:
            raise StorageError(f"{where}: {name} {value} is negative; allowed: 0 or more")
    _check_bounds(where, row)
    final = row.get("final_return")
    if isinstance(final, float) and not math.isfinite(final):
        raise StorageError(
            f"{where}: final_return {final} is not finite; allowed: a finite number or NULL"
        )
    for step, mean in evals:
        if isinstance(step, int) and step < 0:
            raise StorageError(
                f"{where}: an evaluation at step {step}; allowed: steps of 0 or more"
            )
        if isinstance(mean, float) and math.isinf(mean):
            raise StorageError(
                f"{where}: an evaluation return {mean}; allowed: a finite number or NULL"
            )
    texts = [hp_text] + [v for v in row.values() if isinstance(v, str)]
    if any("\x00" in t or "\\u0000" in t for t in texts):
        raise StorageError(
            f"{where}: a NUL character in its text; allowed: text without NUL (PostgreSQL refuses it)"
        )


def validate_source(path: str | Path, task_suites: Mapping[str, str]) -> list[SourceRun]:
    """Check every run and evaluation of the (snapshot) file ``path``; returns the runs.

    Each run must make a valid RunRecord, name a task of ``task_suites`` with that task's suite,
    and have hyperparameters that are a JSON object (without NaN or infinities); numbers must be
    finite, ids and seeds not negative, steps and seconds within bounds (``_check_bounds``), text
    free of NUL characters; a seed may appear once per
    trial (once per study among finals); each evaluation must belong to a run. Raises
    StorageError naming the first bad row. Also refuses a newer results schema or missing columns.
    """
    engine = create_results_engine(resolve_url(str(path)), create=False, readonly=True)
    try:
        prepare_schema(engine, create=False)
        with engine.connect() as conn:
            columns = [c for c in run_columns(conn) if c != "hyperparameters"]
            raw = (
                conn.execute(
                    text(
                        f"SELECT {', '.join(columns)}, CAST(hyperparameters AS TEXT) AS hp FROM runs"
                    )
                )
                .mappings()
                .all()
            )
            evals = conn.execute(text("SELECT run_id, step, mean_return FROM evaluations")).all()
    except SQLAlchemyError as exc:
        raise StorageError(
            f"{path}: its results tables cannot be read ({describe_error(exc)})"
        ) from None
    finally:
        engine.dispose()
    by_run: dict[Any, list[tuple[Any, Any]]] = defaultdict(list)
    for run_id, step, mean in evals:
        by_run[run_id].append((step, mean))
    ids = set()
    out: list[SourceRun] = []
    seen: dict[tuple[Any, ...], Any] = {}
    for row in raw:
        rid = row["id"]
        where = f"{path}: run {rid!r}"
        try:
            hp = _strict_json(row["hp"]) if isinstance(row["hp"], str) else None
        except ValueError:
            hp = None
        if not isinstance(hp, dict):
            raise StorageError(
                f"{where}: hyperparameters are not a JSON object; allowed: a file made by `sweeper export`"
            )
        task, suite = row["task"], row["suite"]
        if task not in task_suites:
            raise StorageError(
                f"{where}: unknown task {str(task)[:40]!r}; allowed: {', '.join(task_suites)}"
            )
        if suite != task_suites[task]:
            raise StorageError(
                f"{where}: suite {str(suite)[:40]!r} is not task {task}'s; allowed: {task_suites[task]!r}"
            )
        created = row["created_at"]
        if not isinstance(created, (str, dt.datetime)):
            raise StorageError(f"{where}: created_at {created!r} is not a timestamp")
        _check_values(where, row, row["hp"], by_run.get(rid, ()))
        try:
            stamp = (
                created
                if isinstance(created, dt.datetime)
                else dt.datetime.fromisoformat(str(created))
            )
            record = RunRecord(
                study_name=row["study_name"],
                trial_number=row["trial_number"],
                task=task,
                suite=suite,
                method=row["method"],
                phase=row["phase"],
                seed=row["seed"],
                hyperparameters=hp,
                total_timesteps=row["total_timesteps"],
                final_return=row["final_return"],
                status=row["status"],
                wall_seconds=row["wall_seconds"],
                created_at=stamp.replace(tzinfo=stamp.tzinfo or dt.UTC),
                evaluations=tuple(by_run.get(rid, ())),
                diverged_step=row.get("diverged_step"),
            )
        except (ValueError, TypeError) as exc:
            raise StorageError(f"{where}: {one_line(exc, 200)}") from None
        if not isinstance(rid, int):
            raise StorageError(f"{where}: its id is not an integer")
        if record.study_name is not None:
            slot = (
                (record.study_name, "final", record.seed)
                if record.phase == "final"
                else (record.study_name, record.trial_number, record.seed)
            )
            if slot in seen:
                raise StorageError(
                    f"{where}: seed {record.seed} of {_slot_label(slot)} is also run {seen[slot]!r}; "
                    "allowed: one run per seed"
                )
            seen[slot] = rid
        ids.add(rid)
        out.append(SourceRun(rid, record))
    orphans = set(by_run) - ids
    if orphans:
        raise StorageError(
            f"{path}: {len(orphans)} evaluations belong to no run (e.g. run {sorted(orphans, key=str)[0]!r})"
        )
    return out


def _slot_label(slot: tuple[Any, ...]) -> str:
    study, trial, _ = slot
    return (
        f"the finals of study {study!r}"
        if trial == "final"
        else f"trial {trial} of study {study!r}"
    )


def natural_key(row: RowValues) -> tuple[Any, ...]:
    """A run's identity across databases: its key columns, ``created_at`` as a UTC ISO string
    and the hyperparameters as key-sorted JSON."""
    created = row["created_at"]
    if isinstance(created, dt.datetime):
        if created.tzinfo is None:
            created = created.replace(tzinfo=dt.UTC)
        created = created.astimezone(dt.UTC).isoformat()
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
        rows = [
            dict(r._mapping)
            for r in read.execute(select(*run_cols).where(Run.id.in_(chunk)).order_by(Run.id))
        ]
        evals: dict[int, list[tuple[int, float | None]]] = defaultdict(list)
        stmt = (
            select(*eval_cols)
            .where(Evaluation.run_id.in_(chunk))
            .order_by(Evaluation.run_id, Evaluation.step)
        )
        for run_id, step, mean in read.execute(stmt):
            evals[run_id].append((step, mean))
        yield rows, evals


def export_results(
    src: ResultsDB, dst_path: str, tasks: Sequence[str] | None = None, studies: Sequence[str] = ()
) -> int:
    """Copy the runs (and evaluations) of ``tasks`` (None: all) into the SQLite file ``dst_path``,
    and the Optuna ``studies`` named (whole, from the same database as ``src``'s results).

    ``dst_path`` may be new or a file holding only other data; a file that already holds runs is
    refused. With ``studies``, the file must already hold Optuna's (empty) tables of the source's
    schema version (the caller creates them with Optuna). Run ids are kept. One transaction; a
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
                    copy_studies(
                        read.connection(), write, [StudyCopy(name, True, None) for name in studies]
                    )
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


def import_results(
    src_path: str,
    dst: ResultsDB,
    studies: Sequence[StudyCopy] = (),
    skip_trials: Collection[tuple[str, int]] = (),
) -> ImportSummary:
    """Merge the Optuna ``studies`` and the runs of the SQLite file ``src_path`` (an export) into
    ``dst``, all in one transaction: everything is written, or nothing.

    ``studies``: what to copy of the file's Optuna studies (``db.optuna_rows``), decided by the
    caller. The runs of ``skip_trials`` ((study name, trial number)) are left out. Runs whose
    natural key is already in ``dst`` are skipped (counted as a multiset, so
    duplicates within a file survive a merge but not a second import). The source is opened
    read-only and never modified. A source without a ``runs`` table (a plain Optuna storage)
    gives ``missing_results_tables=True`` and adds no runs (its studies are still copied); a
    file that is not an SQLite database raises StorageError.
    """
    src_url, path = _sqlite_file(src_path, "the import source")
    if _is_file_of(dst, path):
        raise StorageError(f"{path} is the destination database itself; import another file")
    engine = create_results_engine(src_url, create=False, readonly=True)
    try:
        runs = has_runs_table(engine)
        if runs:
            prepare_schema(engine, create=False)
            with engine.connect() as conn:
                src_columns = run_columns(conn)
        key_cols = [Run.__table__.c[name] for name in NATURAL_KEY_COLUMNS]
        added = skipped = left_out = 0
        skip = set(skip_trials)
        try:
            with Session(engine) as read, dst._write_sessions.begin() as write:
                copy_studies(read.connection(), write, studies)
                if not runs:
                    return ImportSummary(added=0, skipped=0, missing_results_tables=True)
                tasks = list(read.execute(select(Run.task).distinct()).scalars())
                existing: Counter[tuple[Any, ...]] = Counter()
                for chunk in chunks(tasks):
                    for r in write.execute(select(*key_cols).where(Run.task.in_(chunk))):
                        existing[natural_key(r._mapping)] += 1
                for rows, evals in _iter_runs(read, [], src_columns):
                    new = []
                    for row in rows:
                        if (row["study_name"], row["trial_number"]) in skip:
                            left_out += 1
                            continue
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
        except (
            ValueError
        ) as exc:  # what the driver refuses before sending it, e.g. psycopg2: a NUL character
            raise StorageError(
                f"could not import {path} into {dst.label} (nothing written): {one_line(exc, 200)}"
            ) from None
        return ImportSummary(
            added=added, skipped=skipped, missing_results_tables=False, left_out=left_out
        )
    finally:
        engine.dispose()
