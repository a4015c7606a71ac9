"""The public results API: plain Python records in, pandas frames and numbers out.

No ORM object or SQL crosses out of this module; every write is one transaction.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import operator
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from sqlalchemy import CursorResult, Engine, Result, delete, func, insert, select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from db.models import EVALUATION_COLUMNS, PHASES, RUN_COLUMNS, STATUSES, Evaluation, Run
from db.storage import (
    StorageError,
    create_results_engine,
    describe_error,
    display_url,
    engine_label,
    prepare_schema,
    resolve_url,
    run_columns,
    schema_lock,
    writing,
)
from studies.coopt import run_methods

if TYPE_CHECKING:
    import pandas as pd


CHUNK = 500
"""Ids per ``IN (...)`` clause: well under every SQLite build's bound-parameter limit."""

Evaluations = tuple[tuple[int, float | None], ...]


def _json_default(value: Any) -> Any:
    # numpy scalars / arrays (and anything alike) become plain Python values.
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"{type(value).__name__} value {value!r} is not JSON-serialisable")


def canonical_json(value: Any) -> str:
    """Key-sorted compact JSON: the form used to compare hyperparameters across databases."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_json_default)


def finite_or_none(value: float | None) -> float | None:
    """NaN / inf (a diverged agent) become None, i.e. NULL in the database."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool):
        raise ValueError(f"RunRecord.{name}={value!r} is not an integer")
    try:
        return operator.index(value)
    except TypeError:
        raise ValueError(f"RunRecord.{name}={value!r} is not an integer") from None


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"RunRecord.{name}={value!r} is not a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"RunRecord.{name}={value!r} is not a number") from None


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(
            f"RunRecord.{name}={value!r} is not allowed; allowed: {', '.join(allowed)}"
        )
    return value


@dataclass(frozen=True, kw_only=True)
class RunRecord:
    """One trained agent, as stored in the ``runs`` table plus its intermediate evaluations.

    Construction validates and normalises: numpy scalars become Python numbers,
    ``hyperparameters`` becomes a plain JSON-compatible dict (tuples become lists),
    ``evaluations`` a tuple of ``(step, mean_return)``; ``created_at`` must be timezone-aware
    and is converted to UTC (None: the time of ``add_runs``). A non-finite ``final_return`` or
    ``mean_return`` is kept here but stored as NULL. ``final_return`` is the score of the best
    finite evaluated parameters, also for an agent with status 'diverged' (``diverged_step``: the
    env steps when it diverged); it is None only when no evaluation was ever finite.
    """

    study_name: str | None = None
    trial_number: int | None = None
    task: str
    suite: str
    method: str
    phase: str
    seed: int
    hyperparameters: Mapping[str, Any]
    total_timesteps: int
    final_return: float | None
    status: str
    wall_seconds: float
    created_at: dt.datetime | None = None
    evaluations: Evaluations = ()
    diverged_step: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("task", "suite"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ValueError(f"RunRecord.{name}={value!r} must be a non-empty string")
        if self.study_name is not None and not isinstance(self.study_name, str):
            raise ValueError(f"RunRecord.study_name={self.study_name!r} must be a string or None")
        _choice(
            "method", self.method, run_methods()
        )  # the registry's and the co-optimised variants
        _choice("phase", self.phase, PHASES)
        _choice("status", self.status, STATUSES)
        if self.trial_number is not None:
            set_(self, "trial_number", _as_int("trial_number", self.trial_number))
        set_(self, "seed", _as_int("seed", self.seed))
        if self.diverged_step is not None:
            set_(self, "diverged_step", _as_int("diverged_step", self.diverged_step))
        set_(self, "total_timesteps", _as_int("total_timesteps", self.total_timesteps))
        if self.final_return is not None:
            set_(self, "final_return", _as_float("final_return", self.final_return))
        set_(self, "wall_seconds", _as_float("wall_seconds", self.wall_seconds))
        if not isinstance(self.hyperparameters, Mapping):
            raise ValueError(
                f"RunRecord.hyperparameters must be a mapping, not {type(self.hyperparameters).__name__}"
            )
        bad_keys = [k for k in self.hyperparameters if not isinstance(k, str)]
        if bad_keys:
            raise ValueError(f"RunRecord.hyperparameters keys must be strings, not {bad_keys!r}")
        try:
            hparams = json.loads(json.dumps(dict(self.hyperparameters), default=_json_default))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"RunRecord.hyperparameters is not JSON-serialisable: {exc}") from None
        set_(self, "hyperparameters", hparams)
        if self.created_at is not None:
            if not isinstance(self.created_at, dt.datetime) or self.created_at.tzinfo is None:
                raise ValueError(
                    f"RunRecord.created_at={self.created_at!r} must be a timezone-aware datetime"
                )
            set_(self, "created_at", self.created_at.astimezone(dt.UTC))
        evals = []
        for item in self.evaluations:
            try:
                step, mean = item
            except (TypeError, ValueError):
                raise ValueError(
                    f"RunRecord.evaluations item {item!r} is not a (step, mean_return) pair"
                ) from None
            step = _as_int("evaluations step", step)
            if step < 0:
                raise ValueError(f"RunRecord.evaluations step {step} is negative")
            evals.append(
                (step, None if mean is None else _as_float("evaluations mean_return", mean))
            )
        steps = [s for s, _ in evals]
        if len(set(steps)) != len(steps):
            raise ValueError(f"RunRecord.evaluations has duplicate steps: {steps}")
        set_(self, "evaluations", tuple(evals))

    def row(self, now: dt.datetime) -> dict[str, Any]:
        """The ``runs`` row (without id); ``now`` fills a missing ``created_at``."""
        return {
            "study_name": self.study_name,
            "trial_number": self.trial_number,
            "task": self.task,
            "suite": self.suite,
            "method": self.method,
            "phase": self.phase,
            "seed": self.seed,
            "hyperparameters": self.hyperparameters,
            "total_timesteps": self.total_timesteps,
            "final_return": finite_or_none(self.final_return),
            "status": self.status,
            "wall_seconds": self.wall_seconds,
            "created_at": self.created_at or now,
            "diverged_step": self.diverged_step,
        }


def insert_runs(
    session: Session,
    rows: Sequence[dict[str, Any]],
    evaluations: Sequence[Iterable[tuple[int, float | None]]],
) -> list[int]:
    """Insert ``runs`` rows (with or without ``id``) and their evaluations; returns the ids.

    Runs the statements in the caller's transaction (no commit here).
    """
    if not rows:
        return []
    result = session.execute(
        insert(Run).returning(Run.id, sort_by_parameter_order=True), list(rows)
    )
    ids = list(result.scalars())
    eval_rows = [
        {"run_id": run_id, "step": int(step), "mean_return": finite_or_none(mean)}
        for run_id, evals in zip(ids, evaluations, strict=True)
        for step, mean in evals
    ]
    if eval_rows:
        session.execute(insert(Evaluation), eval_rows)
    return ids


def chunks(values: Sequence[Any], size: int = CHUNK) -> Iterable[Sequence[Any]]:
    for start in range(0, len(values), size):
        yield values[start : start + size]


def rowcount(result: Result[Any]) -> int:
    """The rows an UPDATE or DELETE matched. ``Session.execute`` returns a ``CursorResult`` for
    such a statement but is typed to return any ``Result``."""
    assert isinstance(result, CursorResult)
    return result.rowcount


def inserted_id(result: Result[Any]) -> Any:
    """The primary key of the one row an INSERT added (from ``Session.execute`` or
    ``Connection.execute``)."""
    assert isinstance(result, CursorResult)
    key = result.inserted_primary_key
    assert key is not None  # a single-row INSERT
    return key[0]


@dataclass(frozen=True)
class ResultsDB:
    """The per-agent results database (Optuna's studies may share the same database).

    Open it with :meth:`open`; close it with :meth:`close` or use it as a context manager.
    """

    url: str
    _engine: Engine = field(repr=False, compare=False)
    _sessions: sessionmaker[Session] = field(repr=False, compare=False)
    _run_columns: tuple[str, ...] = field(default=RUN_COLUMNS, repr=False, compare=False)
    _writes: sessionmaker[Session] | None = field(default=None, repr=False, compare=False)
    """Sessions for write transactions (BEGIN IMMEDIATE on SQLite); ``_sessions`` when None."""

    @property
    def _write_sessions(self) -> sessionmaker[Session]:
        return self._writes or self._sessions

    @classmethod
    def open(cls, url: str | None = None, create: bool = True) -> ResultsDB:
        """Validate ``url`` (see :func:`resolve_url`), create missing tables when ``create``.

        ``create=False`` requires an existing database with the results tables and writes
        nothing. Raises StorageError (one line) for anything unusable.
        """
        resolved = resolve_url(url)
        engine = create_results_engine(resolved, create=create)
        try:
            prepare_schema(engine, create=create)
            with engine.connect() as conn:
                columns = run_columns(conn)
        except SQLAlchemyError as exc:
            engine.dispose()
            raise StorageError(
                f"cannot read {engine_label(engine)}: {describe_error(exc)}"
            ) from None
        except BaseException:
            engine.dispose()
            raise
        return cls(
            resolved,
            engine,
            sessionmaker(engine, expire_on_commit=False),
            columns,
            sessionmaker(writing(engine), expire_on_commit=False),
        )

    def close(self) -> None:
        self._engine.dispose()

    def __enter__(self) -> ResultsDB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"ResultsDB({display_url(self.url)!r})"

    def schema_lock(self) -> Any:
        """A context manager serialising schema creation across processes (``db.storage.schema_lock``)."""
        return schema_lock(self._engine)

    @property
    def engine(self) -> Engine:
        """The engine of this database: the coordination tables (``db.leases.LeaseStore``) share it."""
        return self._engine

    @property
    def label(self) -> str:
        """The database file path, or the URL with its password masked."""
        return engine_label(self._engine)

    # -- writing ---------------------------------------------------------------------------

    def add_runs(self, records: Sequence[RunRecord]) -> list[int]:
        """Insert the runs and their evaluations in one transaction (all or nothing).

        Returns the new run ids in the order of ``records``. Raises StorageError if the
        database refuses the write (nothing is then written).
        """
        records = list(records)
        for i, rec in enumerate(records):
            if not isinstance(rec, RunRecord):
                raise TypeError(f"records[{i}] is a {type(rec).__name__}, not a RunRecord")
        if not records:
            return []
        now = dt.datetime.now(dt.UTC)
        try:
            with self._write_sessions.begin() as session:
                return insert_runs(
                    session, [r.row(now) for r in records], [r.evaluations for r in records]
                )
        except SQLAlchemyError as exc:
            raise StorageError(
                f"could not write {len(records)} runs to {self.label} (nothing written): {describe_error(exc)}"
            ) from None

    def delete_runs(self, study_name: str, trial_numbers: Iterable[int]) -> int:
        """Delete the runs (and evaluations) of these trials of ``study_name`` in one transaction.

        Returns the number of runs deleted.
        """
        numbers = sorted({operator.index(t) for t in trial_numbers})
        if not numbers:
            return 0
        deleted = 0
        try:
            with self._write_sessions.begin() as session:
                for chunk in chunks(numbers):
                    ids = select(Run.id).where(
                        Run.study_name == study_name, Run.trial_number.in_(chunk)
                    )
                    session.execute(
                        delete(Evaluation).where(Evaluation.run_id.in_(ids)),
                        execution_options={"synchronize_session": False},
                    )
                    result = session.execute(
                        delete(Run).where(
                            Run.study_name == study_name, Run.trial_number.in_(chunk)
                        ),
                        execution_options={"synchronize_session": False},
                    )
                    deleted += rowcount(result)
        except SQLAlchemyError as exc:
            raise StorageError(
                f"could not delete runs from {self.label}: {describe_error(exc)}"
            ) from None
        return deleted

    def set_meta(self, key: str, value: str) -> None:
        """Record ``key`` = ``value`` in ``schema_meta`` (e.g. an import in progress)."""
        from db.models import SchemaMeta

        try:
            with self._write_sessions.begin() as session:
                session.merge(SchemaMeta(key=key[:64], value=value))
        except SQLAlchemyError as exc:
            raise StorageError(f"could not write to {self.label}: {describe_error(exc)}") from None

    def meta(self, key: str) -> str | None:
        from db.models import SchemaMeta

        return self._read(
            lambda s: s.execute(select(SchemaMeta.value).where(SchemaMeta.key == key[:64])).scalar()
        )

    # -- reading ---------------------------------------------------------------------------

    def runs_frame(
        self,
        task: str | None = None,
        phase: str | None = None,
        study_name: str | None = None,
        method: str | None = None,
    ) -> pd.DataFrame:
        """The ``runs`` rows (None filters nothing), ordered by id, one column per field.

        ``hyperparameters`` holds a dict per row; ``final_return`` is NaN for NULL (diverged);
        ``trial_number`` is a nullable Int64; ``created_at`` is UTC.
        """
        stmt = select(*(Run.__table__.c[name] for name in self._run_columns)).order_by(Run.id)
        if task is not None:
            stmt = stmt.where(Run.task == task)
        if phase is not None:
            stmt = stmt.where(Run.phase == phase)
        if study_name is not None:
            stmt = stmt.where(Run.study_name == study_name)
        if method is not None:
            stmt = stmt.where(Run.method == method)
        rows = self._read(lambda s: [tuple(r) for r in s.execute(stmt)])
        import pandas as pd  # here, not at the top: a training or sweep process never needs it

        frame = pd.DataFrame(rows, columns=list(self._run_columns)).reindex(
            columns=list(RUN_COLUMNS)
        )
        frame = frame.astype(
            {
                "id": "int64",
                "trial_number": "Int64",
                "seed": "int64",
                "total_timesteps": "int64",
                "final_return": "float64",
                "wall_seconds": "float64",
                "diverged_step": "Int64",
            }
        )
        frame["created_at"] = pd.to_datetime(frame["created_at"], utc=True)
        return frame

    def evaluations_frame(self, run_ids: Iterable[int] | None = None) -> pd.DataFrame:
        """Columns ``run_id, step, mean_return`` (NaN for NULL), ordered by run and step."""
        cols = [Evaluation.__table__.c[name] for name in EVALUATION_COLUMNS]
        order = (Evaluation.run_id, Evaluation.step)
        if run_ids is None:
            rows = self._read(
                lambda s: [tuple(r) for r in s.execute(select(*cols).order_by(*order))]
            )
        else:
            ids = sorted({operator.index(i) for i in run_ids})

            def fetch(s: Session) -> list[tuple[Any, ...]]:
                out: list[tuple[Any, ...]] = []
                for chunk in chunks(ids):
                    stmt = select(*cols).where(Evaluation.run_id.in_(chunk)).order_by(*order)
                    out.extend(tuple(r) for r in s.execute(stmt))
                return out

            rows = self._read(fetch)
        import pandas as pd

        frame = pd.DataFrame(rows, columns=list(EVALUATION_COLUMNS))
        return frame.astype({"run_id": "int64", "step": "int64", "mean_return": "float64"})

    def count_runs(
        self,
        study_name: str | None = None,
        trial_number: int | None = None,
        phase: str | None = None,
    ) -> int:
        """The number of runs matching the filters (None filters nothing)."""
        stmt = select(func.count()).select_from(Run)
        if study_name is not None:
            stmt = stmt.where(Run.study_name == study_name)
        if trial_number is not None:
            stmt = stmt.where(Run.trial_number == trial_number)
        if phase is not None:
            stmt = stmt.where(Run.phase == phase)
        return int(self._read(lambda s: s.execute(stmt).scalar_one()))

    def trial_finals(
        self, study_name: str, trial_numbers: Iterable[int]
    ) -> dict[int, list[float | None]]:
        """Per trial number of ``study_name``: its rows' final returns (None for NULL), by seed."""
        numbers = sorted({operator.index(t) for t in trial_numbers})

        def fetch(s: Session) -> dict[int, list[float | None]]:
            out: dict[int, list[float | None]] = {n: [] for n in numbers}
            for chunk in chunks(numbers):
                stmt = (
                    select(Run.trial_number, Run.final_return)
                    .where(Run.study_name == study_name, Run.trial_number.in_(chunk))
                    .order_by(Run.seed)
                )
                for number, final in s.execute(stmt):
                    assert number is not None  # the query matches trial numbers
                    out[number].append(final)
            return out

        return self._read(fetch)

    def final_seeds(self, study_name: str) -> set[int]:
        """The seeds of the final agents stored for ``study_name``."""
        stmt = select(Run.seed).where(Run.study_name == study_name, Run.phase == "final")
        return set(self._read(lambda s: [int(x) for x in s.execute(stmt).scalars()]))

    def final_configurations(self, study_name: str) -> list[dict[str, Any]]:
        """The distinct hyperparameters (as stored) of the final agents of ``study_name``."""
        stmt = select(Run.hyperparameters).where(Run.study_name == study_name, Run.phase == "final")
        rows = self._read(
            lambda s: [
                json.loads(h) if isinstance(h, str) else h for h in s.execute(stmt).scalars()
            ]
        )
        return list(
            {canonical_json(h): h for h in rows}.values()
        )  # JSON has no equality in PostgreSQL

    def seeds(self, task: str, phase: str | None = None) -> set[int]:
        """Every seed recorded for ``task`` (in ``phase``, if given)."""
        stmt = select(Run.seed).where(Run.task == task).distinct()
        if phase is not None:
            stmt = stmt.where(Run.phase == phase)
        return set(self._read(lambda s: [int(x) for x in s.execute(stmt).scalars()]))

    def _read(self, fn: Any) -> Any:
        try:
            with self._sessions() as session:
                return fn(session)
        except SQLAlchemyError as exc:
            raise StorageError(f"could not read {self.label}: {describe_error(exc)}") from None
