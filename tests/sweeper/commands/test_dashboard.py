"""optuna-dashboard on a sweep storage, opened the ways the README documents ("Looking at a sweep
with optuna-dashboard"): live through a read-only SQLite URI (the exact command, in a subprocess,
while a sweep writes), on a snapshot made by ``sweeper export``, and on PostgreSQL as a read-only
role. Each serves the dashboard on a loopback port and reads the studies back over its JSON API;
the dashboard's write endpoints must fail on the read-only opens and leave the storage as it was.
The sweeps train with the instant fake trainer."""

from __future__ import annotations

import collections
import contextlib
import hashlib
import json
import socket
import subprocess
import sysconfig
import threading
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path
from wsgiref.simple_server import WSGIRequestHandler, make_server

import optuna
import optuna_dashboard
import pytest
from typer.testing import CliRunner

from tests.sweeper.conftest import with_sets

DASHBOARD = Path(sysconfig.get_path("scripts")) / "optuna-dashboard"

# the tests share one sweep (module fixture): one xdist worker runs them, in order
pytestmark = pytest.mark.xdist_group("dashboard")


def sweeper(*args: str) -> None:
    """Run one ``sweeper`` command in this process with the fake trainer; it must succeed."""
    from sweeper.commands.app import app
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "train", fake_train)
        mp.setattr(runner, "capacity", fake_capacity)
        result = CliRunner().invoke(app, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output


def baseline(url: str, trials: int) -> None:
    sweeper(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            str(trials),
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """A tiny sweep in ``ROOT/data/sweeps.db``: 3 baseline trials and the 40-point outer-LR grid."""
    path = tmp_path_factory.mktemp("dashboard") / "data" / "sweeps.db"
    path.parent.mkdir()
    url = f"sqlite:///{path}"
    baseline(url, 3)
    sweeper(
        "grid", "outer-lr", "--task", "cartpole", "--freeze-at", "3", "--storage", url, "--quiet"
    )
    return path


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Quiet(WSGIRequestHandler):
    def log_message(self, *args) -> None:
        pass


@contextlib.contextmanager
def serve(storage: str):
    """``optuna_dashboard.wsgi`` on ``storage`` (a URL, opened as the dashboard's CLI opens it),
    served on a free loopback port from a thread; yields the base URL."""
    server = make_server("127.0.0.1", 0, optuna_dashboard.wsgi(storage), handler_class=_Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)


def call(base: str, path: str, method: str = "GET", body: dict | None = None) -> tuple[int, dict]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        base + path, data=data, method=method, headers={"Content-Type": "application/json"}
    )
    try:
        with urllib.request.urlopen(req, timeout=20) as r:
            raw = r.read()
            return r.status, json.loads(raw) if raw.strip() else {}
    except urllib.error.HTTPError as e:
        return e.code, {}


def dashboard_view(base: str) -> dict[str, dict[str, int]]:
    """Per study (by name, as the dashboard lists them), its trials per state, over the JSON API."""
    code, listing = call(base, "/api/studies")
    assert code == 200
    out = {}
    for s in listing["study_summaries"]:
        code, detail = call(base, f"/api/studies/{s['study_id']}")
        assert code == 200 and detail["name"] == s["study_name"]
        out[s["study_name"]] = dict(
            collections.Counter(t["state"].upper() for t in detail["trials"])
        )
    return out


def study_ids(base: str) -> dict[str, int]:
    return {
        s["study_name"]: s["study_id"] for s in call(base, "/api/studies")[1]["study_summaries"]
    }


def storage_view(url: str) -> dict[str, dict[str, int]]:
    """The same, read with Optuna directly."""
    storage = optuna.storages.RDBStorage(
        url, skip_table_creation=True, skip_compatibility_check=True
    )
    try:
        return {
            name: dict(
                collections.Counter(
                    t.state.name
                    for t in optuna.load_study(study_name=name, storage=storage).get_trials(
                        deepcopy=False
                    )
                )
            )
            for name in optuna.get_all_study_names(storage)
        }
    finally:
        storage.remove_session()
        storage.engine.dispose()


def storage_errors(caplog) -> int:
    """How many requests the dashboard logged as failed in the storage (Optuna's commit error)."""
    return sum(
        r.name.startswith("optuna_dashboard") and "raised during the commit" in r.getMessage()
        for r in caplog.records
    )


def write_refusal(url: str) -> str:
    """Why a write through a storage opened as the dashboard opens it (``RDBStorage(url,
    skip_compatibility_check=True, skip_table_creation=True)``) fails: the database's own message."""
    storage = optuna.storages.RDBStorage(
        url, skip_table_creation=True, skip_compatibility_check=True
    )
    try:
        storage.delete_study(storage.get_study_id_from_name("cartpole/baseline"))
    except optuna.exceptions.StorageInternalError as e:
        return str(e.__cause__)
    finally:
        storage.remove_session()
        storage.engine.dispose()
    raise AssertionError(f"{url}: the study was deleted")


def refused_writes(base: str, study_id: int) -> list[int]:
    """The status codes of three writes through the dashboard: delete the study, save a note on it,
    create a study."""
    return [
        call(base, f"/api/studies/{study_id}", "DELETE")[0],
        call(base, f"/api/studies/{study_id}/note", "PUT", {"version": 1, "body": "hello"})[0],
        call(base, "/api/studies", "POST", {"study_name": "new", "directions": ["maximize"]})[0],
    ]


@pytest.mark.integration
def test_sqlite_read_only_uri_serves_the_live_storage_and_refuses_every_write(sweep, caplog):
    expected = storage_view(f"sqlite:///{sweep}")
    assert set(expected) == {"cartpole/baseline", "cartpole/outer-lr"}
    assert (
        expected["cartpole/outer-lr"] == {"COMPLETE": 40}
        and expected["cartpole/baseline"]["COMPLETE"] >= 3
    )
    before = sha256(sweep)
    with serve(f"sqlite:///file:{sweep}?mode=ro&uri=true") as base:
        assert dashboard_view(base) == expected
        codes = refused_writes(base, study_ids(base)["cartpole/baseline"])
        assert all(c >= 500 for c in codes), codes
        assert storage_errors(caplog) == len(codes)
        assert dashboard_view(base) == expected
    assert "attempt to write a readonly database" in write_refusal(
        f"sqlite:///file:{sweep}?mode=ro&uri=true"
    )
    assert sha256(sweep) == before


@pytest.mark.integration
def test_snapshot_from_sweeper_export_is_what_the_dashboard_may_change(sweep, tmp_path):
    snapshot = tmp_path / "view.db"
    sweeper("export", str(snapshot), "--storage", f"sqlite:///{sweep}")
    expected = storage_view(f"sqlite:///{sweep}")
    before = sha256(sweep)
    with serve(f"sqlite:///{snapshot}") as base:
        assert dashboard_view(base) == expected
        # the snapshot is an ordinary, writable copy: the dashboard's writes land there, never in the sweep
        assert (
            call(base, f"/api/studies/{study_ids(base)['cartpole/outer-lr']}", "DELETE")[0] == 204
        )
        assert set(dashboard_view(base)) == {"cartpole/baseline"}
    assert sha256(sweep) == before and storage_view(f"sqlite:///{sweep}") == expected


@pytest.mark.integration
def test_the_documented_command_shows_a_running_sweep_live(sweep):
    """`optuna-dashboard --host 127.0.0.1 --port PORT 'sqlite:///file:data/sweeps.db?mode=ro&uri=true'`,
    run from the sweep's directory, while a sweep command extends the baseline: the sweep is not
    disturbed (it exits 0) and the dashboard shows its new trials."""
    root, url = sweep.parent.parent, f"sqlite:///{sweep}"
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    log = root / "dashboard.log"
    with open(log, "wb") as out:  # a file, not a pipe: a full pipe would stall the server
        proc = subprocess.Popen(
            [
                str(DASHBOARD),
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--quiet",
                "sqlite:///file:data/sweeps.db?mode=ro&uri=true",
            ],
            cwd=root,
            stdout=out,
            stderr=out,
        )
    try:
        deadline = time.monotonic() + 15
        while True:
            try:
                before = dashboard_view(base)
                break
            except (urllib.error.URLError, ConnectionError):
                assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
                time.sleep(0.2)
        assert before == storage_view(url)
        target = before["cartpole/baseline"]["COMPLETE"] + 3
        stop, polls = threading.Event(), []

        def poll() -> (
            None
        ):  # the browser: the study page is refreshed over and over while the sweep writes
            sid = study_ids(base)["cartpole/baseline"]
            while not stop.is_set():
                polls.append(call(base, f"/api/studies/{sid}")[0])

        poller = threading.Thread(target=poll, daemon=True)
        poller.start()
        try:
            baseline(url, target)  # asserts exit 0
        finally:
            stop.set()
            poller.join(30)
        assert polls and set(polls) == {200}, (collections.Counter(polls), log.read_text()[-2000:])
        # the dashboard caches a study's trials for 2 s (10 s past 500 trials): the new ones show up then
        deadline = time.monotonic() + 12
        while (
            dashboard_view(base)["cartpole/baseline"] != {"COMPLETE": target}
            and time.monotonic() < deadline
        ):
            time.sleep(0.5)
        assert dashboard_view(base)["cartpole/baseline"] == {"COMPLETE": target}
        assert dashboard_view(base) == storage_view(url)
    finally:
        proc.terminate()
        proc.wait(10)


def test_postgresql_read_only_role(postgres, caplog):
    # SQLAlchemy 2.1 reads a bare postgresql:// as psycopg 3; the project ships psycopg2 (README)
    url = postgres.create_database().replace("postgresql://", "postgresql+psycopg2://")
    baseline(url, 3)
    role = f"viewer_{uuid.uuid4().hex[:8]}"
    for statement in (
        f"CREATE ROLE {role} LOGIN",
        f"GRANT pg_read_all_data TO {role}",
        f"ALTER ROLE {role} SET default_transaction_read_only = on",
    ):
        postgres.sql(url, statement)
    expected = storage_view(url)
    assert expected == {"cartpole/baseline": {"COMPLETE": 3}}
    viewer = url.replace("://postgres@", f"://{role}@")
    with serve(viewer) as base:
        assert dashboard_view(base) == expected
        codes = refused_writes(base, study_ids(base)["cartpole/baseline"])
        assert all(c >= 500 for c in codes), codes
        assert storage_errors(caplog) == len(codes)
    assert "cannot execute DELETE in a read-only transaction" in write_refusal(viewer)
    assert storage_view(url) == expected
    assert postgres.sql(url, "SELECT count(*) FROM studies") == [(1,)]


def test_report_trials_frame_carries_the_parameters_and_the_freeze(sweep):
    """What the report rebuilds its studies from (analysis/importance.py): each trial's Optuna
    parameters, and on baseline trials the freeze point the grids recorded (--freeze-at 3)."""
    from analysis.importance import rebuild_baseline_studies
    from sweeper.commands.report import trials_frame
    from sweeper.state.storage import open_storage

    with open_storage(f"sqlite:///{sweep}", create=False) as st:
        frame = trials_frame(st)
    base = frame[frame["study_name"] == "cartpole/baseline"]
    grid = frame[frame["study_name"] == "cartpole/outer-lr"]
    searched = {
        "actor_lr",
        "critic_lr",
        "gamma",
        "gae_lambda",
        "clip_eps",
        "max_grad_norm",
        "reward_scale",
    }
    assert all(set(p) == searched for p in base["params"])  # the shape settings are fixed by --set
    assert set(base["freeze_at"]) == {3} and grid["freeze_at"].isna().all()
    assert all(set(p) == {"outer_lr"} for p in grid["params"])
    rebuilt = rebuild_baseline_studies(frame)["cartpole"]
    assert rebuilt.complete == (base["state"] == "COMPLETE").sum() and rebuilt.dropped == 0


def test_the_dashboard_draws_each_trials_learning_curve(sweep):
    """Issue 25: every COMPLETE trial carries its evaluations as Optuna intermediate values (the
    mean over its agents at each evaluation, keyed by env step), so the dashboard's API hands its
    learning-curve chart a curve per trial, the same as Optuna reads, and names the objective."""
    url = f"sqlite:///{sweep}"
    storage = optuna.storages.RDBStorage(
        url, skip_table_creation=True, skip_compatibility_check=True
    )
    try:
        mine = {
            t.number: t.intermediate_values
            for t in optuna.load_study(study_name="cartpole/baseline", storage=storage).get_trials()
        }
    finally:
        storage.engine.dispose()
    with serve(f"sqlite:///file:{sweep}?mode=ro&uri=true") as base:
        code, detail = call(base, f"/api/studies/{study_ids(base)['cartpole/baseline']}")
    assert (
        code == 200
        and detail["objective_names"] == ["final_return"]
        and detail["has_intermediate_values"]
    )
    complete = [t for t in detail["trials"] if t["state"].upper() == "COMPLETE"]
    assert complete and len(complete) == len(mine)
    for t in complete:
        curve = {int(v["step"]): float(v["value"]) for v in t["intermediate_values"]}
        assert len(curve) >= 2 and curve == mine[t["number"]], (t["number"], curve)
