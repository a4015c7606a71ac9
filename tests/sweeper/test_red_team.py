"""The red-team findings, one test each: what an attack did before its fix, and what must hold now.

Instant fake trainer (``tests/sweeper/fake_trainer.py``), on SQLite and on a real PostgreSQL where
the finding is about concurrent commands or the server.
"""

from __future__ import annotations

import atexit
import contextlib
import pathlib
import shutil
import tempfile
import time

import optuna
import pytest

import db
from db.results import canonical_json
from studies import search_space as S
from tests.sweeper.workers import SMOKE, finish, rows, run, spawn
from tests.unavailable import unavailable

BASELINE = "cartpole/baseline"


@pytest.fixture
def pg(postgres):
    return postgres.create_database()


def best_of(url: str, n: int) -> int:
    done = [
        t
        for t in optuna.load_study(study_name=BASELINE, storage=db.resolve_url(url)).get_trials()
        if t.value is not None
    ]
    first = sorted(done, key=lambda t: t.number)[:n]
    return max(first, key=lambda t: t.value).number


# ----------------------------------------------------------------------------- H-1


def test_two_finals_with_different_choices_never_mix_configurations(pg):
    """Two ``final`` commands whose --trials choose different baseline trials, the second started
    inside the first's capacity measurement: one trains, the other is refused, and every final
    agent has the configuration the record names. A top-up with the other choice is refused."""
    code, out = run("baseline", *SMOKE, "--trials", "20", "--storage", pg)
    assert code == 0, out
    # a choice from the trials before the best of all 20, so that the two choices differ (the fake
    # trainer's values hash the configuration: which trial is best moves with every default)
    few = best_of(pg, 20)
    assert few >= 1 and best_of(pg, few) != best_of(pg, 20)
    final = [
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--seeds",
        "8",
        "--storage",
        pg,
        "--quiet",
    ]
    first = spawn(*final, "--trials", str(few), FAKE_CAPACITY_SECONDS=5, FAKE_TRAIN_SECONDS=0.5)
    time.sleep(2)
    second = spawn(*final, "--trials", "20", FAKE_CAPACITY_SECONDS=5, FAKE_TRAIN_SECONDS=0.5)
    results = finish([first, second])
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(out for code, out in results if code == 2)
    assert "are trained with the configuration of" in refused, refused
    study = optuna.load_study(study_name=BASELINE, storage=db.resolve_url(pg))
    record = study.user_attrs["final_config"]
    finals = rows(pg, phase="final")
    assert sorted(finals.seed) == [S.FINAL_SEED_START + i for i in range(8)]
    stored = {canonical_json(h) for h in finals.hyperparameters}
    assert stored == {canonical_json(record["hyperparameters"])}, record["source"]
    winner = few if results[0][0] == 0 else 20
    assert record["source"].endswith(f"trial {best_of(pg, winner)}")
    # a top-up of more seeds with the other choice is refused too, and adds nothing
    other = 20 if winner == few else few
    code, out = run(*final[:6], "16", *final[7:], "--trials", str(other))
    assert code == 2 and "are trained with the configuration of" in out, out
    assert len(rows(pg, phase="final")) == 8


@pytest.mark.integration
def test_finals_already_holding_two_configurations_are_refused_and_named(tmp_path):
    """Finals mixed by an older version or an import: ``final`` refuses to top them up, and says so."""
    import json
    import sqlite3

    path = tmp_path / "mixed.db"
    url = f"sqlite:///{path}"
    assert run("baseline", *SMOKE, "--trials", "3", "--storage", url)[0] == 0
    final = [
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--trials",
        "3",
        "--storage",
        url,
        "--quiet",
    ]
    assert run(*final, "--seeds", "4")[0] == 0
    con = sqlite3.connect(path)
    with con:
        rid, hp = con.execute(
            "SELECT id, hyperparameters FROM runs WHERE phase = 'final' LIMIT 1"
        ).fetchone()
        con.execute(
            "UPDATE runs SET hyperparameters = ? WHERE id = ?",
            (json.dumps(dict(json.loads(hp), actor_lr=0.5)), rid),
        )
    con.close()
    code, out = run(*final, "--seeds", "8")
    assert code == 2 and "hold 2 configurations" in out, out
    assert len(rows(url, phase="final")) == 4


# ----------------------------------------------------------------------------- H-2, M-1, M-4, lows: import


OPTUNA_TABLES = (
    "trial_heartbeats",
    "trial_intermediate_values",
    "trial_values",
    "trial_params",
    "trial_system_attributes",
    "trial_user_attributes",
    "trials",
    "study_system_attributes",
    "study_user_attributes",
    "study_directions",
    "studies",
    "version_info",
    "alembic_version",
)


def group(tmp_path, name: str, seed: int, url: str | None = None) -> tuple[str, pathlib.Path]:
    """A group's storage with a 3-trial baseline (TPE seed ``seed``), and its export file. Without
    ``url``, SQLite files made once per process for each (name, seed) and copied into
    ``tmp_path``: the same files, without two sweeper processes per test."""
    if url is not None:
        return _new_group(tmp_path, name, seed, url)
    if (name, seed) not in _GROUPS:
        made = pathlib.Path(tempfile.mkdtemp(prefix="red-team-group-"))
        atexit.register(shutil.rmtree, made, ignore_errors=True)
        _GROUPS[name, seed] = _new_group(made, name, seed, f"sqlite:///{made / f'{name}.db'}")
    storage, shared = tmp_path / f"{name}.db", tmp_path / f"{name}-export.db"
    made_url, made_shared = _GROUPS[name, seed]
    _copy_sqlite(pathlib.Path(made_url.removeprefix("sqlite:///")), storage)
    _copy_sqlite(made_shared, shared)
    return f"sqlite:///{storage}", shared


_GROUPS: dict[tuple[str, int], tuple[str, pathlib.Path]] = {}


def _new_group(tmp_path, name: str, seed: int, url: str) -> tuple[str, pathlib.Path]:
    code, out = run("baseline", *SMOKE, "--trials", "3", "--seed", str(seed), "--storage", url)
    assert code == 0, out
    shared = tmp_path / f"{name}-export.db"
    code, out = run("export", str(shared), "--storage", url)
    assert code == 0, out
    return url, shared


def _copy_sqlite(src: pathlib.Path, dst: pathlib.Path) -> None:
    """A consistent copy of the SQLite file ``src`` (SQLite's online backup)."""
    import sqlite3

    with (
        contextlib.closing(sqlite3.connect(src)) as a,
        contextlib.closing(sqlite3.connect(dst)) as b,
    ):
        a.backup(b)


def edit(path, *statements: str | tuple) -> None:
    """Apply SQL ``statements`` (text, or (text, parameters)) to the SQLite file ``path``."""
    import sqlite3

    con = sqlite3.connect(path)
    with con:
        for stmt in statements:
            if isinstance(stmt, tuple):
                con.execute(*stmt)
            else:
                con.executescript(stmt)
    con.close()


def content(url: str) -> tuple:
    """Every study's trials and every run of a storage, to compare before and after."""
    storage = db.resolve_url(url)
    studies = sorted(
        s.study_name for s in optuna.get_all_study_summaries(storage, include_best_trial=False)
    )
    trials = {
        n: [
            (t.number, t.value)
            for t in optuna.load_study(study_name=n, storage=storage).get_trials()
        ]
        for n in studies
    }
    try:
        runs = rows(url)
    except db.StorageError:  # no results tables: nothing was ever imported
        return trials, []
    return trials, sorted(zip(runs.study_name.fillna(""), runs.trial_number.fillna(-1), runs.seed))


@pytest.mark.integration
def test_a_file_of_results_tables_only_cannot_put_runs_on_your_trials(tmp_path):
    ours, _ = group(tmp_path, "ours", 0)
    _, theirs = group(tmp_path, "theirs", 1)
    edit(theirs, *(f"DROP TABLE {t}" for t in OPTUNA_TABLES))
    before = content(ours)
    code, out = run("import", str(theirs), "--storage", ours)
    assert (
        code == 2 and "names study 'cartpole/baseline', but the file has no Optuna studies" in out
    ), out
    assert content(ours) == before


@pytest.mark.integration
def test_a_renamed_study_cannot_bring_runs_that_name_yours(tmp_path):
    ours, _ = group(tmp_path, "ours", 0)
    _, theirs = group(tmp_path, "theirs", 1)
    edit(theirs, "UPDATE studies SET study_name = 'cartpole/baseline-theirs'")
    before = content(ours)
    code, out = run("import", str(theirs), "--storage", ours)
    assert code == 2 and "the file does not carry that study" in out, out
    assert content(ours) == before


@pytest.mark.integration
def test_runs_must_match_their_trial(tmp_path):
    _, theirs = group(tmp_path, "theirs", 1)
    fresh = f"sqlite:///{tmp_path / 'fresh.db'}"
    edit(theirs, "UPDATE runs SET seed = seed + 1 WHERE id = (SELECT min(id) FROM runs)")
    code, out = run("import", str(theirs), "--storage", fresh)
    assert code == 2 and "is not one of trial" in out, out
    edit(
        theirs,
        "UPDATE runs SET seed = seed - 1 WHERE id = (SELECT min(id) FROM runs)",
        "UPDATE runs SET hyperparameters = replace(hyperparameters, '\"outer_lr\": 1.0', '\"outer_lr\": 1.5') "
        "WHERE id = (SELECT min(id) FROM runs)",
    )
    code, out = run("import", str(theirs), "--storage", fresh)
    assert code == 2 and "are not those of trial" in out, out
    assert content(fresh) == ({}, [])


@pytest.mark.integration
def test_a_file_with_your_uuid_cannot_append_trials_without_agents(tmp_path):
    ours, shared = group(tmp_path, "ours", 0)
    study = optuna.load_study(study_name=BASELINE, storage=f"sqlite:///{shared}")
    template = study.get_trials()[0]
    for _ in range(3):
        study.add_trial(
            optuna.trial.create_trial(
                params=template.params,
                distributions=template.distributions,
                value=1e9,
                user_attrs={"seeds": [1, 2, 3, 4]},
            )
        )
    before = content(ours)
    code, out = run("import", str(shared), "--storage", ours)
    assert (
        code == 2 and "is COMPLETE with value 1000000000.0" in out and "agents behind it" in out
    ), out
    assert content(ours) == before
    # the same file without the forged trials merges as before (nothing new)
    assert (
        run(
            "import",
            str(group(tmp_path, "again", 0)[1]),
            "--storage",
            f"sqlite:///{tmp_path / 'fresh.db'}",
        )[0]
        == 0
    )


@pytest.mark.parametrize(
    "attack,expected",
    [
        (
            "UPDATE runs SET hyperparameters = replace(hyperparameters, '\"outer_lr\": 1.0', '\"outer_lr\": NaN') "
            "WHERE id = (SELECT min(id) FROM runs)",
            "hyperparameters are not a JSON object",
        ),
        (
            "UPDATE runs SET final_return = 9e999 WHERE id = (SELECT min(id) FROM runs)",
            "is not finite",
        ),
        (
            "UPDATE runs SET trial_number = -1 WHERE id = (SELECT min(id) FROM runs)",
            "trial_number -1 is negative",
        ),
        ("UPDATE runs SET seed = -5 WHERE id = (SELECT min(id) FROM runs)", "seed -5 is negative"),
        (
            "DROP INDEX uq_runs_trial_seed; INSERT INTO runs (study_name, trial_number, task, suite, method, phase, seed, hyperparameters, total_timesteps,"
            " final_return, status, wall_seconds, created_at) SELECT study_name, trial_number, task, suite, method, phase,"
            " seed, hyperparameters, total_timesteps, final_return + 1, status, wall_seconds, '2030-01-01 00:00:00'"
            " FROM runs WHERE id = (SELECT min(id) FROM runs)",
            "allowed: one run per seed",
        ),
    ],
)
def test_bad_values_are_refused_before_anything_is_written(tmp_path, pg, attack, expected):
    _, theirs = group(tmp_path, "theirs", 1)
    edit(theirs, attack)
    code, out = run("import", str(theirs), "--storage", pg)
    assert code == 2 and expected in out, out
    assert content(pg) == ({}, [])  # no study, no run: nothing at all


def test_a_nul_character_postgresql_refuses_leaves_nothing_behind(tmp_path, pg):
    _, theirs = group(tmp_path, "theirs", 1)
    # a raw NUL in Optuna's own tables, which SQLite holds and PostgreSQL's driver refuses
    edit(
        theirs,
        (
            "INSERT INTO study_user_attributes (study_id, key, value_json) VALUES (1, ?, '1')",
            ("no\x00te",),
        ),
    )
    code, out = run("import", str(theirs), "--storage", pg)
    assert code == 2 and "nothing written" in out and "Traceback" not in out, out
    assert len(out.strip().splitlines()[-1]) < 600
    assert content(pg) == ({}, [])


@pytest.mark.integration
def test_importing_a_wal_mode_file_creates_nothing_next_to_it(tmp_path):
    _, theirs = group(tmp_path, "theirs", 1)
    edit(theirs, "PRAGMA journal_mode = WAL")
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out = run("import", str(theirs), "--storage", f"sqlite:///{tmp_path / 'sub' / 'dst.db'}")
    assert code == 0, out
    after = sorted(p.name for p in tmp_path.iterdir())
    assert [n for n in after if n.startswith("theirs-export.db")] == ["theirs-export.db"], after
    assert set(after) - set(before) == {"sub"}


# ----------------------------------------------------------------------------- M-3


def test_passwords_are_masked_in_every_form(tmp_path, pg):
    from sweeper.state.storage import open_storage

    host = pg.split("@", 1)[1]  # 127.0.0.1:PORT/DB
    forms = {
        "Pw0rd-Alpha": f"postgresql://postgres:Pw0rd-Alpha@{host}",
        "Pw0rd-Beta": f"postgresql://postgres@{host}?password=Pw0rd-Beta",
        "Pw0rd%Gamma": f"postgresql://postgres:Pw0rd%25Gamma@{host}",
    }
    outputs = []
    for url in forms.values():
        code, out = run("baseline", *SMOKE, "--trials", "1", "--storage", url)
        assert code == 0 and "storage:" in out and "***" in out, out
        outputs.append(out)
        for args in (
            ["status"],
            ["report", "--out", str(tmp_path / "r"), "--reps", "10"],
            ["baseline", "--task", "no-such-task", "--trials", "1"],
        ):
            outputs.append(run(*args, "--storage", url)[1])
        with open_storage(url) as st:
            outputs += [repr(st), repr(st.results), st.results.label]
    exported = tmp_path / "e.db"
    assert run("export", str(exported), "--storage", forms["Pw0rd-Alpha"])[0] == 0
    # an unescaped '@' in the password: refused before connecting, the whole password masked
    code, out = run("status", "--storage", f"postgresql://postgres:p@ss-Delta@{host}")
    assert code == 2 and "unescaped '@'" in out, out
    outputs.append(out)
    # libpq's PGPASSWORD: its value is never printed, even where the input echoes it
    code, out = run(
        "baseline", "--task", "Pw0rd-Env", "--trials", "1", "--storage", pg, PGPASSWORD="Pw0rd-Env"
    )
    assert code == 2, out
    outputs.append(out)
    text = "\n".join(outputs) + exported.read_bytes().decode("latin-1")
    for secret in (
        "Pw0rd-Alpha",
        "Pw0rd-Beta",
        "Pw0rd%Gamma",
        "Pw0rd%25Gamma",
        "ss-Delta",
        "Pw0rd-Env",
    ):
        assert secret not in text, secret


# ----------------------------------------------------------------------------- M-2


def test_commands_waiting_setting_up_and_starting_outlast_a_restart(pg, postgres):
    """A grid waiting for its freeze point, a baseline training, and a command that starts while
    the server is down all ride out a restart, and the end state is exact."""
    from tests.sweeper.workers import check_baseline, check_grid, training, wait_for

    # started cold: forked warm (tests/sweeper/warm.py), one run of several under load ended with
    # 6 complete trials of 5, not explained yet (docs/decisions/sweeper.md)
    cold = dict(cold=True)
    assert run("baseline", *SMOKE, "--trials", "3", "--storage", pg, **cold)[0] == 0
    baseline = spawn(
        "baseline", *SMOKE, "--trials", "5", "--storage", pg, FAKE_TRAIN_SECONDS=3, **cold
    )
    wait_for(
        lambda: training(pg, BASELINE), timeout=120
    )  # trial 3: the last below the freeze point
    grid = spawn(
        "grid",
        "outer-lr",
        *SMOKE[:2],
        "--freeze-at",
        "4",
        "--storage",
        pg,
        "--quiet",
        FAKE_TRAIN_SECONDS=0.2,
        **cold,
    )
    time.sleep(3)  # the grid is waiting for trials below its freeze point
    postgres.stop()
    late = spawn(
        "baseline", *SMOKE, "--trials", "5", "--storage", pg, FAKE_TRAIN_SECONDS=2, **cold
    )  # starts while down
    time.sleep(6)
    postgres.restart()
    results = finish([baseline, grid, late], timeout=300)
    for code, out in results:
        assert code == 0 and "Traceback" not in out, out
    assert any("the database is unreachable" in out for _, out in results)
    check_baseline(pg, 5)
    check_grid(pg, "outer-lr")


def test_an_outage_longer_than_the_bound_ends_with_exit_1_and_keeps_what_was_stored(pg, postgres):
    from tests.sweeper.workers import check_baseline, training, wait_for

    assert run("baseline", *SMOKE, "--trials", "2", "--storage", pg)[0] == 0
    proc = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "4",
        "--storage",
        pg,
        FAKE_TRAIN_SECONDS=4,  # the server stops while the trial trains, whatever the load
        SWEEPER_DB_OUTAGE_SECONDS=5,
    )
    wait_for(lambda: training(pg, BASELINE), timeout=120)
    postgres.stop()
    try:
        code, out = finish([proc], timeout=120)[0]
    finally:
        postgres.restart()
    assert code == 1 and "unreachable for" in out and "SWEEPER_DB_OUTAGE_SECONDS=5" in out, out
    assert "re-run the command" in out and "Traceback" not in out, out
    code, out = run(
        "baseline", *SMOKE, "--trials", "4", "--storage", pg
    )  # a re-run finishes it exactly
    assert code == 0, out
    check_baseline(pg, 4)


# ----------------------------------------------------------------------------- lows


@pytest.mark.integration
@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_the_sqlite_lock_holds_through_links_to_the_file(tmp_path, link):
    import os

    from tests.sweeper.workers import running, wait_for

    real = tmp_path / "real.db"
    url = f"sqlite:///{real}"
    assert run("baseline", *SMOKE, "--trials", "1", "--storage", url)[0] == 0
    other = tmp_path / "other.db"
    (os.symlink if link == "symlink" else os.link)(real, other)
    # 4 trials of 3 s to go: the second command starts well inside them, even on a loaded machine
    first = spawn("baseline", *SMOKE, "--trials", "5", "--storage", url, FAKE_TRAIN_SECONDS=3)
    wait_for(lambda: running(url, BASELINE), timeout=120)
    code, out = run("baseline", *SMOKE, "--trials", "5", "--storage", f"sqlite:///{other}")
    assert code == 2 and "in use by another sweeper command" in out, out
    assert finish([first])[0][0] == 0


@pytest.mark.integration
def test_report_replaces_files_inside_out_and_never_writes_through_links(tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert run("baseline", *SMOKE, "--trials", "2", "--storage", url)[0] == 0
    out = tmp_path / "report"
    out.mkdir()
    victim = tmp_path / "victim.html"
    victim.write_text("precious")
    (out / "index.html").symlink_to(victim)
    (out / "wall_time.csv").symlink_to(victim)
    code, text = run("report", "--out", str(out), "--reps", "10", "--storage", url)
    assert code == 0, text
    assert victim.read_text() == "precious"
    assert not (out / "index.html").is_symlink() and "<html" in (out / "index.html").read_text()
    assert not (out / "wall_time.csv").is_symlink()


def test_pending_results_are_kept_per_real_storage_not_per_url_text(tmp_path, monkeypatch):
    from sweeper.state import pending

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monkeypatch.chdir(a)
    here = pending.folder("sqlite:///data/sweeps.db")
    monkeypatch.chdir(b)
    there = pending.folder("sqlite:///data/sweeps.db")
    assert here != there  # the same relative URL in two projects: two storages
    monkeypatch.chdir(a)
    (a / "data").mkdir()
    (a / "data" / "sweeps.db").touch()
    (a / "link.db").symlink_to(a / "data" / "sweeps.db")
    assert pending.folder(f"sqlite:///{a / 'link.db'}") == here  # one file however it is named
    assert pending.folder("postgresql+psycopg2://u:one@h:5432/d") == pending.folder(
        "postgresql://u:two@h:5432/d"
    )


@pytest.fixture
def tiny_disk(tmp_path):
    """A 3 MiB tmpfs (root only; skipped where it cannot be mounted, and failed there under CI,
    which runs as root)."""
    import subprocess

    mnt = tmp_path / "disk"
    mnt.mkdir()
    if subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True
    ).returncode:
        message = "cannot mount a tmpfs here (needs root)"
        unavailable(message)
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.integration
@pytest.mark.parametrize("room", [4096, 16384, 65536])
def test_a_full_disk_is_one_line_at_every_write(tiny_disk, room):
    import os
    import sqlite3

    path = tiny_disk / "s.db"
    url = f"sqlite:///{path}"
    assert run("baseline", *SMOKE, "--trials", "2", "--storage", url)[0] == 0
    free = os.statvfs(tiny_disk).f_bavail * os.statvfs(tiny_disk).f_frsize
    with open(tiny_disk / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - room))
    code, out = run(
        "baseline",
        *SMOKE,
        "--trials",
        "8",
        "--storage",
        url,
        SWEEPER_PENDING=str(tiny_disk / "pending"),
    )
    assert code in (0, 1) and "Traceback" not in out, out
    if code == 1:
        assert "disk is full" in out or "No space left" in out, out
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
    assert (
        len(
            [
                t
                for t in optuna.load_study(study_name=BASELINE, storage=url).get_trials()
                if t.state == optuna.trial.TrialState.COMPLETE
            ]
        )
        >= 2
    )


def _spawned_children(pid: int) -> list[int]:
    """The multiprocessing workers among ``pid``'s children (not its resource tracker)."""
    import os

    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        if ppid == pid and b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            out.append(int(entry))
    return out


@pytest.mark.integration
def test_a_worker_killed_while_it_starts_is_explained_and_replaced(tmp_path):
    import os
    import signal

    from tests.sweeper.workers import check_baseline, wait_for

    url = f"sqlite:///{tmp_path / 'w.db'}"
    proc = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "4",
        "--workers",
        "2",
        "--storage",
        url,
        FAKE_TRAIN_SECONDS=1,
    )
    victim = wait_for(lambda: _spawned_children(proc.pid), timeout=120, every=0.01)[0]
    os.kill(victim, signal.SIGKILL)  # before it has imported anything
    code, out = finish([proc])[0]
    assert code == 0 and "died (exit code -9) while starting or training" in out, out
    check_baseline(url, 4)


@pytest.mark.integration
def test_status_off_a_terminal_is_never_cut(tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    for task in ("cartpole", "humanoidstandup"):
        code, out = run(
            "baseline",
            "--task",
            task,
            "--preset",
            "smoke",
            "--quiet",
            "--trials",
            "1",
            "--storage",
            url,
            "--set",
            "num_envs=4",
            "--set",
            "rollout_length=8",
        )
        assert code == 0, out
    code, out = run("status", "--storage", url)  # stdout and stderr are pipes: no terminal
    assert code == 0, out
    assert "…" not in out and "humanoidstandup/baseline" in out and "cartpole/baseline" in out, out
    rows = [line for line in out.splitlines() if "/baseline" in line]
    assert all("smoke" in r and "1/1" in r and r.rstrip().endswith("done") for r in rows), out


@pytest.mark.slow
def test_chaos_kills_and_a_restart_then_one_clean_rerun_is_exact(postgres):
    """A short run of ``python -m tests.sweeper.chaos`` (the issue's 3-minute scenario is that module
    with its defaults): whole pipelines of two tasks, SIGKILLs, one restart; exact after a re-run."""
    from tests.sweeper.chaos import chaos

    url = postgres.create_database()
    out = chaos(
        postgres,
        url,
        ["cartpole", "breakout"],
        commands=4,
        duration=40,
        kill_every=8,
        restart_at=20,
        down=2,
        seed=1,
        log=lambda line: None,
    )
    assert out["kills"] >= 4 and out["restarted"] and out["crashed"] == 0, out


@pytest.mark.integration
def test_a_claim_whose_undo_failed_in_an_outage_is_released_by_its_own_worker(
    cli, tmp_path, monkeypatch
):
    """Found by the chaos run: a grid claim that fails half-way in an outage, and whose release
    fails too, left points leased to a live worker that trained none of them; it (and every other
    worker) then waited for them forever."""
    import threading

    import db as db_pkg
    from sweeper.execution import runner
    from sweeper.state import studies as O
    from tests.sweeper.conftest import with_sets
    from tests.sweeper.fake_trainer import fake_capacity, fake_train
    from tests.sweeper.workers import check_grid

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    url = f"sqlite:///{tmp_path / 'o.db'}"
    code, out = cli(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "3",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    lost = "server closed the connection unexpectedly"
    create, release = O.create_running_trials, db_pkg.LeaseStore.release
    calls = {"create": 0, "release": 0}

    def failing_create(*a, **k):
        calls["create"] += 1
        if calls["create"] == 2:  # the second chunk's trials
            raise optuna.exceptions.StorageInternalError(f"(psycopg2.OperationalError) {lost}")
        return create(*a, **k)

    def failing_release(self, *a, **k):
        calls["release"] += 1
        if calls["release"] == 1:  # ... and undoing that chunk's claim fails too
            raise db_pkg.StorageError(f"could not release leases: OperationalError: {lost}")
        return release(self, *a, **k)

    monkeypatch.setattr(O, "create_running_trials", failing_create)
    monkeypatch.setattr(db_pkg.LeaseStore, "release", failing_release)
    result = {}
    thread = threading.Thread(
        target=lambda: result.update(
            r=cli(
                "grid",
                "outer-lr",
                "--task",
                "cartpole",
                "--freeze-at",
                "3",
                "--chunk",
                "5",
                "--storage",
                url,
                "--quiet",
            )
        ),
        daemon=True,
    )
    thread.start()
    thread.join(timeout=300)
    assert not thread.is_alive(), "the grid waited for its own leftover claims"
    code, out = result["r"]
    assert code == 0, out
    check_grid(url, "outer-lr")


@pytest.mark.integration
def test_finals_wait_for_grid_points_stored_but_not_told(tmp_path, monkeypatch):
    """Found by the full-size rehearsal: a grid point's rows are stored (its lease done) a moment
    before its trial is told COMPLETE, and a worker killed in that moment leaves it RUNNING until
    someone heals it. The finals' choice of the best point waited only for the leases, so it was
    made from part of the grid (``best of 91/100``), and every later command was refused. Now it
    waits for such points (and heals those of dead owners): the choice covers the whole grid."""
    from sweeper.execution import runner
    from sweeper.stages import grids
    from tests.sweeper.conftest import invoke, with_sets
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "3",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    tell, skipped = grids.studies.tell, []

    def tell_but_the_first(
        storage, study, number, *args, **kwargs
    ):  # the command dies between store and tell
        if not skipped:
            skipped.append(number)
            return True
        return tell(storage, study, number, *args, **kwargs)

    monkeypatch.setattr(grids.studies, "tell", tell_but_the_first)
    code, out = invoke(
        "grid", "outer-lr", "--task", "cartpole", "--freeze-at", "3", "--storage", url, "--quiet"
    )
    assert code == 0, out
    monkeypatch.setattr(grids.studies, "tell", tell)
    study = optuna.load_study(study_name="cartpole/outer-lr", storage=url)
    target = int(study.user_attrs["target"])
    assert [
        t.number for t in study.get_trials(states=(optuna.trial.TrialState.RUNNING,))
    ] == skipped
    code, out = invoke(
        "final",
        "--task",
        "cartpole",
        "--method",
        "outer-lr",
        "--seeds",
        "1",
        "--trials",
        "3",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0, out
    study = optuna.load_study(study_name="cartpole/outer-lr", storage=url)
    assert not study.get_trials(
        states=(optuna.trial.TrialState.RUNNING,)
    )  # healed from its stored rows
    source = study.user_attrs["final_config"]["source"]
    assert source.startswith(f"best of {target}/{target} grid points"), source


@pytest.mark.integration
def test_a_restart_while_a_pipeline_sums_up_is_waited_out(tmp_path, monkeypatch):
    """Found by the chaos test in CI: the server went away while a pipeline read back its stages'
    summaries (after every unit was stored), and the command exited 1 with 'the storage refused the
    command'. The summaries' and counts' reads now wait out an outage like every other phase."""
    from sweeper.execution import runner
    from sweeper.stages import protocol
    from tests.sweeper.conftest import invoke, with_sets
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    lost = optuna.exceptions.StorageInternalError(
        "(psycopg2.OperationalError) server closed the connection unexpectedly"
    )
    failed: list[str] = []

    def once(name, real):
        def read(*a, **k):
            if name not in failed:
                failed.append(name)
                raise lost
            return real(*a, **k)

        return read

    monkeypatch.setattr(protocol, "_study_summary", once("summary", protocol._study_summary))
    monkeypatch.setattr(protocol, "load_study", once("count", protocol.load_study))
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    assert failed == ["count", "summary"] and out.count("the database is unreachable") == 2, out
    assert "cartpole/baseline: 2/2 complete trials, 2 new" in out, out


@pytest.mark.integration
@pytest.mark.parametrize("begins", ["at the decision", "after the PRUNED tell"])
def test_an_outage_when_a_pruner_stops_a_trial_is_waited_out(tmp_path, monkeypatch, begins):
    """Every storage statement is refused ('server closed the connection') from the moment the
    median pruner stops a trial, for longer than a blip's retries last (about 31 s): the release of
    the pruned trial's lease, outside the retry policy, ended the command (a trial left with its
    lease); now the command waits it out like every other phase and ends 0, nothing RUNNING."""
    from collections import Counter

    import sqlalchemy
    from optuna.trial import TrialState

    from sweeper.execution import runner
    from sweeper.state import pruning, studies
    from tests.sweeper.conftest import invoke, with_sets
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train
    from tests.sweeper.workers import trials

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setattr(runner, "prepare", fake_prepare)
    outage = {"on": False, "over": False, "slept": 0.0, "refused": 0}
    sleep = time.sleep

    def waited(seconds):  # the retries' waits pass on a clock of their own, the outage's
        if outage["on"]:
            outage["slept"] += seconds
            outage["on"] = outage["slept"] < 45.0
            outage["over"] = not outage["on"]
            return
        sleep(min(seconds, 0.01))

    def refuse(conn, cursor, statement, parameters, context, executemany):
        if outage["on"]:
            outage["refused"] += 1
            raise sqlalchemy.exc.OperationalError(
                statement, parameters, Exception("server closed the connection unexpectedly")
            )

    def begin() -> None:
        if not outage["over"]:
            outage["on"] = True

    decide, told = pruning.TrialPruner.should_prune, studies.tell_pruned

    def deciding(self, *args, **kwargs):
        stop = decide(self, *args, **kwargs)
        if stop and begins == "at the decision":
            begin()
        return stop

    def telling(*args, **kwargs):
        done = told(*args, **kwargs)
        if begins == "after the PRUNED tell":
            begin()
        return done

    monkeypatch.setattr(time, "sleep", waited)
    monkeypatch.setattr(pruning.TrialPruner, "should_prune", deciding)
    monkeypatch.setattr(studies, "tell_pruned", telling)
    url = f"sqlite:///{tmp_path / 's.db'}"
    args = ["baseline", "--task", "cartpole", "--trials", "12", "--preset", "quick"]
    sqlalchemy.event.listen(sqlalchemy.engine.Engine, "before_cursor_execute", refuse)
    try:
        code, out = invoke(*with_sets(*args, "--storage", url, "--quiet", "--pruner", "median"))
    finally:
        sqlalchemy.event.remove(sqlalchemy.engine.Engine, "before_cursor_execute", refuse)
    assert outage["over"] and outage["refused"] >= 1, outage
    assert code == 0 and "the database is unreachable" in out, out
    states = Counter(t.state for t in trials(url, BASELINE))
    assert states[TrialState.COMPLETE] == 12 and states[TrialState.PRUNED] >= 1, states
    assert set(states) == {TrialState.COMPLETE, TrialState.PRUNED}, states
    with db.ResultsDB.open(url, create=False) as results:
        leases = db.LeaseStore(results.engine).leases(BASELINE, "trial")
    assert all(lease.state == "done" for lease in leases), leases
