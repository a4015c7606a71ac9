"""Shared sweep files are untrusted input: import and report are safe, atomic and honest.

Every hostile or broken file is built here, from a real export of a small sweep (fake trainer)."""

from __future__ import annotations

import json
import random
import shutil
import signal
import sqlite3
from pathlib import Path

import optuna
import pytest

import db
from analysis.report import write_report
from tests.sweeper import fake_trainer
from tests.sweeper.workers import SMOKE, finish, spawn, wait_for

# tests that use these module fixtures are left out of the fast tier (tests/conftest.py)
WHOLE_RUN_FIXTURES = {"export"}


@pytest.fixture
def fake(monkeypatch):
    from sweeper.execution import runner

    monkeypatch.setattr(runner, "train", fake_trainer.fake_train)
    monkeypatch.setattr(runner, "capacity", fake_trainer.fake_capacity)


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """A real export: a baseline of 2 trials and its 2 final seeds (fake trainer)."""
    from typer.testing import CliRunner

    from sweeper.commands.app import app
    from sweeper.execution import runner

    real, runner.train = runner.train, fake_trainer.fake_train
    try:
        where = tmp_path_factory.mktemp("export")
        url = f"sqlite:///{where / 'src.db'}"
        for args in (
            ["baseline", *SMOKE, "--trials", "2"],
            [
                "final",
                "--task",
                "cartpole",
                "--method",
                "baseline",
                "--seeds",
                "2",
                "--trials",
                "2",
            ],
            ["export", str(where / "shared.db")],
        ):
            result = CliRunner().invoke(app, [*args, "--storage", url], catch_exceptions=False)
            assert result.exit_code == 0, result.output
    finally:
        runner.train = real
    return where / "shared.db"


def _content(url: str) -> tuple:
    """What a storage holds, logically: trials per study (number, state, params) and runs."""
    try:
        storage = optuna.storages.RDBStorage(db.resolve_url(url))
        studies = sorted(
            s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)
        )
        trials = {
            n: [
                (t.number, t.state.name, json.dumps(t.params, sort_keys=True))
                for t in optuna.load_study(study_name=n, storage=storage).get_trials()
            ]
            for n in studies
        }
    except Exception:
        trials = {}
    try:
        with db.ResultsDB.open(url, create=False) as r:
            runs = (
                r.runs_frame()
                .drop(columns=["id"])
                .sort_values(["study_name", "trial_number", "seed"])
                .to_json()
            )
    except db.StorageError:
        runs = None
    return json.dumps(trials, sort_keys=True), runs


def _hostile(export: Path, tmp_path: Path, sql: str, name: str = "hostile.db") -> Path:
    path = tmp_path / name
    shutil.copyfile(export, path)
    with sqlite3.connect(path) as conn:
        conn.executescript(sql)
    return path


# --------------------------------------------------------------------------- 1. paths
def test_a_suite_with_a_path_is_refused_at_import_and_never_escapes_the_report(
    cli, export, tmp_path
):
    evil = _hostile(
        export,
        tmp_path,
        "UPDATE runs SET suite = 'gymnax/../../../../elsewhere/pwned' WHERE id = 1;",
    )
    dst = f"sqlite:///{tmp_path / 'dst.db'}"
    code, msg = cli("import", str(evil), "--storage", dst)
    assert code == 2 and "suite" in msg and "is not task cartpole's" in msg, msg
    assert not (tmp_path / "dst.db").exists()  # refused before the destination was even opened
    # and rows that reach the report some other way still cannot write outside --out
    with db.ResultsDB.open(f"sqlite:///{export}", create=False) as r:
        runs = r.runs_frame()
    runs["suite"] = "gymnax/../../../../elsewhere/pwned"
    out = tmp_path / "deep" / "rep"
    write_report(runs, None, None, out, reps=10)
    written = [
        p
        for p in tmp_path.rglob("*")
        if p.is_file() and p.suffix in (".png", ".csv", ".md", ".html")
    ]
    assert written and all(out in p.parents for p in written), written
    assert not (tmp_path / "elsewhere").exists()


# --------------------------------------------------------------------------- 2. the source is never written
@pytest.mark.parametrize("kind", ["empty", "unrelated", "export"])
def test_import_never_writes_into_its_source(cli, export, tmp_path, kind):
    src = tmp_path / f"{kind}.db"
    if kind == "empty":
        src.write_bytes(b"")
    elif kind == "unrelated":
        with sqlite3.connect(src) as conn:
            conn.execute("CREATE TABLE notes (x TEXT)")
    else:
        shutil.copyfile(export, src)
    before = src.read_bytes()
    code, msg = cli("import", str(src), "--storage", f"sqlite:///{tmp_path / 'dst.db'}")
    assert src.read_bytes() == before
    if kind == "export":
        assert code == 0, msg
    else:
        assert code == 2 and "neither Optuna's tables nor the results tables" in msg, msg


# --------------------------------------------------------------------------- 3. atomic
HOSTILE = {
    "future schema": (
        "UPDATE schema_meta SET value = '9' WHERE key = 'schema_version';",
        "newer than this code",
    ),
    "missing column": ("ALTER TABLE runs DROP COLUMN wall_seconds;", "missing columns"),
    "bad phase": (
        "PRAGMA ignore_check_constraints = ON; UPDATE runs SET phase = 'bogus' WHERE id = 3;",
        "phase",
    ),
    "bad json": (
        "UPDATE runs SET hyperparameters = '{not json' WHERE id = 2;",
        "not a JSON object",
    ),
    "bad seed": ("UPDATE runs SET seed = 'seven' WHERE id = 2;", "seed"),
    "orphan evaluation": ("INSERT INTO evaluations VALUES (999999, 5, 1.0);", "belong to no run"),
}


@pytest.mark.integration
@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_bad_file_exits_2_and_leaves_the_destination_untouched(cli, fake, export, tmp_path, case):
    dst = f"sqlite:///{tmp_path / 'dst.db'}"
    assert (
        cli(
            "baseline",
            "--task",
            "breakout",
            "--preset",
            "smoke",
            "--quiet",
            "--trials",
            "1",
            "--storage",
            dst,
        )[0]
        == 0
    )
    before = _content(dst)
    sql, expected = HOSTILE[case]
    code, msg = cli("import", str(_hostile(export, tmp_path, sql)), "--storage", dst)
    assert code == 2 and expected in msg, msg
    assert _content(dst) == before


BIG = "shared/big"  # a plain Optuna study (under a sweeper name it would be refused: test_foreign_studies.py)


@pytest.mark.integration
def test_an_import_killed_half_way_writes_nothing_and_importing_again_writes_it_all(tmp_path):
    n = 600
    big = tmp_path / "big.db"
    study = optuna.create_study(storage=f"sqlite:///{big}", study_name=BIG, direction="maximize")
    dist = {"x": optuna.distributions.FloatDistribution(0, 1)}
    study.add_trials(
        [
            optuna.trial.create_trial(params={"x": i / n}, distributions=dist, value=float(i))
            for i in range(n)
        ]
    )
    small = tmp_path / "small.db"
    optuna.create_study(storage=f"sqlite:///{small}", study_name="cartpole/other").add_trials(
        [optuna.trial.create_trial(params={"x": 0.5}, distributions=dist, value=1.0)]
    )
    dst_path = tmp_path / "dst.db"
    dst = f"sqlite:///{dst_path}"
    assert finish([spawn("import", str(small), "--storage", dst)])[0][0] == 0  # every table made
    proc = spawn("import", str(big), "--storage", dst)
    # the import's one write transaction is open while the rollback journal exists
    journal = dst_path.with_name(dst_path.name + "-journal")
    wait_for(lambda: journal.exists() and journal.stat().st_size > 0, timeout=120, every=0.005)
    proc.send_signal(signal.SIGKILL)
    finish([proc])
    assert journal.exists()  # killed inside the transaction: a hot journal is left
    assert _trials(dst, BIG) == []  # which SQLite rolls back: no study, no trial
    code, out = finish([spawn("import", str(big), "--storage", dst)])[0]
    assert code == 0, out
    ts = _trials(dst, BIG)
    assert [t.number for t in ts] == list(range(n)) and [t.value for t in ts] == [
        float(i) for i in range(n)
    ]
    code, out = finish([spawn("import", str(big), "--storage", dst)])[
        0
    ]  # a second time adds nothing
    assert code == 0 and len(_trials(dst, BIG)) == n and "0 trials added" in out


def _trial_rows(path: Path) -> int:
    """Rows in Optuna's trials table, 0 while the file or table is missing or the writer holds it."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=0)
        try:
            return con.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _trials(url: str, name: str = "cartpole/baseline") -> list:
    try:
        return optuna.load_study(study_name=name, storage=db.resolve_url(url)).get_trials()
    except (KeyError, Exception):
        return []


@pytest.mark.integration
def test_another_groups_study_of_the_same_name_is_refused(cli, fake, export, tmp_path):
    dst = f"sqlite:///{tmp_path / 'dst.db'}"
    assert (
        cli("baseline", *SMOKE, "--trials", "2", "--storage", dst)[0] == 0
    )  # your own cartpole/baseline
    before = _content(dst)
    code, msg = cli("import", str(export), "--storage", dst)
    assert (
        code == 2
        and "study cartpole/baseline in the file is not yours" in msg
        and "nothing was imported" in msg
    ), msg
    assert _content(dst) == before
    # the same study (same uuid) merges: a copy of the export, imported over the export
    other = f"sqlite:///{tmp_path / 'mine.db'}"
    assert cli("import", str(export), "--storage", other)[0] == 0
    code, msg = cli("import", str(export), "--storage", other)
    assert code == 0 and "1 already present" in msg and "runs added: 0" in msg, msg


# --------------------------------------------------------------------------- 4. names shown
def test_names_with_markup_or_escape_sequences_are_shown_safely(tmp_path, capsys, monkeypatch):
    from sweeper.show import console as progress

    monkeypatch.setattr(progress.console, "width", 250)  # no wrapping of the cells
    url = f"sqlite:///{tmp_path / 's.db'}"
    for name in ("evil[/bold]/baseline", "esc\x1b[31mred/baseline"):
        optuna.create_study(storage=url, study_name=name, direction="maximize")
    db.ResultsDB.open(url).close()
    from sweeper.commands.status import run_status

    rows = run_status(url)
    out = capsys.readouterr()
    text = out.out + out.err
    assert sorted(r["study"] for r in rows) == sorted(
        ["evil[/bold]/baseline", "esc\x1b[31mred/baseline"]
    )
    assert (
        "[/bold]" in text and "\x1b" not in text
    )  # markup shown, not interpreted; escape sequences removed


# --------------------------------------------------------------------------- 5. passwords
def test_passwords_are_never_echoed(cli, tmp_path):
    for url in ("://u:hunter2@h/db", "postgresql://u:hunter2@h:notaport/db"):
        code, msg = cli("status", "--storage", url)
        assert code == 2 and "hunter2" not in msg and "***" in msg, msg
    from sweeper.state.storage import open_storage

    with open_storage(f"sqlite:///{tmp_path / 'x.db'}") as st:
        assert "sqlite" in repr(st)
    with db.ResultsDB.open(f"sqlite:///{tmp_path / 'x.db'}") as r:
        assert "hunter2" not in repr(r)
    assert db.storage.display_url("postgresql://u:hunter2@h/db") == "postgresql://u:***@h/db"


def test_a_percent_encoded_password_key_and_a_keyword_string_password_are_masked(cli):
    # ?pass%77ord= is ?password= to SQLAlchemy: masked also where the URL does not parse
    code, msg = cli(
        "status", "--storage", "postgresql://u@h:notaport/db?pass%77ord=hunter2&sslmode=require"
    )
    assert code == 2 and "hunter2" not in msg and "***" in msg and "sslmode=require" in msg, msg
    mask = db.storage.mask_password
    assert (
        mask("postgresql://u@h/db? %50ASSWORD =hunter2") == "postgresql://u@h/db? %50ASSWORD =***"
    )
    for text in (
        "host=h password=hunter2 dbname=d",
        "host=h sslpassword = hunter2",
        "password='hun ter2' host=h",
    ):
        assert "hunter2" not in mask(text) and "ter2" not in mask(text) and "***" in mask(text), (
            mask(text)
        )


def test_a_libpq_keyword_string_as_storage_is_refused_and_creates_nothing(
    cli, fake, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    for storage in ("host=db.example.org dbname=sweeps password=hunter2", " dbname=sweeps user=me"):
        code, msg = cli("baseline", *SMOKE, "--trials", "1", "--storage", storage)
        assert code == 2 and len(msg.strip().splitlines()) == 1, msg
        assert (
            "hunter2" not in msg and "postgresql://USER@HOST/DB" in msg and "sqlite:///PATH" in msg
        ), msg
        assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- 6. export while workers run
@pytest.mark.integration
def test_export_while_a_worker_runs_is_a_consistent_snapshot(cli, tmp_path):
    url = f"sqlite:///{tmp_path / 'live.db'}"
    proc = spawn("baseline", *SMOKE, "--trials", "6", "--storage", url, FAKE_TRAIN_SECONDS=1)
    wait_for(lambda: len(_trials(url)) >= 2, timeout=120)
    code, msg = cli("export", str(tmp_path / "snap.db"), "--storage", url)
    assert code == 0, msg
    assert finish([proc])[0][0] == 0
    code, msg = cli(
        "import", str(tmp_path / "snap.db"), "--storage", f"sqlite:///{tmp_path / 'copy.db'}"
    )
    assert code == 0, msg


def test_a_killed_export_leaves_nothing_behind(cli, export, tmp_path):
    out = tmp_path / "out.db"
    stale = tmp_path / ".out.db.partial-999999999"  # a dead export's partial file
    stale.write_bytes(b"half")
    code, msg = cli("export", str(out), "--storage", f"sqlite:///{tmp_path / 'none.db'}")
    assert code == 2  # no such storage
    assert not stale.exists()
    src = f"sqlite:///{tmp_path / 'src.db'}"
    shutil.copyfile(export, tmp_path / "src.db")
    assert cli("export", str(out), "--storage", src)[0] == 0
    assert out.exists() and not list(tmp_path.glob(".out.db.partial-*"))


def test_postgresql_export_refuses_to_run_beside_busy_workers(cli, postgres, tmp_path):
    url = postgres.create_database()
    with db.ResultsDB.open(url) as r:
        leases = db.LeaseStore(r.engine)
        w = leases.register("h", 1, None, "x")
        optuna.create_study(
            storage=db.resolve_url(url), study_name="cartpole/baseline", direction="maximize"
        )
        leases.claim("cartpole/baseline", "trial", [0], w)
    code, msg = cli("export", str(tmp_path / "o.db"), "--storage", url)
    assert code == 2 and "--while-running" in msg and not (tmp_path / "o.db").exists()
    code, msg = cli("export", str(tmp_path / "o.db"), "--storage", url, "--while-running")
    assert code == 0, msg


# --------------------------------------------------------------------------- fuzz
@pytest.mark.integration
def test_fifty_corrupted_copies_exit_0_or_2_and_leave_the_destination_unchanged_or_complete(
    cli, export, tmp_path
):
    clean = f"sqlite:///{tmp_path / 'clean.db'}"
    assert cli("import", str(export), "--storage", clean)[0] == 0
    complete = _content(clean)
    empty = _content(f"sqlite:///{tmp_path / 'empty.db'}")
    data = export.read_bytes()
    rng = random.Random(0)
    outcomes = {0: 0, 2: 0}
    for i in range(50):
        bad = bytearray(data)
        kind = i % 3
        if kind == 0:  # flip bytes in a random page (the header page too, sometimes)
            page = rng.randrange(len(bad) // 4096)
            for _ in range(rng.randint(1, 40)):
                pos = page * 4096 + rng.randrange(4096)
                bad[pos] = rng.randrange(256)
        elif kind == 1:  # truncate
            del bad[rng.randrange(100, len(bad)) :]
        else:  # overwrite a run of bytes anywhere
            start = rng.randrange(len(bad) - 64)
            bad[start : start + rng.randint(1, 64)] = bytes(rng.randrange(256) for _ in range(64))[
                : len(bad[start : start + 64])
            ]
        path = tmp_path / f"bad{i}.db"
        path.write_bytes(bytes(bad))
        dst_path = tmp_path / f"dst{i}.db"
        dst = f"sqlite:///{dst_path}"
        code, msg = cli("import", str(path), "--storage", dst)  # any traceback fails the test
        assert code in (0, 2), (i, code, msg)
        outcomes[code] += 1
        if code == 2:  # unchanged: the destination (new here) holds nothing
            assert not dst_path.exists() or _content(dst) == empty, (i, msg)
            continue
        copy = (
            tmp_path / f"read{i}.db"
        )  # complete: everything the (corrupted but readable) file holds
        shutil.copyfile(path, copy)
        assert _content(dst) == _content(f"sqlite:///{copy}"), (i, msg)
    assert outcomes[2] > 0 and complete[1] is not None
