"""Coordination tables: workers (owners with a heartbeat) and leases (claims on sweep work).

Exactly-once rests on three statements, each one transaction:

* :meth:`LeaseStore.claim` inserts lease rows; the primary key (study, kind, item) lets one
  worker have an item, whoever else tries at the same moment.
* :meth:`LeaseStore.commit` marks the worker's running leases 'done' and inserts their result rows
  together, only if every lease is still the worker's (a reclaimed lease writes nothing).
* :meth:`LeaseStore.reclaim` deletes the running leases of a dead owner, so a later claim can
  take the item again; a done lease is never deleted, so a stored item is never evaluated again.

All times are seconds since the epoch on the database server's clock (:class:`server_epoch`), so
machines with skewed clocks agree on how old a heartbeat is.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import threading
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Engine, Float, and_, delete, func, insert, select, update
from sqlalchemy.exc import IntegrityError, SQLAlchemyError
from sqlalchemy.ext.compiler import compiles
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.sql.functions import FunctionElement

from db.models import LEASE_KINDS, Lease, Worker
from db.results import RunRecord, chunks, insert_runs, rowcount
from db.storage import StorageError, describe_error, engine_label, writing


class server_epoch(FunctionElement[float]):
    """Seconds since the epoch on the database server's clock, as a float (millisecond or better)."""

    type = Float()
    inherit_cache = True


@compiles(server_epoch, "postgresql")
def _pg_epoch(element: server_epoch, compiler: Any, **kw: Any) -> str:
    return (
        "EXTRACT(EPOCH FROM clock_timestamp())"  # the wall clock now, not the transaction's start
    )


@compiles(server_epoch, "sqlite")
def _sqlite_epoch(element: server_epoch, compiler: Any, **kw: Any) -> str:
    return "((julianday('now') - 2440587.5) * 86400.0)"


LeaseKey = tuple[str, str, int]
"""(study_name, kind, item): what one lease is on."""


@dataclass(frozen=True)
class WorkerRow:
    """A worker as stored: identity, liveness facts (server clock) and whether it stopped cleanly."""

    id: str
    host: str
    pid: int
    started: int | None
    command: str
    heartbeat: float
    stopped: bool


@dataclass(frozen=True)
class LeaseRow:
    study_name: str
    kind: str
    item: int
    owner: str
    state: str  # 'running' | 'done'
    trial_number: int | None


def _check_kind(kind: str) -> str:
    if kind not in LEASE_KINDS:
        raise ValueError(f"lease kind {kind!r} is not allowed; allowed: {', '.join(LEASE_KINDS)}")
    return kind


_local_locks: dict[tuple[str, str], threading.RLock] = {}
_local_guard = threading.Lock()
_held = threading.local()  # .depth: the PostgreSQL study locks this thread holds


def holding_server_lock() -> bool:
    """Whether this thread holds a PostgreSQL study lock. Such a lock lives on its connection: a
    restart or a dropped session ends it without a word, so a section under it must not wait an
    outage out and go on (another worker may hold the lock by then); it must fail, and be run
    again from the top, under the lock taken anew (``sweeper.state.outage.outlast``)."""
    return getattr(_held, "depth", 0) > 0


class LeaseStore:
    """Workers and leases in the results database (shares the ResultsDB's engine)."""

    def __init__(self, engine: Engine) -> None:
        self._engine = engine
        self._read = sessionmaker(engine)
        self._write = sessionmaker(writing(engine))

    @property
    def label(self) -> str:
        return engine_label(self._engine)

    def _run(self, what: str, fn: Any, write: bool = True) -> Any:
        try:
            with (self._write if write else self._read).begin() as session:
                return fn(session)
        except SQLAlchemyError as exc:
            raise StorageError(f"could not {what} in {self.label}: {describe_error(exc)}") from None

    # -- clock and locks ---------------------------------------------------------------------

    def now(self) -> float:
        """The database server's clock (seconds since the epoch)."""
        return float(
            self._run(
                "read the server clock",
                lambda s: s.execute(select(server_epoch())).scalar_one(),
                False,
            )
        )

    @contextlib.contextmanager
    def study_lock(self, study_name: str) -> Iterator[None]:
        """Serialise a section across every worker of ``study_name``.

        PostgreSQL: a transaction-level advisory lock held on a connection of its own (other
        connections keep writing). SQLite: a lock of this process, since sweep commands hold the
        database file exclusively (``sweeper.state.leases.sqlite_file_lock``).
        """
        if self._engine.dialect.name != "postgresql":
            key = (str(self._engine.url), study_name)
            with _local_guard:
                lock = _local_locks.setdefault(key, threading.RLock())
            with lock:
                yield
            return
        with self._advisory_locks([study_name], f"study {study_name!r}"):
            yield

    @contextlib.contextmanager
    def study_locks(self, study_names: Iterable[str]) -> Iterator[None]:
        """``study_lock`` of every study of ``study_names`` at once (an import's whole plan and
        write), taken in sorted order; on PostgreSQL all on one connection, whatever their number.
        A sweep holds one study's lock at a time, so the sorted order cannot deadlock with it."""
        names = sorted(set(study_names))
        if self._engine.dialect.name != "postgresql":
            with contextlib.ExitStack() as stack:
                for name in names:
                    stack.enter_context(self.study_lock(name))
                yield
            return
        with self._advisory_locks(names, f"{len(names)} studies"):
            yield

    @contextlib.contextmanager
    def _advisory_locks(self, names: Sequence[str], what: str) -> Iterator[None]:
        """PostgreSQL: a transaction-level advisory lock per name of ``names``, in that order, held
        on one connection of its own until the block ends; StorageError naming ``what`` if they
        cannot be taken (the connection is closed then too)."""
        conn = None
        try:
            conn = self._engine.connect()
            trans = conn.begin()
            for name in names:
                conn.execute(select(func.pg_advisory_xact_lock(func.hashtextextended(name, 0))))
        except SQLAlchemyError as exc:
            if conn is not None:
                with contextlib.suppress(SQLAlchemyError):
                    conn.close()
            raise StorageError(
                f"could not lock {what} in {self.label}: {describe_error(exc)}"
            ) from None
        _held.depth = getattr(_held, "depth", 0) + 1
        try:
            yield
        finally:
            _held.depth -= 1
            with contextlib.suppress(SQLAlchemyError):
                trans.rollback()
            with contextlib.suppress(SQLAlchemyError):
                conn.close()

    # -- workers -----------------------------------------------------------------------------

    def register(self, host: str, pid: int, started: int | None, command: str) -> str:
        """Record a new worker; returns its id."""
        worker_id = uuid.uuid4().hex

        def fn(s: Session) -> None:
            now = s.execute(select(server_epoch())).scalar_one()
            s.execute(
                insert(Worker).values(
                    id=worker_id,
                    host=host,
                    pid=pid,
                    started=started,
                    command=command[:500],
                    created_at=now,
                    heartbeat=now,
                    stopped=False,
                )
            )

        self._run("register a worker", fn)
        return worker_id

    def heartbeat(self, worker_id: str) -> None:
        self._run(
            "write a heartbeat",
            lambda s: s.execute(
                update(Worker).where(Worker.id == worker_id).values(heartbeat=server_epoch())
            ),
        )

    def stop(self, worker_id: str) -> None:
        """Mark a worker stopped (its running leases, if any are left, are free to reclaim)."""
        self._run(
            "stop a worker",
            lambda s: s.execute(update(Worker).where(Worker.id == worker_id).values(stopped=True)),
        )

    def workers(self, ids: Iterable[str]) -> dict[str, WorkerRow]:
        wanted = sorted(set(ids))

        def fn(s: Session) -> dict[str, WorkerRow]:
            out = {}
            for chunk in chunks(wanted):
                for r in s.execute(select(Worker).where(Worker.id.in_(chunk))).scalars():
                    out[r.id] = WorkerRow(
                        r.id, r.host, r.pid, r.started, r.command, r.heartbeat, r.stopped
                    )
            return out

        return self._run("read workers", fn, False)

    # -- leases ------------------------------------------------------------------------------

    def leases(self, study_name: str, kind: str) -> list[LeaseRow]:
        _check_kind(kind)

        def fn(s: Session) -> list[LeaseRow]:
            stmt = (
                select(Lease)
                .where(Lease.study_name == study_name, Lease.kind == kind)
                .order_by(Lease.item)
            )
            return [
                LeaseRow(r.study_name, r.kind, r.item, r.owner, r.state, r.trial_number)
                for r in s.execute(stmt).scalars()
            ]

        return self._run("read leases", fn, False)

    def done_hosts(self) -> list[tuple[str, str, str | None, int]]:
        """Who did the finished work: ``(study_name, kind, host, done leases)`` per study, kind and
        host of the owning worker; host is None where the owner is no recorded worker (work adopted
        from an older version or an import)."""

        def fn(s: Session) -> list[tuple[str, str, str | None, int]]:
            stmt = (
                select(Lease.study_name, Lease.kind, Worker.host, func.count())
                .select_from(Lease)
                .outerjoin(Worker, Worker.id == Lease.owner)
                .where(Lease.state == "done")
                .group_by(Lease.study_name, Lease.kind, Worker.host)
            )
            return sorted(
                ((r[0], r[1], r[2], int(r[3])) for r in s.execute(stmt)),
                key=lambda r: (r[0], r[1], r[2] or ""),
            )

        return self._run("read who did the work", fn, False)

    def claim(
        self,
        study_name: str,
        kind: str,
        items: Sequence[int],
        owner: str,
        trial_numbers: Mapping[int, int] | None = None,
    ) -> list[int]:
        """Claim ``items`` for ``owner``; returns those it got (others hold the rest), in order.
        ``trial_numbers``: item -> the trial it is, where known already (else ``set_trial_numbers``).

        Each item is its own insert under a savepoint: a key that exists already, whoever made it
        and whenever, only skips that item.
        """
        _check_kind(kind)
        numbers = dict(trial_numbers or {})

        def fn(s: Session) -> list[int]:
            now = s.execute(select(server_epoch())).scalar_one()
            got = []
            for item in items:
                try:
                    with s.begin_nested():
                        s.execute(
                            insert(Lease).values(
                                study_name=study_name,
                                kind=kind,
                                item=int(item),
                                owner=owner,
                                state="running",
                                claimed_at=now,
                                trial_number=numbers.get(int(item)),
                            )
                        )
                    got.append(int(item))
                except IntegrityError:
                    pass
            return got

        return self._run("claim work", fn)

    def set_trial_number(
        self, study_name: str, kind: str, item: int, owner: str, number: int
    ) -> None:
        self.set_trial_numbers(study_name, kind, {item: number}, owner)

    def set_trial_numbers(
        self, study_name: str, kind: str, numbers: Mapping[int, int], owner: str
    ) -> None:
        """Record the trial of each of ``owner``'s leases ``numbers`` (item -> trial number), in one transaction."""
        _check_kind(kind)

        def fn(s: Session) -> None:
            for item, number in numbers.items():
                s.execute(
                    update(Lease)
                    .where(
                        Lease.study_name == study_name,
                        Lease.kind == kind,
                        Lease.item == int(item),
                        Lease.owner == owner,
                    )
                    .values(trial_number=int(number))
                )

        self._run("record leases' trials", fn)

    def adopt_done(self, study_name: str, kind: str, items: dict[int, int | None]) -> int:
        """Record items evaluated without a lease (older versions, imports) as done; returns how many."""
        _check_kind(kind)

        def fn(s: Session) -> int:
            now = s.execute(select(server_epoch())).scalar_one()
            added = 0
            for item, number in sorted(items.items()):
                try:
                    with s.begin_nested():
                        s.execute(
                            insert(Lease).values(
                                study_name=study_name,
                                kind=kind,
                                item=int(item),
                                owner="adopted",
                                state="done",
                                trial_number=number,
                                claimed_at=now,
                            )
                        )
                    added += 1
                except IntegrityError:
                    pass
            return added

        return self._run("adopt finished work", fn)

    def release(self, keys: Sequence[LeaseKey], owner: str) -> list[LeaseRow]:
        """Delete ``owner``'s running leases on ``keys`` (interrupted or failed work); returns them."""
        return self._delete_running(keys, owner, "release leases")

    def reclaim(self, study_name: str, kind: str, owner: str) -> list[LeaseRow]:
        """Delete every running lease of the (dead) ``owner`` in this study; returns what it freed.

        Concurrent reclaimers of the same owner each get the leases they deleted, never the same one.
        """
        mine = [
            (r.study_name, r.kind, r.item)
            for r in self.leases(study_name, kind)
            if r.owner == owner and r.state == "running"
        ]
        return self._delete_running(mine, owner, "reclaim leases")

    def transfer(self, keys: Sequence[LeaseKey], old_owner: str, new_owner: str) -> bool:
        """Give ``old_owner``'s running leases on ``keys`` to ``new_owner``: all of them, or none
        (False) when any is no longer ``old_owner``'s."""
        try:
            with self._write.begin() as s:
                moved = sum(
                    rowcount(
                        s.execute(
                            update(Lease)
                            .where(_key(k), Lease.owner == old_owner, Lease.state == "running")
                            .values(owner=new_owner)
                        )
                    )
                    for k in keys
                )
                if moved != len(set(keys)):
                    raise _NotYours()
            return True
        except _NotYours:
            return False
        except SQLAlchemyError as exc:
            raise StorageError(
                f"could not take over leases in {self.label}: {describe_error(exc)}"
            ) from None

    def _delete_running(self, keys: Sequence[LeaseKey], owner: str, what: str) -> list[LeaseRow]:
        def fn(s: Session) -> list[LeaseRow]:
            freed = []
            for k in sorted(set(keys)):
                cond = (_key(k), Lease.owner == owner, Lease.state == "running")
                row = s.execute(select(Lease).where(*cond).with_for_update()).scalar_one_or_none()
                if row is not None and rowcount(s.execute(delete(Lease).where(*cond))):
                    freed.append(
                        LeaseRow(
                            row.study_name,
                            row.kind,
                            row.item,
                            row.owner,
                            row.state,
                            row.trial_number,
                        )
                    )
            return freed

        return self._run(what, fn)

    def commit(self, keys: Sequence[LeaseKey], owner: str, records: Sequence[RunRecord]) -> bool:
        """Store ``records`` and mark ``owner``'s leases on ``keys`` done, in one transaction.

        Returns False, writing nothing, when any of the leases is no longer ``owner``'s running
        lease (it was reclaimed after its owner was taken for dead). Raises StorageError when the
        database refuses the write (then nothing is written either).
        """
        wanted = sorted(set(keys))
        now = dt.datetime.now(dt.UTC)
        try:
            with self._write.begin() as s:
                changed = sum(
                    rowcount(
                        s.execute(
                            update(Lease)
                            .where(
                                Lease.study_name == study_name,
                                Lease.kind == _check_kind(kind),
                                Lease.item.in_(part),
                                Lease.owner == owner,
                                Lease.state == "running",
                            )
                            .values(state="done")
                        )
                    )
                    for (study_name, kind), items in _by_study(wanted).items()
                    for part in chunks(items)
                )
                if changed != len(wanted):
                    raise _NotYours()
                insert_runs(s, [r.row(now) for r in records], [r.evaluations for r in records])
            return True
        except _NotYours:
            return False
        except SQLAlchemyError as exc:
            raise StorageError(
                f"could not store {len(records)} runs in {self.label} (nothing written): {describe_error(exc)}"
            ) from None


def _by_study(keys: Sequence[LeaseKey]) -> dict[tuple[str, str], list[int]]:
    """Lease keys grouped by (study, kind), for one statement per group (a chunk of finals is 64 keys)."""
    groups: dict[tuple[str, str], list[int]] = {}
    for study_name, kind, item in keys:
        groups.setdefault((study_name, kind), []).append(int(item))
    return groups


def _key(key: LeaseKey) -> Any:
    study_name, kind, item = key
    return and_(
        Lease.study_name == study_name, Lease.kind == _check_kind(kind), Lease.item == int(item)
    )


class _NotYours(Exception):
    """Raised inside :meth:`LeaseStore.commit` to roll back when a lease was reclaimed."""
