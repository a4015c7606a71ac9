"""Storage URLs, validation and engines for the results database (docs/DESIGN.md, "Storage").

Everything here fails with :class:`StorageError` and a one-line message naming what is wrong and
what is allowed, before anything is written: an existing file is read (its 16-byte header) but
never modified by a failed open.

SQLite keeps its default rollback journal (not WAL: a WAL database is three files, which makes
exporting and sharing one file fragile) and waits up to 60 s for a lock held by another
connection, e.g. Optuna's own engine on the same file.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote, unquote_plus

from sqlalchemy import Engine, create_engine, event, func, insert, inspect, select, text, update
from sqlalchemy.engine import URL, Connection, make_url
from sqlalchemy.exc import ArgumentError, DBAPIError, SQLAlchemyError
from sqlalchemy.pool import NullPool, StaticPool

from db.models import (
    EVALUATION_COLUMNS,
    EVALUATIONS_TABLE,
    RESULTS_TABLES,
    RUN_COLUMNS,
    RUNS_TABLE,
    SCHEMA_META_TABLE,
    SCHEMA_VERSION,
    V1_RUN_COLUMNS,
    Base,
    SchemaMeta,
)

ENV_VAR = "SWEEPER_STORAGE"
DEFAULT_PATH = Path("data") / "sweeps.db"
ALLOWED_SCHEMES: tuple[str, ...] = ("sqlite", "postgresql", "postgresql+psycopg2")
SQLITE_HEADER = b"SQLite format 3\x00"
SQLITE_TIMEOUT_S = 60.0
POSTGRES_CONNECT_TIMEOUT_S = 10

_ALLOWED_TEXT = (
    "sqlite:///PATH, postgresql://USER@HOST/DB (the password in ~/.pgpass, $PGPASSFILE or "
    "PGPASSWORD), postgresql+psycopg2://... or a file path"
)


class StorageError(Exception):
    """The results storage cannot be used; the message is one line saying why and what is allowed."""

    def __init__(self, message: str) -> None:
        super().__init__(mask_password(one_line(message)))


def one_line(text: object, limit: int = 400) -> str:
    """Collapse whitespace (driver messages span lines) and cut very long messages."""
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


DatabaseError = SQLAlchemyError
"""Every error the database layer (SQLAlchemy and its drivers) raises: for callers outside ``db``."""

# what drivers say when the server went away or is not taking connections yet (psycopg2 / libpq,
# SQLite's busy file); SQLSTATE classes 08 (connection exception) and 57P0x (operator intervention)
_LOST_PHRASES = (
    "server closed the connection",
    "terminating connection",
    "connection refused",
    "could not connect",
    "connection already closed",
    "connection not open",
    "eof detected",
    "the database system is starting up",
    "the database system is shutting down",
    "the database system is in recovery mode",
    "could not receive data",
    "could not send data",
    "no connection to the server",
    "database is locked",
    "connection reset by peer",
    "broken pipe",
    "connection timed out",
    # PostgreSQL restarted after a crash, replaying its log (15: "the database system is not
    # yet accepting connections", "consistent recovery state has not been yet reached")
    "not yet accepting connections",
    # SQLAlchemy's refusal to reuse a connection invalidated by a lost server inside a
    # transaction; a retry takes a new one (seen in the chaos run, through Optuna's session)
    "can't reconnect until invalid transaction is rolled back",
)
_LOST_SQLSTATES = ("57P01", "57P02", "57P03")


def connection_lost(error: BaseException) -> bool:
    """Whether ``error``, or what it was raised from, is a lost or refused database connection
    (a restart, a dropped session, a server not up yet): a wait, not bad data."""
    seen: set[int] = set()
    e: BaseException | None = error
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, DBAPIError) and e.connection_invalidated:
            return True
        code = getattr(getattr(e, "orig", e), "pgcode", None)
        if isinstance(code, str) and (code.startswith("08") or code in _LOST_SQLSTATES):
            return True
        database_error = (
            isinstance(e, (SQLAlchemyError, StorageError))
            or type(e).__name__ == "StorageInternalError"
        )
        if database_error and any(
            p in str(e).lower() for p in _LOST_PHRASES
        ):  # (Optuna's wraps the driver's)
            return True
        e = e.__cause__ or e.__context__
    return False


_FULL_PHRASES = ("database or disk is full", "no space left on device", "could not extend file")
_FULL_SQLSTATES = ("53100",)  # PostgreSQL's disk_full


def storage_full(error: BaseException) -> bool:
    """Whether ``error``, or what it was raised from, is a storage out of space (SQLite's
    SQLITE_FULL, PostgreSQL's disk_full, ENOSPC): a retry seconds later does not help, so callers
    fail at once, with what they hold kept (``sweeper.execution.jobs``)."""
    seen: set[int] = set()
    e: BaseException | None = error
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        code = getattr(getattr(e, "orig", e), "pgcode", None)
        if code in _FULL_SQLSTATES or (isinstance(e, OSError) and e.errno == errno.ENOSPC):
            return True
        if any(p in str(e).lower() for p in _FULL_PHRASES):
            return True
        e = e.__cause__ or e.__context__
    return False


def describe_error(exc: BaseException) -> str:
    """The driver's own message of a SQLAlchemy error, on one line, without the SQL and links."""
    orig = getattr(exc, "orig", None)
    text = str(orig) if orig is not None else str(exc).split("\n[SQL:")[0].split("\n(Background")[0]
    return one_line(f"{type(orig or exc).__name__}: {text}")


def resolve_url(url: str | None) -> str:
    """The storage URL to use.

    ``None`` means the ``SWEEPER_STORAGE`` environment variable when set (and non-empty), else
    ``sqlite:///<cwd>/data/sweeps.db`` (absolute; its directory is created). A plain filesystem
    path (no ``://``) becomes ``sqlite:///<absolute path>``. ``postgresql://`` becomes
    ``postgresql+psycopg2://``: SQLAlchemy 2.1 maps the bare scheme to psycopg 3, while the
    project's ``postgres`` extra installs psycopg2; pass the resolved URL to Optuna too. Other
    URLs are returned unchanged.
    """
    if url is None:
        url = os.environ.get(ENV_VAR, "").strip() or None
    if url is None:
        path = (Path.cwd() / DEFAULT_PATH).absolute()
        _make_parent(path)
        return f"sqlite:///{path}"
    url = url.strip()
    if not url:
        raise StorageError(f"empty storage URL; allowed: {_ALLOWED_TEXT}")
    if "://" not in url:
        _refuse_keyword_string(url)
        return f"sqlite:///{Path(url).expanduser().absolute()}"
    if url.startswith("postgresql://"):
        # SQLAlchemy 2.1 maps a bare postgresql:// to psycopg 3; the project ships psycopg2.
        return "postgresql+psycopg2://" + url[len("postgresql://") :]
    return url


# libpq's connection keywords: a path whose words start so (``host=... dbname=...``) is a libpq
# keyword string, which this project does not read (SQLAlchemy takes URLs)
_LIBPQ_KEYWORD = re.compile(
    r"(?:^|\s)(?:host|hostaddr|port|dbname|user|password|passfile|service|sslmode|sslpassword|sslcert|sslkey|"
    r"sslrootcert|connect_timeout|options|application_name|target_session_attrs|channel_binding|gssencmode|"
    r"require_auth|client_encoding)\s*=",
    re.IGNORECASE,
)


def _refuse_keyword_string(url: str) -> None:
    """Refuse a libpq keyword string (``host=H dbname=D password=P``) given as a storage: it would
    be taken as an SQLite file name, printed and created. Raises StorageError (password masked)."""
    if _LIBPQ_KEYWORD.search(url):
        raise StorageError(
            f"{mask_password(url)!r} is a libpq keyword string, not a storage; give a URL such as "
            "postgresql://USER@HOST/DB (the password in ~/.pgpass, $PGPASSFILE or PGPASSWORD) or sqlite:///PATH"
        )


# ``://user:PASSWORD@host``: the password runs to the last ``@`` before the host, so one with an
# unescaped ``@`` (which URL parsers split at its first ``@``) is masked whole
_USERINFO_SECRET = re.compile(
    r"(?P<head>://[^:/@?#\s]*:)(?P<secret>[^/?#\s]*)(?=@[^@/?#\s]*(?:[/?#\s:]|$))"
)
# a query parameter (``?key=value``, ``&key=value``): its value is masked where the key, decoded
# as SQLAlchemy decodes it (``pass%77ord``, spaces around it), is a password key
_QUERY_PARAM = re.compile(r"(?P<head>[?&](?P<key>[^=&#?]*)=\s*)(?P<secret>[^&#\s]*)")
_PASSWORD_KEYS = ("password", "sslpassword")
# libpq's keyword strings: ``password=VALUE`` (or ``sslpassword``, spaces around ``=``) as a word,
# the value quoted (``'...'``, backslash escapes) or running to the next unescaped space
_KEYWORD_SECRET = re.compile(
    r"(?P<head>(?<![^\s'\"])(?:ssl)?password\s*=\s*)(?P<secret>'(?:\\.|[^'\\])*'?|(?:\\.|\S)*)",
    re.IGNORECASE,
)
_ENV_SECRETS = ("PGPASSWORD",)  # libpq's password variable: its value is masked wherever it appears


def _mask_query_password(match: re.Match[str]) -> str:
    """One query parameter, its value masked if its key is a password key however it is spelled."""
    key = unquote_plus(match.group("key")).strip().lower()
    return match.group("head") + "***" if key in _PASSWORD_KEYS else match.group(0)


def mask_password(text: str) -> str:
    """``text`` with every secret in it masked: the password of anything URL-like
    (``://user:PASSWORD@``, however many ``@`` it holds), ``?password=`` and ``?sslpassword=``
    query values (also percent-encoded, ``?pass%77ord=``), ``password=`` in libpq keyword strings
    (``host=H password=P``), and the value of ``PGPASSWORD`` where that is set."""
    out = _USERINFO_SECRET.sub(lambda m: m.group("head") + "***", str(text))
    out = _QUERY_PARAM.sub(_mask_query_password, out)
    out = _KEYWORD_SECRET.sub(lambda m: m.group("head") + "***", out)
    for name in _ENV_SECRETS:
        secret = os.environ.get(name, "")
        if len(secret) >= 3:
            out = out.replace(secret, "***")
    return out


def parse_url(url: str) -> URL:
    """Parse and check the scheme; raises StorageError for anything but the allowed schemes.

    A URL that does not parse (or has a port that is not a number) is echoed with its password
    masked."""
    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError) as exc:
        why = "its port is not a number" if isinstance(exc, ValueError) else "it does not parse"
        raise StorageError(
            f"{mask_password(url)!r} is not a database URL ({why}); allowed: {_ALLOWED_TEXT}"
        ) from None
    if parsed.host and "@" in parsed.host:
        raise StorageError(
            f"{mask_password(url)!r}: its password holds an unescaped '@' (the host would be read from "
            "inside it); percent-encode it as %40, or keep the password in a pgpass file (PGPASSFILE, ~/.pgpass)"
        )
    if parsed.drivername not in ALLOWED_SCHEMES:
        raise StorageError(
            f"unsupported storage URL scheme {parsed.drivername!r} in {display_url(parsed)}; "
            f"allowed schemes: {', '.join(ALLOWED_SCHEMES)}"
        )
    return parsed


def display_url(url: URL | str) -> str:
    """The URL with any password masked, for messages and reprs."""
    if isinstance(url, str):
        text_url = url
        try:
            url = make_url(text_url)
        except (ArgumentError, ValueError):
            return mask_password(text_url)
    return mask_password(url.render_as_string(hide_password=False))


def storage_identity(url: str) -> str:
    """Which database ``url`` names, however it is written: an SQLite file's real path (relative
    paths made absolute, links resolved), or a server's user, host, port and database (no
    password, no options). For keeping things per storage, e.g. pending results."""
    parsed = parse_url(url)
    path = sqlite_path(parsed)
    if path is not None:
        return f"sqlite:{os.path.realpath(path)}"
    if parsed.drivername == "sqlite":
        return "sqlite:memory"
    return f"{parsed.get_backend_name()}://{parsed.username or ''}@{parsed.host or ''}:{parsed.port or ''}/{parsed.database or ''}"


def is_memory(parsed: URL) -> bool:
    return parsed.drivername == "sqlite" and parsed.database in (None, "", ":memory:")


def sqlite_path(parsed: URL) -> Path | None:
    """The absolute file path of an SQLite URL (None for in-memory or non-SQLite URLs)."""
    if parsed.drivername != "sqlite" or is_memory(parsed):
        return None
    return Path(parsed.database).expanduser().absolute()  # type: ignore[arg-type]


def _make_parent(path: Path) -> None:
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StorageError(
            f"cannot create directory {parent} for the database {path.name}: {exc.strerror or exc}; "
            "use a path in a writable directory"
        ) from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise StorageError(
            f"directory {parent} is not writable; use a path in a writable directory"
        )


def check_sqlite_file(path: Path, *, create: bool, readonly: bool = False) -> bool:
    """Validate an SQLite database path without modifying anything; True if it already exists.

    An existing file must start with the SQLite header (an empty file counts as a new database).
    A missing file is an error unless ``create``, in which case its directory is created.
    """
    if path.is_dir():
        raise StorageError(f"{path} is a directory, not an SQLite database file; give a file path")
    if path.exists():
        try:
            with path.open("rb") as fh:
                header = fh.read(len(SQLITE_HEADER))
        except OSError as exc:
            raise StorageError(f"cannot read {path}: {exc.strerror or exc}") from None
        if header and header != SQLITE_HEADER:
            raise StorageError(
                f"{path} exists but is not an SQLite database (its header is not 'SQLite format 3'); "
                "give an SQLite file or a new path"
            )
        if not readonly and not os.access(path, os.W_OK):
            raise StorageError(f"{path} is not writable; give a writable SQLite file or a new path")
        return True
    if not create:
        raise StorageError(
            f"{path} does not exist; give an existing results database (or create it)"
        )
    _make_parent(path)
    return False


IMMEDIATE = "sweeper_immediate"
"""Execution option: an SQLite transaction that takes the write lock at BEGIN (``writing``)."""


def _sqlite_transactions(engine: Engine) -> None:
    """Foreign keys on, and real transactions: pysqlite by itself emits no BEGIN before a SELECT or
    DDL, so a schema change or a read-then-write would not be atomic. SQLAlchemy's documented
    recipe: let SQLAlchemy emit BEGIN (IMMEDIATE where the ``IMMEDIATE`` option is set, so a
    transaction that reads before it writes never fails to upgrade its lock)."""

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Connection) -> None:
        conn.exec_driver_sql(
            "BEGIN IMMEDIATE" if conn.get_execution_options().get(IMMEDIATE) else "BEGIN"
        )


def writing(engine: Engine) -> Engine:
    """``engine`` for write transactions: on SQLite they BEGIN IMMEDIATE (nothing elsewhere)."""
    return (
        engine.execution_options(**{IMMEDIATE: True}) if engine.dialect.name == "sqlite" else engine
    )


def create_results_engine(url: str, *, create: bool, readonly: bool = False) -> Engine:
    """An engine for ``url`` after validating it (no schema work, nothing written yet).

    ``readonly`` (SQLite only) opens the file with ``mode=ro``: it can then never be modified.
    """
    parsed = parse_url(url)
    if parsed.drivername == "sqlite":
        if parsed.query:
            raise StorageError(
                f"SQLite URL options ({', '.join(parsed.query)}) are not supported in {display_url(url)}; "
                "use sqlite:///PATH"
            )
        if is_memory(parsed):
            if not create:
                raise StorageError(
                    "an in-memory SQLite database (sqlite://) is always new and empty; give a file: sqlite:///PATH"
                )
            engine = create_engine(
                "sqlite://", poolclass=StaticPool, connect_args={"check_same_thread": False}
            )
        else:
            path = sqlite_path(parsed)
            assert path is not None
            check_sqlite_file(path, create=create, readonly=readonly)
            if readonly:
                uri = f"file:{quote(str(path))}?mode=ro"
                engine = create_engine(
                    "sqlite://",
                    poolclass=NullPool,
                    creator=lambda: sqlite3.connect(
                        uri, uri=True, timeout=SQLITE_TIMEOUT_S, check_same_thread=False
                    ),
                )
            else:
                engine = create_engine(
                    URL.create("sqlite", database=str(path)),
                    connect_args={"timeout": SQLITE_TIMEOUT_S, "check_same_thread": False},
                )
        _sqlite_transactions(engine)
        return engine
    if readonly:
        raise StorageError(f"read-only opening is for SQLite files only, not {display_url(parsed)}")
    if parsed.drivername == "postgresql":
        parsed = parsed.set(drivername="postgresql+psycopg2")
    try:
        return create_engine(
            parsed,
            pool_pre_ping=True,
            connect_args={"connect_timeout": POSTGRES_CONNECT_TIMEOUT_S},
        )
    except ImportError as exc:
        raise StorageError(
            f"PostgreSQL storage {display_url(parsed)} needs the psycopg2 driver ({exc}); "
            "install it with pip install 'outer-ppo-sweeper[postgres]' or use sqlite:///PATH"
        ) from None


def engine_label(engine: Engine) -> str:
    """How to name an engine's database in messages: the file path or the masked URL."""
    url = engine.url
    if url.drivername.startswith("sqlite"):
        return url.database or "in-memory SQLite database"
    return display_url(url)


def has_runs_table(engine: Engine) -> bool:
    """True if the database has a ``runs`` table (False for, e.g., a plain Optuna storage)."""
    try:
        with engine.connect() as conn:
            return inspect(conn).has_table(RUNS_TABLE)
    except SQLAlchemyError as exc:
        raise StorageError(f"cannot read {engine_label(engine)}: {describe_error(exc)}") from None


def _check_version(conn: Connection, label: str) -> str | None:
    value = conn.execute(
        select(SchemaMeta.value).where(SchemaMeta.key == "schema_version")
    ).scalar()
    if value is None:
        return None
    try:
        found = int(value)
    except ValueError:
        raise StorageError(
            f"{label} records results schema_version {value!r}, not a number; "
            f"this code supports version {SCHEMA_VERSION}"
        ) from None
    if found > int(SCHEMA_VERSION):
        raise StorageError(
            f"{label} has results schema_version {found}, newer than this code supports "
            f"({SCHEMA_VERSION}); upgrade outer-ppo-sweeper to read it"
        )
    return value


def run_columns(conn: Connection) -> tuple[str, ...]:
    """The columns of ``runs`` this database has: RUN_COLUMNS, less those a version-1 table lacks."""
    found = {c["name"] for c in inspect(conn).get_columns(RUNS_TABLE)}
    return tuple(c for c in RUN_COLUMNS if c in found)


def _check_columns(conn: Connection, tables: set[str], label: str) -> None:
    insp = inspect(conn)
    for table, expected in ((RUNS_TABLE, V1_RUN_COLUMNS), (EVALUATIONS_TABLE, EVALUATION_COLUMNS)):
        if table not in tables:
            continue
        found = {c["name"] for c in insp.get_columns(table)}
        missing = [c for c in expected if c not in found]
        if missing:
            raise StorageError(
                f"{label} has a table {table!r} that is not a results table (missing columns "
                f"{', '.join(missing)}); use another database file or URL"
            )


SCHEMA_LOCK_KEY = 0x5357_4545_5045_52  # "SWEEPER": the PostgreSQL advisory lock of schema work


@contextlib.contextmanager
def schema_lock(engine: Engine) -> Iterator[None]:
    """Serialise schema creation across processes: a PostgreSQL advisory lock (nothing on SQLite,
    where creation is retried instead, and where sweep commands hold a file lock)."""
    if engine.dialect.name != "postgresql":
        yield
        return
    with engine.connect() as conn:
        conn.execute(select(func.pg_advisory_lock(SCHEMA_LOCK_KEY)))
        conn.commit()
        try:
            yield
        finally:
            conn.execute(select(func.pg_advisory_unlock(SCHEMA_LOCK_KEY)))
            conn.commit()


def prepare_schema(engine: Engine, *, create: bool) -> None:
    """Check the results tables and schema version; create what is missing if ``create``.

    Without ``create`` nothing is written and missing results tables are an error. With it, a
    version-1 database is upgraded (``_upgrade``). Creation runs under :func:`schema_lock` and is
    retried, so that workers starting together on a new database do not trip over each other's
    ``CREATE TABLE``.
    """
    label = engine_label(engine)
    attempts = 6
    for attempt in range(attempts):
        connected = False
        try:
            with contextlib.ExitStack() as stack:
                if create:
                    stack.enter_context(schema_lock(engine))
                conn = stack.enter_context((writing(engine) if create else engine).begin())
                connected = True
                _prepare(conn, label, create=create)
            return
        except StorageError:
            raise
        except SQLAlchemyError as exc:
            # Not connecting (unreachable server, unopenable file) is final; a failed CREATE may
            # be a race with another worker creating the same tables: look again.
            if not connected or attempt == attempts - 1:
                raise StorageError(
                    f"cannot open results database {label}: {describe_error(exc)}"
                ) from None
            time.sleep(0.2 * (attempt + 1))


def _upgrade(conn: Connection, version: str | None, label: str) -> None:
    """Bring a version-1 results schema to this code's version, in the caller's transaction.

    Adds ``runs.diverged_step`` and the unique keys of sweep and final rows (the new tables come
    from ``create_all``). Rows that break a unique key (the same seed stored twice for one trial or
    one study's finals, which version 1 did not prevent) make the upgrade fail, writing nothing.
    """
    if "diverged_step" not in run_columns(conn):
        conn.execute(text(f"ALTER TABLE {RUNS_TABLE} ADD COLUMN diverged_step BIGINT"))
    try:
        with conn.begin_nested():
            for index in Base.metadata.tables[RUNS_TABLE].indexes:
                if index.unique:
                    index.create(conn, checkfirst=True)
    except SQLAlchemyError as exc:
        raise StorageError(
            f"{label} (results schema version {version or 1}) cannot be upgraded to version {SCHEMA_VERSION}: "
            f"some seeds are stored twice for one trial or one study's finals ({describe_error(exc)}); "
            "remove the duplicate rows or use a new storage"
        ) from None
    if version is None:
        conn.execute(insert(SchemaMeta).values(key="schema_version", value=SCHEMA_VERSION))
    else:
        conn.execute(
            update(SchemaMeta)
            .where(SchemaMeta.key == "schema_version")
            .values(value=SCHEMA_VERSION)
        )


def _prepare(conn: Connection, label: str, *, create: bool) -> None:
    tables = set(inspect(conn).get_table_names())
    version = _check_version(conn, label) if SCHEMA_META_TABLE in tables else None
    _check_columns(conn, tables, label)
    missing = [t for t in RESULTS_TABLES if t not in tables]
    if not create:
        needed = [t for t in (RUNS_TABLE, EVALUATIONS_TABLE) if t in missing]
        if needed:
            raise StorageError(
                f"{label} has no results tables ({', '.join(needed)}) yet; a sweep command "
                "(`sweeper baseline`, `sweeper pipeline`, `sweeper train`) creates them"
            )
        return
    had_runs = RUNS_TABLE in tables
    if missing:
        Base.metadata.create_all(conn, checkfirst=True)
    if had_runs and version != SCHEMA_VERSION:
        _upgrade(conn, version, label)
    elif version is None:
        conn.execute(insert(SchemaMeta).values(key="schema_version", value=SCHEMA_VERSION))
