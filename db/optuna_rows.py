"""Optuna's studies and trials copied row by row from one database into another, inside the
caller's transaction.

``sweeper import`` adds a shared file's studies, trials and runs in one transaction, so that an
import writes everything or nothing; Optuna's own API commits every write on its own. Optuna's
tables are its on-disk format, versioned in ``version_info.schema_version``: they are reflected
from the databases (never modelled here), and a copy between databases of different schema
versions is refused.

What a copy writes, per study (ids are the destination's own; trial numbers are kept):
* a study that the destination lacks: its ``studies`` row, its directions, its user attributes;
* a study it has: the user attributes it lacks (existing ones are never changed);
* the given trials of the study: each ``trials`` row with its parameters, values, user and system
  attributes and intermediate values (heartbeats are not copied: a copied trial has no live worker).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import Connection, MetaData, Table, insert, select
from sqlalchemy.orm import Session

from db.storage import StorageError

TRIAL_TABLES: tuple[str, ...] = ("trial_params", "trial_values", "trial_user_attributes", "trial_system_attributes",
                                 "trial_intermediate_values")
"""Optuna's tables of a trial's facts, keyed by ``trial_id``."""
TABLES: tuple[str, ...] = ("version_info", "studies", "study_directions", "study_user_attributes", "trials",
                           *TRIAL_TABLES)


@dataclass(frozen=True)
class StudyCopy:
    """One study's part of a copy: create it (else it exists in the destination), and which trial
    numbers to add."""

    name: str
    create: bool
    trial_numbers: tuple[int, ...]


def _tables(conn: Connection) -> dict[str, Table]:
    meta = MetaData()
    meta.reflect(bind=conn, only=list(TABLES))
    return dict(meta.tables)


def schema_version(conn: Connection) -> int | None:
    """Optuna's schema version of the database behind ``conn`` (None without Optuna's tables)."""
    try:
        table = _tables(conn)["version_info"]
    except Exception:  # noqa: BLE001 - no Optuna tables (reflection names what is missing)
        return None
    return conn.execute(select(table.c.schema_version)).scalar()


def copy_studies(source: Connection, write: Session, copies: Sequence[StudyCopy]) -> int:
    """Copy ``copies`` from ``source`` into the destination of ``write`` (its transaction, not
    committed here); returns the number of trials added. StorageError when the two databases hold
    different Optuna schema versions, or a study or trial to copy is missing from the source."""
    if not copies:
        return 0
    dst_conn = write.connection()
    theirs, ours = schema_version(source), schema_version(dst_conn)
    if theirs is None or theirs != ours:
        raise StorageError(f"the file's Optuna tables have schema version {theirs}, the storage's {ours}; "
                           "allowed: files written by the same Optuna version (see `sweeper --help`)")
    src, dst = _tables(source), _tables(dst_conn)
    added = 0
    for copy in copies:
        src_study = _study_id(source, src, copy.name)
        if src_study is None:
            raise StorageError(f"study {copy.name!r} is not in the file")
        dst_study = _study_id(dst_conn, dst, copy.name)
        if copy.create:
            if dst_study is not None:
                raise StorageError(f"study {copy.name!r} appeared in the storage during the import; import again")
            dst_study = write.execute(insert(dst["studies"]).values(study_name=copy.name)).inserted_primary_key[0]
            _copy_rows(source, write, src["study_directions"], dst["study_directions"], "study_id", src_study,
                       {"study_id": dst_study}, key="study_direction_id")
        elif dst_study is None:
            raise StorageError(f"study {copy.name!r} is not in the storage any more; import again")
        have = set(write.execute(select(dst["study_user_attributes"].c.key)
                                 .where(dst["study_user_attributes"].c.study_id == dst_study)).scalars())
        _copy_rows(source, write, src["study_user_attributes"], dst["study_user_attributes"], "study_id", src_study,
                   {"study_id": dst_study}, key="study_user_attribute_id", skip=lambda row: row["key"] in have)
        added += _copy_trials(source, write, src, dst, src_study, dst_study, copy)
    return added


def _study_id(conn: Connection | Session, tables: dict[str, Table], name: str) -> int | None:
    studies = tables["studies"]
    return conn.execute(select(studies.c.study_id).where(studies.c.study_name == name)).scalar()


def _copy_trials(source: Connection, write: Session, src: dict[str, Table], dst: dict[str, Table], src_study: int,
                 dst_study: int, copy: StudyCopy) -> int:
    trials = src["trials"]
    numbers = sorted(set(copy.trial_numbers))
    rows = {r["number"]: r for r in source.execute(
        select(trials).where(trials.c.study_id == src_study, trials.c.number.in_(numbers))).mappings()}
    lacking = [n for n in numbers if n not in rows]
    if lacking:
        raise StorageError(f"study {copy.name!r}: trial {lacking[0]} is not in the file")
    for number in numbers:
        row = dict(rows[number])
        src_trial = row.pop("trial_id")
        row["study_id"] = dst_study
        dst_trial = write.execute(insert(dst["trials"]).values(**row)).inserted_primary_key[0]
        for name in TRIAL_TABLES:
            pk = next(c.name for c in src[name].primary_key.columns)
            _copy_rows(source, write, src[name], dst[name], "trial_id", src_trial, {"trial_id": dst_trial}, key=pk)
    return len(numbers)


def _copy_rows(source: Connection, write: Session, src: Table, dst: Table, fk: str, fk_value: int,
               replace: dict, key: str, skip=lambda row: False) -> None:
    """Insert the rows of ``src`` whose ``fk`` is ``fk_value`` into ``dst``, less the primary key
    ``key`` (the destination numbers them) and with ``replace`` applied."""
    rows = [dict(r) for r in source.execute(select(src).where(src.c[fk] == fk_value)).mappings()]
    out = [{**{k: v for k, v in r.items() if k != key}, **replace} for r in rows if not skip(r)]
    if out:
        write.execute(insert(dst), out)


