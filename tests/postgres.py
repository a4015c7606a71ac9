"""A real PostgreSQL server for the tests, started from the machine's PostgreSQL binaries.

One server per pytest process (each xdist worker starts its own, on a free loopback port, with
its data in a fresh temporary directory, fsync off), and a fresh database per test. As root the
server runs as the ``postgres`` user, since PostgreSQL refuses to run as root.

Where no server binaries exist the tests that need one are skipped, except under CI (``CI`` set),
where they fail: ``.ci/run`` installs PostgreSQL, so there they always run.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
import uuid
from dataclasses import dataclass

from tests.unavailable import unavailable


def _bin_dir() -> str | None:
    found = shutil.which("pg_ctl")
    if found:
        return os.path.dirname(
            os.path.realpath(found)
        )  # Debian's pg_ctl on PATH is a link into the bin dir
    dirs = sorted(
        glob.glob("/usr/lib/postgresql/*/bin"),
        key=lambda d: int(d.split("/")[-2]) if d.split("/")[-2].isdigit() else 0,
    )
    return next((d for d in reversed(dirs) if os.path.exists(os.path.join(d, "pg_ctl"))), None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class PostgresServer:
    bin_dir: str
    data: str
    port: int
    as_postgres: bool

    def _cmd(self, *args: str) -> list[str]:
        return (["runuser", "-u", "postgres", "--"] if self.as_postgres else []) + list(args)

    def _run(self, *args: str) -> None:
        subprocess.run(self._cmd(*args), check=True, capture_output=True, text=True)

    def start(self) -> None:
        self._run(
            os.path.join(self.bin_dir, "initdb"),
            "-D",
            self.data,
            "-A",
            "trust",
            "-U",
            "postgres",
            "--no-sync",
        )
        self._serve()

    def _serve(self) -> None:
        opts = f"-p {self.port} -k {self.data} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=200"
        self._run(
            os.path.join(self.bin_dir, "pg_ctl"),
            "-D",
            self.data,
            "-o",
            opts,
            "-l",
            os.path.join(self.data, "log"),
            "-w",
            "start",
        )

    def stop(self) -> None:
        subprocess.run(
            self._cmd(
                os.path.join(self.bin_dir, "pg_ctl"), "-D", self.data, "-m", "immediate", "stop"
            ),
            capture_output=True,
        )

    def restart(self, down_seconds: float = 0.0) -> None:
        """Stop the server as a crash would (every connection dropped), stay down ``down_seconds``
        (connections refused meanwhile), and start it again on the same data and port."""
        self.stop()
        time.sleep(down_seconds)
        self._serve()

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{database}"

    def create_database(self) -> str:
        import psycopg2

        name = f"t_{uuid.uuid4().hex[:12]}"
        conn = psycopg2.connect(
            host="127.0.0.1", port=self.port, user="postgres", dbname="postgres"
        )
        conn.autocommit = True
        with conn.cursor() as cur:
            cur.execute(f"CREATE DATABASE {name}")
        conn.close()
        return self.url(name)

    def sql(self, database_url: str, statement: str) -> list[tuple]:
        """Run one statement as the superuser in the database of ``database_url``; returns its rows."""
        import psycopg2

        conn = psycopg2.connect(
            host="127.0.0.1", port=self.port, user="postgres", dbname=database_url.rsplit("/", 1)[1]
        )
        conn.autocommit = True
        try:
            with conn.cursor() as cur:
                cur.execute(statement)
                return cur.fetchall() if cur.description else []
        finally:
            conn.close()


def start_server() -> PostgresServer:
    """Start a server or skip (fail under CI) where PostgreSQL is not installed."""
    bin_dir = _bin_dir()
    if bin_dir is None:
        message = "PostgreSQL server binaries not found (apt-get install postgresql; .ci/run installs them)"
        unavailable(message)
    as_postgres = os.geteuid() == 0
    data = tempfile.mkdtemp(prefix="sweeper-pg-")
    if as_postgres:
        shutil.chown(data, "postgres", "postgres")
    server = PostgresServer(bin_dir, data, _free_port(), as_postgres)
    for attempt in range(3):
        try:
            server.start()
            return server
        except subprocess.CalledProcessError as e:  # a port taken meanwhile: try another
            if attempt == 2:
                raise RuntimeError(f"PostgreSQL did not start: {e.stderr or e.stdout}") from None
            server.stop()
            shutil.rmtree(data, ignore_errors=True)
            data = tempfile.mkdtemp(prefix="sweeper-pg-")
            if as_postgres:
                shutil.chown(data, "postgres", "postgres")
            server = PostgresServer(bin_dir, data, _free_port(), as_postgres)
            time.sleep(0.5)
    raise AssertionError("unreachable")
