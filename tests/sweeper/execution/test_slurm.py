"""The Slurm recipes on a real Slurm (``tests/slurm.py``: slurmctld and slurmd on this machine):
``examples/slurm_sweep.sbatch`` as a 3-task array of the whole cartpole pipeline on PostgreSQL,
one task preempted (SIGTERM) and requeued, and ``examples/submit.py`` (submitit) the same way.
The storage must come out exact, and no password may reach a log."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import psycopg2
import pytest

from studies import methods as M
from tests.sweeper import warm
from tests.sweeper.conftest import with_sets
from tests.sweeper.workers import check_baseline, check_finals, check_grid, rows, trials
from tests.unavailable import unavailable

pytestmark = pytest.mark.xdist_group("slurm")

ROOT = Path(__file__).resolve().parents[3]
PASSWORD = "Sl-urm-S3cret-7f3a"
TRIALS, FREEZE, SEEDS = 6, 4, 8
OPTIONS = with_sets(
    "--preset", "smoke", "--trials", str(TRIALS), "--freeze-at", str(FREEZE), "--seeds", str(SEEDS)
)


@pytest.fixture(scope="module")
def slurm():
    from tests.slurm import start_cluster

    cluster = start_cluster()
    yield cluster
    cluster.stop()


def _password_storage(postgres, tmp_path: Path) -> tuple[str, str, dict[str, str]]:
    """A database owned by role ``sweeper``, which must log in with a password (scram), and a
    pgpass file that holds it: (URL without the password, superuser URL, environment)."""
    admin = postgres.create_database()
    name = admin.rsplit("/", 1)[1]
    postgres.sql(
        admin,
        "DO $$ BEGIN IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'sweeper') THEN "
        f"CREATE ROLE sweeper LOGIN PASSWORD '{PASSWORD}'; END IF; END $$",
    )
    postgres.sql(admin, f"ALTER DATABASE {name} OWNER TO sweeper")
    hba = Path(postgres.data) / "pg_hba.conf"
    line = "host all sweeper 127.0.0.1/32 scram-sha-256\n"
    if line not in hba.read_text():
        hba.write_text(line + hba.read_text())
        postgres.sql(admin, "SELECT pg_reload_conf()")
    url = f"postgresql://sweeper@127.0.0.1:{postgres.port}/{name}"
    with pytest.raises(psycopg2.OperationalError):  # the password is really asked for
        psycopg2.connect(url, passfile=os.devnull)
    pgpass = tmp_path / "pgpass"
    pgpass.write_text(f"127.0.0.1:{postgres.port}:{name}:sweeper:{PASSWORD}\n")
    pgpass.chmod(0o600)
    env = {
        "SWEEPER_STORAGE": url,
        "PGPASSFILE": str(pgpass),
        "FAKE_TRAIN_SECONDS": "1",
        "SWEEPER_COMMAND": f"{sys.executable} -m tests.sweeper.fake_trainer",
        "PYTHONPATH": str(ROOT),
    }
    return url, admin, env


def _check_exact(admin: str) -> None:
    check_baseline(admin, TRIALS)
    for method in M.PROTOCOL_OUTER:
        check_grid(admin, method)
    check_finals(admin, list(M.PROTOCOL_METHODS), SEEDS)
    finals = rows(admin, phase="final")
    for study, group in finals.groupby("study_name"):  # one configuration per method's finals
        assert group.hyperparameters.map(lambda h: json.dumps(h, sort_keys=True)).nunique() == 1, (
            study
        )
    for method in M.PROTOCOL_METHODS:
        assert not [t for t in trials(admin, f"cartpole/{method}") if t.state.name == "RUNNING"]


def _no_password(paths) -> None:
    for path in paths:
        assert PASSWORD not in Path(path).read_text(errors="replace"), path


def test_an_array_with_one_task_preempted_and_requeued_comes_out_exact(slurm, postgres, tmp_path):
    url, admin, env = _password_storage(postgres, tmp_path)
    job = slurm.sbatch(
        "--array=0-2",
        f"--chdir={tmp_path}",
        str(ROOT / "examples/slurm_sweep.sbatch"),
        "cartpole",
        *OPTIONS,
        cwd=ROOT,
        env=env,
    )
    log = tmp_path / f"outer-ppo-{job}_1.out"  # the default output path: no folder needed
    deadline = time.monotonic() + 180
    while not (log.exists() and "cartpole/baseline trials" in log.read_text()):
        assert time.monotonic() < deadline, slurm.states(job)
        time.sleep(0.2)
    slurm.run("scancel", "--signal=TERM", f"{job}_1")  # preemption: SIGTERM to the job's steps
    deadline = time.monotonic() + 120
    while slurm.states(job).get(f"{job}_1") in ("RUNNING", "COMPLETING", "PENDING"):
        assert time.monotonic() < deadline, slurm.states(job)
        time.sleep(0.5)
    slurm.run("scontrol", "requeue", f"{job}_1")
    states = slurm.wait_done(job, timeout=420)
    assert set(states.values()) == {"COMPLETED"}, states
    text = log.read_text()
    assert "restart 0" in text and "restart 1" in text, text[
        -3000:
    ]  # it ran twice, appending to one log
    _check_exact(admin)
    logs = sorted(tmp_path.glob("outer-ppo-*.out"))
    assert len(logs) == 3
    for path in logs:  # every array task's log shows its units as lines, whole
        assert "storage: " in path.read_text() and "…" not in path.read_text()
    _no_password([*logs, slurm.root / "slurmctld.log", slurm.root / "slurmd.log"])


@pytest.mark.integration
def test_the_one_node_recipe_preempted_and_requeued_comes_out_exact_on_sqlite(slurm, tmp_path):
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    env = {
        "SWEEPER_STORAGE": url,
        "FAKE_TRAIN_SECONDS": "1",
        "SWEEPER_COMMAND": f"{sys.executable} -m tests.sweeper.fake_trainer",
        "PYTHONPATH": str(ROOT),
    }
    job = slurm.sbatch(
        "--cpus-per-task=2",
        f"--chdir={tmp_path}",
        str(ROOT / "examples/slurm_one_node.sbatch"),
        "cartpole",
        *OPTIONS,
        cwd=ROOT,
        env=env,
    )
    log = tmp_path / f"outer-ppo-node-{job}.out"
    deadline = time.monotonic() + 180
    while not (log.exists() and "cartpole/baseline trials" in log.read_text()):
        assert time.monotonic() < deadline, slurm.states(job)
        time.sleep(0.2)
    slurm.run("scancel", "--signal=TERM", str(job))
    deadline = time.monotonic() + 120
    while slurm.states(job).get(str(job)) in ("RUNNING", "COMPLETING", "PENDING"):
        assert time.monotonic() < deadline, slurm.states(job)
        time.sleep(0.5)
    slurm.run("scontrol", "requeue", str(job))
    states = slurm.wait_done(job, timeout=420)
    assert set(states.values()) == {"COMPLETED"}, (states, log.read_text()[-3000:])
    text = log.read_text()
    assert "restart 0" in text and "restart 1" in text and "--workers 2" in text, text[-3000:]
    assert "interrupted by SIGTERM" in text, text[-3000:]
    _check_exact(url)


@pytest.mark.integration
@pytest.mark.parametrize(
    "args, env, refused",
    [
        (["cartpole", "--storage", "sqlite:///x.db"], {}, "--storage is not allowed here"),
        (["cartpole"], {"SWEEPER_STORAGE": "postgresql://u@h/db"}, "not an SQLite URL"),
        (["cartpole"], {"SLURM_ARRAY_TASK_COUNT": "3"}, "an array of 3 jobs is not allowed"),
        (["cartpole"], {"SWEEPER_STAGE": "grid"}, "SWEEPER_STAGE=grid is not allowed"),
    ],
)
def test_the_one_node_recipe_refuses_what_one_sqlite_file_cannot_take(args, env, refused, tmp_path):
    import subprocess

    done = subprocess.run(
        ["bash", str(ROOT / "examples/slurm_one_node.sbatch"), *args],
        env={**os.environ, "SWEEPER_COMMAND": "true", **env},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    out = done.stdout + done.stderr
    assert done.returncode == 2 and refused in out and len(out.strip().splitlines()) == 1, out


@pytest.mark.integration
def test_the_cpu_only_recipe_asks_for_nothing_a_cpu_node_lacks_and_refuses_a_password_in_the_url(
    slurm, tmp_path
):
    # no GPUs on this node: a recipe that asked for them would be refused by sbatch itself
    env = {"SWEEPER_STORAGE": f"postgresql://sweeper:{PASSWORD}@127.0.0.1:1/x"}
    job = slurm.sbatch(
        f"--chdir={tmp_path}",
        str(ROOT / "examples/slurm_sweep.sbatch"),
        "cartpole",
        cwd=ROOT,
        env=env,
    )
    states = slurm.wait_done(job, timeout=120)
    assert set(states.values()) == {"FAILED"}
    (log,) = tmp_path.glob("outer-ppo-*.out")
    assert "SWEEPER_STORAGE holds a password" in log.read_text()
    _no_password([log])


# every spelling of a password that libpq or SQLAlchemy reads, in an option or a variable
SPELLINGS = [
    f"postgresql://sweeper:{PASSWORD}@127.0.0.1/x",
    f" postgresql://sweeper:{PASSWORD}@127.0.0.1/x ",
    f"postgresql://sweeper@127.0.0.1/x?password={PASSWORD}",
    f"postgresql://sweeper@127.0.0.1/x?sslmode=require&password={PASSWORD}",
    f"postgresql://sweeper@127.0.0.1/x?pass%77ord={PASSWORD}",
    f"postgresql://sweeper@h/x?%50ASS%57ORD={PASSWORD}",
    f"postgresql://sweeper@127.0.0.1/x?sslpassword={PASSWORD}",
    f"host=127.0.0.1 dbname=x password={PASSWORD}",
    f"host=127.0.0.1 PASSWORD = '{PASSWORD}'",
    f"postgresql://sweeper:{PASSWORD}%40@127.0.0.1/x",
]


def _recipe(args: list[str], env: dict[str, str], tmp_path: Path):
    """The recipe run by bash outside Slurm, with an ``srun`` that only succeeds: (exit code, stderr)."""
    import subprocess

    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    (bin_dir / "srun").write_text("#!/bin/sh\nexit 0\n")
    (bin_dir / "srun").chmod(0o755)
    env = {
        "PATH": f"{bin_dir}:{os.environ['PATH']}",
        "SWEEPER_STORAGE": "postgresql://sweeper@127.0.0.1/x",
        "SWEEPER_COMMAND": "true",
        **env,
    }
    done = subprocess.run(
        ["bash", str(ROOT / "examples/slurm_sweep.sbatch"), *args],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    return done.returncode, done.stdout + done.stderr


@pytest.mark.integration
@pytest.mark.parametrize("spelling", SPELLINGS)
def test_the_recipe_refuses_a_password_in_any_option_or_variable_in_any_spelling(
    spelling, tmp_path
):
    for args, env, where in (
        (["cartpole", "--preset", "smoke", "--storage", spelling], {}, "argument 5"),
        (["cartpole", f"--storage={spelling}"], {}, "argument 2"),
        (["cartpole"], {"SWEEPER_STORAGE": spelling}, "SWEEPER_STORAGE"),
        (["cartpole"], {"SWEEPER_STAGE": spelling}, "SWEEPER_STAGE"),
    ):
        code, out = _recipe(args, env, tmp_path)
        assert code == 2 and len(out.strip().splitlines()) == 1, out
        assert f"{where} holds a password" in out and "PGPASSWORD" in out and "pgpass" in out, out
        assert PASSWORD not in out and "%40" not in out, out
    assert (
        _recipe(
            ["cartpole", "--storage", "postgresql://sweeper@127.0.0.1:5432/x?sslmode=require"],
            {},
            tmp_path,
        )[0]
        == 0
    )  # a URL without a password runs


def _submit(args: list[str], env: dict[str, str], cwd: Path) -> tuple[int, str]:
    """``examples/submit.py cartpole ARGS`` in ``env`` and ``cwd``: (exit code, output)."""
    return warm.run(str(ROOT / "examples/submit.py"), ["cartpole", *args], env, str(cwd), 60)


@pytest.mark.integration
@pytest.mark.parametrize("spelling", SPELLINGS)
def test_submitit_refuses_a_password_in_any_option_or_variable_in_any_spelling(spelling, tmp_path):
    base = {**os.environ, "SWEEPER_STORAGE": "postgresql://sweeper@127.0.0.1/x"}
    for args, env, where in (
        (["--", "--preset", "smoke", "--storage", spelling], {}, "option 4 after --"),
        (["--"], {"SWEEPER_STORAGE": spelling}, "SWEEPER_STORAGE"),
    ):
        code, out = _submit(args, {**base, **env}, tmp_path)
        assert code == 2 and len(out.strip().splitlines()) == 1, out
        assert f"{where} holds a password" in out and PASSWORD not in out, out
    assert not list(tmp_path.iterdir())  # nothing submitted, no folder made


@pytest.mark.integration
def test_a_password_among_the_pipeline_options_stops_the_job_before_its_log_shows_it(
    slurm, tmp_path
):
    env = {"SWEEPER_STORAGE": "postgresql://sweeper@127.0.0.1:1/x"}
    job = slurm.sbatch(
        f"--chdir={tmp_path}",
        str(ROOT / "examples/slurm_sweep.sbatch"),
        "cartpole",
        "--storage",
        f" postgresql://sweeper@127.0.0.1:1/x?password={PASSWORD}",
        cwd=ROOT,
        env=env,
    )
    assert set(slurm.wait_done(job, timeout=120).values()) == {"FAILED"}
    assert "ExitCode=2:0" in slurm.run("scontrol", "-o", "show", "job", str(job)).stdout
    (log,) = tmp_path.glob("outer-ppo-*.out")
    assert (
        log.read_text().splitlines() == [log.read_text().strip()]
        and "argument 3 holds a password" in log.read_text()
    )
    _no_password([log])


def test_submitit_submits_the_same_array(slurm, postgres, tmp_path):
    try:
        import submitit  # noqa: F401 - examples/submit.py imports it
    except ImportError:
        unavailable("submitit not installed (a test dependency: make install)")
    url, admin, env = _password_storage(postgres, tmp_path)
    import subprocess

    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples/submit.py"),
            "cartpole",
            "--array",
            "3",
            "--wait",
            "--folder",
            str(tmp_path / "submitit"),
            "--time-min",
            "30",
            "--",
            *OPTIONS,
        ],
        cwd=ROOT,
        env={**slurm.env, **env},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "submitted 3 job(s)" in done.stdout
    _check_exact(admin)
    _no_password(
        p
        for p in (tmp_path / "submitit").rglob("*")
        if p.is_file() and p.suffix in (".out", ".err")
    )


@pytest.mark.integration
@pytest.mark.parametrize("spelling", SPELLINGS)
def test_submitit_refuses_a_password_in_any_argument_before_argparse_sees_it(spelling, tmp_path):
    """``examples/submit.py`` checked only the options after ``--``: a password in one of its own
    options, in options given without ``--`` (which argparse echoed in its error) or after a
    separator with a leading space reached stderr or the jobs. Every argument and SWEEPER_*
    variable is checked first now: one line, exit 2, the password never shown, nothing made."""
    import subprocess

    base = {**os.environ, "SWEEPER_STORAGE": "postgresql://sweeper@127.0.0.1/x"}
    for args, env, where in (
        (["--partition", spelling, "--", "--preset", "smoke"], {}, "argument 3"),
        ([f"--folder={spelling}"], {}, "argument 2"),
        (["--array", "2", "--storage", spelling], {}, "argument 5"),
        ([" --", "--storage", spelling], {}, "argument 4"),
        (
            ["--", "--preset", "smoke"],
            {"SWEEPER_COMMAND": f"sweeper --storage {spelling}"},
            "SWEEPER_COMMAND",
        ),
    ):
        code, out = _submit(args, {**base, **env}, tmp_path)
        assert code == 2 and len(out.strip().splitlines()) == 1, (args, out)
        assert f"{where} holds a password" in out and PASSWORD not in out, (args, out)
    assert not list(tmp_path.iterdir())  # nothing submitted, no folder made
    done = subprocess.run(  # PGPASSWORD is an allowed place, whatever user name equals it
        [sys.executable, str(ROOT / "examples/submit.py"), "cartpole", "--array", "0"],
        env={**base, "PGPASSWORD": "sweeper"},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "--array 0 is not allowed" in done.stderr, done.stderr
