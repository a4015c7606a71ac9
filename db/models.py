"""SQLAlchemy 2.x models of the per-agent results (docs/DESIGN.md, "Results schema").

This schema is a public contract: exported databases are shared between groups, so column names,
types and the allowed values below change only together with ``SCHEMA_VERSION``.

The tables live in the same database as Optuna's (``studies``, ``trials``, ``trial_values``,
``version_info``, ...): the names used here (``runs``, ``evaluations``, ``schema_meta``) and every
index / constraint name (prefixed with the table name) are disjoint from Optuna's.

``created_at`` is stored as a naive UTC timestamp (the portable choice for SQLite and PostgreSQL)
and always read back as a timezone-aware UTC ``datetime``.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    DateTime,
    Dialect,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    TypeDecorator,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from studies.methods import METHODS  # noqa: F401  (re-exported: the registry of methods a run may have)

SCHEMA_VERSION = "2"
"""Version of the results schema written by this code (stored in ``schema_meta``).

Version 2 added ``runs.diverged_step``, the unique keys of sweep and final rows, and the
coordination tables ``workers`` and ``leases``; a version-1 database is upgraded in place when it
is opened for writing (``db.storage.prepare_schema``), and read as it is otherwise.
"""

PHASES: tuple[str, ...] = ("sweep", "final", "adhoc")
STATUSES: tuple[str, ...] = ("ok", "diverged", "failed")

LEASE_KINDS: tuple[str, ...] = ("trial", "grid", "final")
LEASE_STATES: tuple[str, ...] = ("running", "done")

RUNS_TABLE = "runs"
EVALUATIONS_TABLE = "evaluations"
SCHEMA_META_TABLE = "schema_meta"
WORKERS_TABLE = "workers"
LEASES_TABLE = "leases"

RUN_COLUMNS: tuple[str, ...] = (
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
)
V1_RUN_COLUMNS: tuple[str, ...] = RUN_COLUMNS[:-1]
"""The columns of a version-1 ``runs`` table (``diverged_step`` came with version 2)."""
EVALUATION_COLUMNS: tuple[str, ...] = ("run_id", "step", "mean_return")


def _sql_in(values: tuple[str, ...]) -> str:
    return ", ".join("'" + v.replace("'", "''") + "'" for v in values)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """A timestamp stored as naive UTC and returned as aware UTC.

    Aware values are converted to UTC before storage; naive values are taken to be UTC already.
    """

    impl = DateTime(timezone=False)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is not None:
            value = value.astimezone(dt.UTC).replace(tzinfo=None)
        return value

    def process_result_value(
        self, value: dt.datetime | None, dialect: Dialect
    ) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=dt.UTC)
        return value.astimezone(dt.UTC)


class Base(DeclarativeBase):
    """Declarative base of the results tables (its own MetaData, separate from Optuna's)."""


class Run(Base):
    """One trained agent (one seed of one configuration)."""

    __tablename__ = RUNS_TABLE
    __table_args__ = (
        CheckConstraint(f"phase IN ({_sql_in(PHASES)})", name="ck_runs_phase"),
        CheckConstraint(f"status IN ({_sql_in(STATUSES)})", name="ck_runs_status"),
        Index("ix_runs_task_phase", "task", "phase"),
        Index("ix_runs_phase", "phase"),
        Index("ix_runs_study_trial", "study_name", "trial_number"),
        # exactly once: one row per (trial, seed) of a sweep, one per seed of a study's finals
        Index("uq_runs_trial_seed", "study_name", "trial_number", "seed", unique=True),
        Index(
            "uq_runs_final_seed",
            "study_name",
            "seed",
            unique=True,
            sqlite_where=text("phase = 'final'"),
            postgresql_where=text("phase = 'final'"),
        ),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    study_name: Mapped[str | None] = mapped_column(String, nullable=True)
    trial_number: Mapped[int | None] = mapped_column(Integer, nullable=True)
    task: Mapped[str] = mapped_column(String, nullable=False)
    suite: Mapped[str] = mapped_column(String, nullable=False)
    method: Mapped[str] = mapped_column(String, nullable=False)
    phase: Mapped[str] = mapped_column(String, nullable=False)
    seed: Mapped[int] = mapped_column(BigInteger, nullable=False)
    hyperparameters: Mapped[dict[str, Any]] = mapped_column(JSON, nullable=False)
    total_timesteps: Mapped[int] = mapped_column(BigInteger, nullable=False)
    final_return: Mapped[float | None] = mapped_column(Float, nullable=True)
    status: Mapped[str] = mapped_column(String, nullable=False)
    wall_seconds: Mapped[float] = mapped_column(Float, nullable=False)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, nullable=False)
    diverged_step: Mapped[int | None] = mapped_column(BigInteger, nullable=True)

    evaluations: Mapped[list[Evaluation]] = relationship(
        back_populates="run",
        order_by="Evaluation.step",
        cascade="all, delete-orphan",
        passive_deletes=True,
    )


class Evaluation(Base):
    """One intermediate absolute evaluation of a run (``step``: env steps so far)."""

    __tablename__ = EVALUATIONS_TABLE

    run_id: Mapped[int] = mapped_column(
        Integer,
        ForeignKey(f"{RUNS_TABLE}.id", ondelete="CASCADE"),
        primary_key=True,
        autoincrement=False,
    )
    step: Mapped[int] = mapped_column(BigInteger, primary_key=True, autoincrement=False)
    mean_return: Mapped[float | None] = mapped_column(Float, nullable=True)

    run: Mapped[Run] = relationship(back_populates="evaluations")


class SchemaMeta(Base):
    """Key/value facts about the results schema (``schema_version``)."""

    __tablename__ = SCHEMA_META_TABLE

    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(String, nullable=False)


class Worker(Base):
    """One running sweeper command (the owner of leases), with a heartbeat on the server's clock.

    ``started`` is the process start time as the host's kernel reports it (clock ticks since boot
    on Linux), so a reused pid is not taken for the same process. Times are seconds since the
    epoch on the database server's clock (``db.leases.server_epoch``).
    """

    __tablename__ = WORKERS_TABLE

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    host: Mapped[str] = mapped_column(String, nullable=False)
    pid: Mapped[int] = mapped_column(Integer, nullable=False)
    started: Mapped[int | None] = mapped_column(BigInteger, nullable=True)
    command: Mapped[str] = mapped_column(String, nullable=False)
    created_at: Mapped[float] = mapped_column(Float, nullable=False)
    heartbeat: Mapped[float] = mapped_column(Float, nullable=False)
    stopped: Mapped[bool] = mapped_column(Boolean, nullable=False, default=False)


class Lease(Base):
    """A claim on one unit of sweep work, held by a worker until its results are stored.

    kind 'trial': a baseline trial (item = trial number); 'grid': a grid point (item = grid id,
    ``trial_number`` the Optuna trial evaluating it); 'final': a final seed (item = seed). State
    'running' until the results are written, then 'done' in the same transaction as the rows, so
    a lease that is done is the durable record that its item was evaluated once.
    """

    __tablename__ = LEASES_TABLE
    __table_args__ = (
        CheckConstraint(f"kind IN ({_sql_in(LEASE_KINDS)})", name="ck_leases_kind"),
        CheckConstraint(f"state IN ({_sql_in(LEASE_STATES)})", name="ck_leases_state"),
        Index("ix_leases_owner", "owner"),
    )

    study_name: Mapped[str] = mapped_column(String, primary_key=True)
    kind: Mapped[str] = mapped_column(String(8), primary_key=True)
    item: Mapped[int] = mapped_column(BigInteger, primary_key=True, autoincrement=False)
    owner: Mapped[str] = mapped_column(String(32), nullable=False)
    state: Mapped[str] = mapped_column(String(8), nullable=False)
    trial_number: Mapped[int | None] = mapped_column(Integer, nullable=True)
    claimed_at: Mapped[float] = mapped_column(Float, nullable=False)


RESULTS_TABLES: tuple[str, ...] = (
    RUNS_TABLE,
    EVALUATIONS_TABLE,
    SCHEMA_META_TABLE,
    WORKERS_TABLE,
    LEASES_TABLE,
)
