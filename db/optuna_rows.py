"""Optuna's studies and trials copied row by row from one database into another, inside the
caller's transaction.

``sweeper import`` writes a shared file's studies, trials and runs in one transaction (all or
nothing); Optuna's own API commits every write on its own. Optuna's tables are reflected from the
databases (never modelled here), and a copy between different schema versions is refused.

Per study (ids are the destination's, trial numbers kept): a missing study gets its row, directions
and user attributes; an existing one only the user attributes it lacks; each given trial is copied
with its parameters, values, attributes and intermediate values (no heartbeats), those in
``as_failed`` written FAIL with the reason. The copy locks the study's row (``FOR UPDATE``) and
refuses, writing nothing, a study whose trials are not ``expected_trials`` any more, the check that
no writer slipped past the caller's study locks. The full rules: docs/decisions/db.md.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import (
    Connection,
    Engine,
    MetaData,
    RowMapping,
    Table,
    delete,
    func,
    insert,
    select,
    update,
)
from sqlalchemy.orm import Session

from db.results import chunks, inserted_id
from db.storage import StorageError

TRIAL_CHUNK = 400
"""Trials copied per round of statements (well under SQLite's 999 bound variables of an ``IN``)."""

TRIAL_TABLES: tuple[str, ...] = (
    "trial_params",
    "trial_values",
    "trial_user_attributes",
    "trial_system_attributes",
    "trial_intermediate_values",
)
"""Optuna's tables of a trial's facts, keyed by ``trial_id``."""
TABLES: tuple[str, ...] = (
    "version_info",
    "studies",
    "study_directions",
    "study_user_attributes",
    "trials",
    *TRIAL_TABLES,
)


@dataclass(frozen=True)
class StudyCopy:
    """One study's part of a copy: create it (else it exists in the destination), and which trial
    numbers to add."""

    name: str
    create: bool
    trial_numbers: tuple[int, ...] | None
    """None: every trial of the study (an export)."""
    expected_trials: int | None = None
    """The trials the destination's study held when the copy was planned (None: not checked)."""
    as_failed: tuple[tuple[int, str], ...] = ()
    """(trial number, reason): trials written FAIL with ``failure`` = reason, without their values."""


def _tables(conn: Connection) -> dict[str, Table]:
    meta = MetaData()
    meta.reflect(bind=conn, only=list(TABLES))
    return dict(meta.tables)


def schema_version(conn: Connection) -> int | None:
    """Optuna's schema version of the database behind ``conn`` (None without Optuna's tables)."""
    try:
        table = _tables(conn)["version_info"]
    except Exception:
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
        raise StorageError(
            f"the file's Optuna tables have schema version {theirs}, the storage's {ours}; "
            "allowed: files written by the same Optuna version (see `sweeper --help`)"
        )
    src, dst = _tables(source), _tables(dst_conn)
    added = 0
    for copy in copies:
        src_study = _study_id(source, src, copy.name)
        if src_study is None:
            raise StorageError(f"study {copy.name!r} is not in the file")
        dst_study = _study_id(dst_conn, dst, copy.name)
        if copy.create:
            if dst_study is not None:
                raise StorageError(
                    f"study {copy.name!r} appeared in the storage during the import; import again"
                )
            dst_study = inserted_id(
                write.execute(insert(dst["studies"]).values(study_name=copy.name))
            )
            _copy_rows(
                source,
                write,
                src["study_directions"],
                dst["study_directions"],
                "study_id",
                src_study,
                {"study_id": dst_study},
                key="study_direction_id",
            )
        elif dst_study is None:
            raise StorageError(f"study {copy.name!r} is not in the storage any more; import again")
        else:
            _check_unchanged(write, dst, dst_study, copy)
        have = set(
            write.execute(
                select(dst["study_user_attributes"].c.key).where(
                    dst["study_user_attributes"].c.study_id == dst_study
                )
            ).scalars()
        )
        _copy_rows(
            source,
            write,
            src["study_user_attributes"],
            dst["study_user_attributes"],
            "study_id",
            src_study,
            {"study_id": dst_study},
            key="study_user_attribute_id",
            skip=lambda row: row["key"] in have,  # noqa: B023
        )
        added += _copy_trials(source, write, src, dst, src_study, dst_study, copy)
    return added


def _check_unchanged(
    write: Session, dst: dict[str, Table], dst_study: int, copy: StudyCopy
) -> None:
    """Lock the study's row until the copy commits (new trials of other writers wait for it) and
    refuse a study that gained or lost trials since the copy was planned."""
    studies, trials = dst["studies"], dst["trials"]
    write.execute(
        select(studies.c.study_id).where(studies.c.study_id == dst_study).with_for_update()
    )
    if copy.expected_trials is None:
        return
    now = write.execute(
        select(func.count()).select_from(trials).where(trials.c.study_id == dst_study)
    ).scalar_one()
    if int(now) != copy.expected_trials:
        raise StorageError(
            f"study {copy.name!r} has {now} trials now, {copy.expected_trials} when the import read "
            "it: another command changed it meanwhile; nothing was imported; import again"
        )


def _study_id(conn: Connection | Session, tables: dict[str, Table], name: str) -> int | None:
    studies = tables["studies"]
    return conn.execute(select(studies.c.study_id).where(studies.c.study_name == name)).scalar()


def _copy_trials(
    source: Connection,
    write: Session,
    src: dict[str, Table],
    dst: dict[str, Table],
    src_study: int,
    dst_study: int,
    copy: StudyCopy,
) -> int:
    """The trials of ``copy`` with their facts, a chunk of trials at a time: one insert per trial
    (for its new id), then one select and one insert per table of facts for the whole chunk."""
    trials = src["trials"]
    if copy.trial_numbers is None:
        numbers = sorted(
            source.execute(select(trials.c.number).where(trials.c.study_id == src_study)).scalars()
        )
    else:
        numbers = sorted(set(copy.trial_numbers))
    as_failed = dict(copy.as_failed)
    for part in chunks(numbers, TRIAL_CHUNK):
        rows = {
            r["number"]: r
            for r in source.execute(
                select(trials).where(trials.c.study_id == src_study, trials.c.number.in_(part))
            ).mappings()
        }
        lacking = [n for n in part if n not in rows]
        if lacking:
            raise StorageError(f"study {copy.name!r}: trial {lacking[0]} is not in the file")
        new_id: dict[int, int] = {}
        failed: dict[int, str] = {}  # source trial id -> reason
        for number in part:
            row = dict(rows[number])
            src_trial = row.pop("trial_id")
            row["study_id"] = dst_study
            if number in as_failed:
                failed[src_trial] = as_failed[number]
                row.update(
                    state="FAIL",
                    datetime_complete=row.get("datetime_complete") or dt.datetime.now(),
                )
            new_id[src_trial] = inserted_id(write.execute(insert(dst["trials"]).values(**row)))
        for name in TRIAL_TABLES:
            pk = next(c.name for c in src[name].primary_key.columns)
            facts = source.execute(
                select(src[name])
                .where(src[name].c.trial_id.in_(list(new_id)))
                .order_by(src[name].c[pk])
            ).mappings()
            out = [
                {**{k: v for k, v in r.items() if k != pk}, "trial_id": new_id[r["trial_id"]]}
                for r in facts
                if r["trial_id"] not in failed or not _replaced_by_failure(name, r)
            ]
            if name == "trial_user_attributes":
                out += [
                    {"trial_id": new_id[t], "key": "failure", "value_json": json.dumps(reason)}
                    for t, reason in failed.items()
                ]
            if out:
                write.execute(insert(dst[name]), out)
    return len(numbers)


def _replaced_by_failure(table: str, row: RowMapping) -> bool:
    """A fact of a trial copied as FAIL that the copy leaves out: its values, its own ``failure``."""
    return table == "trial_values" or (table == "trial_user_attributes" and row["key"] == "failure")


def _copy_rows(
    source: Connection,
    write: Session,
    src: Table,
    dst: Table,
    fk: str,
    fk_value: int,
    replace: dict,
    key: str,
    skip=lambda row: False,
) -> None:
    """Insert the rows of ``src`` whose ``fk`` is ``fk_value`` into ``dst``, less the primary key
    ``key`` (the destination numbers them) and with ``replace`` applied."""
    rows = [dict(r) for r in source.execute(select(src).where(src.c[fk] == fk_value)).mappings()]
    out = [{**{k: v for k, v in r.items() if k != key}, **replace} for r in rows if not skip(r)]
    if out:
        write.execute(insert(dst), out)


_REFLECTED: weakref.WeakKeyDictionary[Engine, dict[str, Table]] = weakref.WeakKeyDictionary()


def _engine_tables(engine: Engine) -> dict[str, Table]:
    """Optuna's tables of ``engine``'s database, reflected once per engine."""
    tables = _REFLECTED.get(engine)
    if tables is None:
        with engine.connect() as conn:
            tables = _REFLECTED[engine] = _tables(conn)
    return tables


def _stored(value: float) -> tuple[float | None, str]:
    """Optuna's stored form of an intermediate value: (number, type name)."""
    if math.isnan(value):
        return None, "NAN"
    if math.isinf(value):
        return None, "INF_POS" if value > 0 else "INF_NEG"
    return float(value), "FINITE"


def record_intermediate_values(engine: Engine, trial_id: int, values: Mapping[int, float]) -> bool:
    """Write a trial's intermediate values ``{step: value}`` in one transaction, replacing any of
    the same steps, what Optuna's ``set_trial_intermediate_value`` does value by value with a
    commit each (a trial's learning curve is 20 of them at the paper's budget). Nothing is written
    to a trial already finished; returns whether it was written."""
    return _write_running(engine, trial_id, intermediate=values)


def set_user_attrs(engine: Engine, trial_id: int, attrs: Mapping[str, Any]) -> bool:
    """Set a running trial's user attributes (JSON-serialisable values) in one transaction, what
    Optuna's ``set_trial_user_attr`` does one attribute per commit; an attribute of the same key
    is replaced. Nothing is written to a trial already finished; returns whether it was written."""
    return _write_running(engine, trial_id, user_attrs=attrs)


def _write_running(
    engine: Engine,
    trial_id: int,
    *,
    intermediate: Mapping[int, float] | None = None,
    user_attrs: Mapping[str, Any] | None = None,
) -> bool:
    t = _engine_tables(engine)
    trials = t["trials"]
    with engine.begin() as conn:
        state = conn.execute(select(trials.c.state).where(trials.c.trial_id == trial_id)).scalar()
        if state is None or getattr(state, "name", state) not in ("RUNNING", "WAITING"):
            return False
        _write_facts(conn, t, trial_id, intermediate, user_attrs)
    return True


def _write_facts(
    conn: Connection,
    t: dict[str, Table],
    trial_id: int,
    intermediate: Mapping[int, float] | None,
    user_attrs: Mapping[str, Any] | None,
) -> None:
    """A trial's intermediate values and user attributes, replacing those of the same steps and keys."""
    if intermediate:
        rows = t["trial_intermediate_values"]
        conn.execute(
            delete(rows).where(
                rows.c.trial_id == trial_id, rows.c.step.in_([int(s) for s in intermediate])
            )
        )
        conn.execute(
            insert(rows),
            [
                {
                    "trial_id": trial_id,
                    "step": int(step),
                    "intermediate_value": v,
                    "intermediate_value_type": kind,
                }
                for step, (v, kind) in (
                    (s, _stored(float(x))) for s, x in sorted(intermediate.items())
                )
            ],
        )
    if user_attrs:
        rows = t["trial_user_attributes"]
        conn.execute(
            delete(rows).where(rows.c.trial_id == trial_id, rows.c.key.in_(list(user_attrs)))
        )
        conn.execute(
            insert(rows),
            [
                {"trial_id": trial_id, "key": key, "value_json": json.dumps(value)}
                for key, value in user_attrs.items()
            ],
        )


def study_id(engine: Engine, name: str) -> int | None:
    """Optuna's id of study ``name`` (None: no such study)."""
    with engine.connect() as conn:
        return _study_id(conn, _engine_tables(engine), name)


def finish_trial(
    engine: Engine,
    study: int,
    number: int,
    *,
    value: float | None,
    intermediate: Mapping[int, float] | None = None,
    user_attrs: Mapping[str, Any] | None = None,
) -> bool:
    """Finish running trial ``number`` of study id ``study`` in one transaction: its intermediate
    values and user attributes written (as ``_write_running``), then COMPLETE with objective 0
    ``value`` (a float, not NaN; an infinity is stored as Optuna stores one), or FAIL where
    ``value`` is None. What Optuna's ``Study.tell`` does in about six round trips (the trial read
    twice whole, its state set in a transaction of its own), and the writes before it in their own.

    The state changes only from RUNNING (or WAITING), by one conditional update: a trial another worker
    finished (or healed) meanwhile is left as it is, nothing is written, and False is returned.
    """
    if value is not None and math.isnan(value):
        raise ValueError(f"trial {number}: a COMPLETE trial's value must not be NaN")
    t = _engine_tables(engine)
    trials = t["trials"]
    with engine.begin() as conn:
        trial_id = conn.execute(
            select(trials.c.trial_id).where(trials.c.study_id == study, trials.c.number == number)
        ).scalar()
        if trial_id is None:
            return False
        finished = conn.execute(
            update(trials)
            .where(trials.c.trial_id == trial_id, trials.c.state.in_(("RUNNING", "WAITING")))
            .values(
                state="COMPLETE" if value is not None else "FAIL",
                datetime_complete=dt.datetime.now(),
            )
        )
        if finished.rowcount != 1:
            return False  # (nothing written: the update matched no row)
        _write_facts(conn, t, trial_id, intermediate, user_attrs)
        if value is not None:
            stored, kind = _stored(float(value))
            rows = t["trial_values"]
            conn.execute(delete(rows).where(rows.c.trial_id == trial_id, rows.c.objective == 0))
            conn.execute(
                insert(rows).values(trial_id=trial_id, objective=0, value=stored, value_type=kind)
            )
    return True


def create_running_trials(
    engine: Engine,
    study: int,
    trials: Sequence[tuple[Mapping[str, tuple[float, str]], Mapping[str, Any]]],
) -> list[int]:
    """New RUNNING trials of study id ``study`` in one transaction; returns their numbers, in order.

    Each of ``trials`` is (params: name -> (Optuna's internal value, its distribution's JSON),
    user attributes: JSON-serialisable values). A trial's number is the count of the study's
    trials before it, as Optuna numbers them: the caller holds the study's lock, so that no other
    worker adds trials to the study meanwhile (Optuna's own ``create_new_trial`` has the same need).
    What Optuna's ``create_new_trial`` with a template trial does per trial in one transaction
    (with a query per parameter to check its distribution against the study's), then the trial
    read again whole for its number.
    """
    t = _engine_tables(engine)
    table = t["trials"]
    numbers = []
    with engine.begin() as conn:
        count = conn.execute(
            select(func.count()).select_from(table).where(table.c.study_id == study)
        ).scalar_one()
        now = dt.datetime.now()
        for offset, (params, user_attrs) in enumerate(trials):
            number = int(count) + offset
            trial_id = inserted_id(
                conn.execute(
                    insert(table).values(
                        study_id=study, number=number, state="RUNNING", datetime_start=now
                    )
                )
            )
            if params:
                conn.execute(
                    insert(t["trial_params"]),
                    [
                        {
                            "trial_id": trial_id,
                            "param_name": name,
                            "param_value": float(internal),
                            "distribution_json": dist,
                        }
                        for name, (internal, dist) in params.items()
                    ],
                )
            _write_facts(conn, t, trial_id, None, user_attrs)
            numbers.append(number)
    return numbers


def state_counts(engine: Engine, study: int, failure: str | None = None) -> dict[str, int]:
    """The study's trials by state name (those with none absent), and, given a ``failure``, under
    ``'FAIL:' + failure`` its FAIL trials whose user attribute ``failure`` is ``failure``: one
    aggregate query (two with ``failure``) where Optuna's ``get_trials`` builds every trial."""
    t = _engine_tables(engine)
    trials, attrs = t["trials"], t["trial_user_attributes"]
    with engine.connect() as conn:
        counts = {
            getattr(state, "name", state): int(n)
            for state, n in conn.execute(
                select(trials.c.state, func.count())
                .where(trials.c.study_id == study)
                .group_by(trials.c.state)
            )
        }
        if failure is None:
            return counts
        failed = conn.execute(
            select(func.count())
            .select_from(trials.join(attrs, attrs.c.trial_id == trials.c.trial_id))
            .where(
                trials.c.study_id == study,
                trials.c.state == "FAIL",
                attrs.c.key == "failure",
                attrs.c.value_json == json.dumps(failure),
            )
        ).scalar_one()
    counts["FAIL:" + failure] = int(failed)
    return counts


def _objective(value: float | None, kind) -> float | None:
    kind = getattr(kind, "name", kind)
    return math.inf if kind == "INF_POS" else -math.inf if kind == "INF_NEG" else value


def complete_values(engine: Engine, study: int) -> list[tuple[int, int, float | None]]:
    """(trial id, number, objective 0) of the study's COMPLETE trials in number order: one query
    where Optuna's ``get_trials`` builds every trial (an infinity comes back as such)."""
    t = _engine_tables(engine)
    trials, values = t["trials"], t["trial_values"]
    with engine.connect() as conn:
        rows = conn.execute(
            select(trials.c.trial_id, trials.c.number, values.c.value, values.c.value_type)
            .select_from(
                trials.outerjoin(
                    values, (values.c.trial_id == trials.c.trial_id) & (values.c.objective == 0)
                )
            )
            .where(trials.c.study_id == study, trials.c.state == "COMPLETE")
            .order_by(trials.c.number)
        )
        return [
            (int(trial_id), int(number), _objective(value, kind))
            for trial_id, number, value, kind in rows
        ]


def trial_numbers(engine: Engine, study: int, state: str) -> list[int]:
    """The numbers of the study's trials in ``state`` (a state name), ascending."""
    trials = _engine_tables(engine)["trials"]
    with engine.connect() as conn:
        return [
            int(n)
            for (n,) in conn.execute(
                select(trials.c.number)
                .where(trials.c.study_id == study, trials.c.state == state)
                .order_by(trials.c.number)
            )
        ]


@dataclass(frozen=True)
class TrialRow:
    """One trial as the report reads it: no attributes, no intermediate values (what Optuna's
    ``get_trials`` builds for every trial, 20 intermediate values each at the paper's budget, and
    what makes it the report's costliest read).

    state: Optuna's state name; value: objective 0 (None without one; an infinity as such);
    params: name -> (internal value, Optuna's distribution JSON), for the caller to turn into
    the parameter's value with Optuna's ``json_to_distribution(...).to_external_repr``.
    """

    study_name: str
    number: int
    state: str
    value: float | None
    params: dict[str, tuple[float, str]]


def trial_rows(conn: Connection) -> list[TrialRow]:
    """Every trial of every study in the database behind ``conn``, ordered by study and number."""
    t = _tables(conn)
    studies, trials, values, params = (
        t["studies"],
        t["trials"],
        t["trial_values"],
        t["trial_params"],
    )
    names = {
        study_id: name
        for study_id, name in conn.execute(select(studies.c.study_id, studies.c.study_name))
    }
    value_of: dict[int, float | None] = {}
    for trial_id, value, kind in conn.execute(
        select(values.c.trial_id, values.c.value, values.c.value_type).where(
            values.c.objective == 0
        )
    ):
        value_of[trial_id] = _objective(value, kind)
    params_of: dict[int, dict[str, tuple[float, str]]] = {}
    for trial_id, name, value, dist in conn.execute(
        select(
            params.c.trial_id, params.c.param_name, params.c.param_value, params.c.distribution_json
        )
    ):
        params_of.setdefault(trial_id, {})[name] = (value, dist)
    rows = [
        TrialRow(
            names[study_id],
            number,
            getattr(state, "name", state),
            value_of.get(trial_id),
            params_of.get(trial_id, {}),
        )
        for trial_id, study_id, number, state in conn.execute(
            select(trials.c.trial_id, trials.c.study_id, trials.c.number, trials.c.state)
        )
    ]
    return sorted(rows, key=lambda r: (r.study_name, r.number))
