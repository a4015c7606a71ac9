"""SQLAlchemy 2.x models of the per-agent results (DESIGN.md, "Results schema").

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
    CheckConstraint,
    DateTime,
    BigInteger,
    Dialect,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    TypeDecorator,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

SCHEMA_VERSION = "1"
"""Version of the results schema written by this code (stored in ``schema_meta``)."""

METHODS: tuple[str, ...] = ("baseline", "outer-lr", "outer-nesterov", "biased-init")
PHASES: tuple[str, ...] = ("sweep", "final", "adhoc")
STATUSES: tuple[str, ...] = ("ok", "diverged", "failed")

RUNS_TABLE = "runs"
EVALUATIONS_TABLE = "evaluations"
SCHEMA_META_TABLE = "schema_meta"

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
)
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
            value = value.astimezone(dt.timezone.utc).replace(tzinfo=None)
        return value

    def process_result_value(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=dt.timezone.utc)
        return value.astimezone(dt.timezone.utc)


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
        Integer, ForeignKey(f"{RUNS_TABLE}.id", ondelete="CASCADE"), primary_key=True, autoincrement=False
    )
    step: Mapped[int] = mapped_column(BigInteger, primary_key=True, autoincrement=False)
    mean_return: Mapped[float | None] = mapped_column(Float, nullable=True)

    run: Mapped[Run] = relationship(back_populates="evaluations")


class SchemaMeta(Base):
    """Key/value facts about the results schema (``schema_version``)."""

    __tablename__ = SCHEMA_META_TABLE

    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(String, nullable=False)


RESULTS_TABLES: tuple[str, ...] = (RUNS_TABLE, EVALUATIONS_TABLE, SCHEMA_META_TABLE)
