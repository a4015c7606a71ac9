"""Crash recovery and liveness, on SQLite and on a real PostgreSQL server, with the fake trainer:
SIGKILL and SIGTERM of a worker, slow live workers, frozen workers, database blips, write failures,
crashes between storing and telling, and the limits on targets and failures."""

from __future__ import annotations

import signal
import threading
import time

import optuna
import pytest
from optuna.trial import TrialState

import db
from studies import search_space as S
from sweeper.state import studies as O
from tests.sweeper import fake_trainer
from tests.sweeper.workers import (
    SMOKE,
    check_baseline,
    check_finals,
    finish,
    rows,
    run,
    running,
    spawn,
    training,
    trials,
    wait_for,
)


@pytest.fixture
def fake(monkeypatch):
    """The fake trainer in this process (for CLI calls through the ``cli`` fixture)."""
    from sweeper.execution import runner

    monkeypatch.setattr(runner, "train", fake_trainer.fake_train)
    monkeypatch.setattr(runner, "capacity", fake_trainer.fake_capacity)


def _optuna_url(url: str) -> str:
    return db.resolve_url(url)


@pytest.mark.integration
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_worker_is_healed_at_once_by_the_next_command(storage_url, sig):
    proc = spawn(
        "baseline", *SMOKE, "--trials", "4", "--storage", storage_url, FAKE_TRAIN_SECONDS=30
    )
    wait_for(lambda: training(storage_url, "cartpole/baseline"), timeout=120)
    proc.send_signal(sig)
    code, out = finish([proc])[0]
    if sig == signal.SIGTERM:  # handled like SIGINT: running work released before the exit
        assert code == 128 + signal.SIGTERM and "interrupted by SIGTERM" in out, out
        assert not running(storage_url, "cartpole/baseline")
    else:
        assert code == -signal.SIGKILL
        assert running(storage_url, "cartpole/baseline")  # left behind by the dead worker
    start = time.monotonic()
    code, out = run("baseline", *SMOKE, "--trials", "4", "--storage", storage_url)
    assert code == 0, out
    assert (
        time.monotonic() - start < 60
    )  # healed at once: a dead local process, no heartbeat timeout
    check_baseline(storage_url, 4)
    (failed,) = [t for t in trials(storage_url, "cartpole/baseline") if t.state == TrialState.FAIL]
    reason = "interrupted (SIGTERM)" if sig == signal.SIGTERM else "worker stopped (reclaimed)"
    assert failed.user_attrs["failure"] == reason


def test_slow_live_worker_on_another_host_is_never_reclaimed(postgres):
    url = postgres.create_database()
    beat = dict(SWEEPER_HEARTBEAT_SECONDS=0.3, SWEEPER_STALE_SECONDS=2)
    slow = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "3",
        "--storage",
        url,
        FAKE_TRAIN_SECONDS=6,
        SWEEPER_HOSTNAME="a",
        **beat,
    )
    wait_for(lambda: training(url, "cartpole/baseline"), timeout=120)
    fast = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "3",
        "--storage",
        url,
        FAKE_TRAIN_SECONDS=0.2,
        SWEEPER_HOSTNAME="b",
        **beat,
    )
    results = finish([slow, fast])
    assert all(code == 0 for code, _ in results), results
    check_baseline(url, 3)
    ts = trials(url, "cartpole/baseline")
    assert not [
        t for t in ts if t.state == TrialState.FAIL
    ]  # nothing of the slow worker's was taken from it


def test_frozen_worker_is_reclaimed_after_its_heartbeat_goes_stale_and_its_late_rows_are_dropped(
    postgres,
):
    url = postgres.create_database()
    beat = dict(SWEEPER_HEARTBEAT_SECONDS=0.3, SWEEPER_STALE_SECONDS=2)
    frozen = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "3",
        "--storage",
        url,
        FAKE_TRAIN_SECONDS=4,
        SWEEPER_HOSTNAME="a",
        **beat,
    )
    # stop it while it trains (its trial fully made), not inside the study lock
    wait_for(lambda: training(url, "cartpole/baseline"), timeout=120)
    time.sleep(0.5)
    frozen.send_signal(signal.SIGSTOP)  # its heartbeat thread stops too
    try:
        code, out = run(
            "baseline", *SMOKE, "--trials", "3", "--storage", url, SWEEPER_HOSTNAME="b", **beat
        )
        assert code == 0, out
    finally:
        frozen.send_signal(signal.SIGCONT)
    code, out = finish([frozen])[0]
    assert code == 0, out
    assert "lease was reclaimed" in out  # it finished its trial late and found it taken
    check_baseline(url, 3)


def test_a_database_blip_does_not_kill_the_worker(postgres):
    url = postgres.create_database()
    proc = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "3",
        "--storage",
        url,
        FAKE_TRAIN_SECONDS=3,
        SWEEPER_HEARTBEAT_SECONDS=0.2,
        SWEEPER_STALE_SECONDS=60,
    )
    wait_for(lambda: training(url, "cartpole/baseline"), timeout=120)
    dbname = url.rsplit("/", 1)[1]
    killed = postgres.sql(
        url,
        f"SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '{dbname}' "
        "AND pid <> pg_backend_pid()",
    )
    assert killed  # the worker's pooled connections were cut
    code, out = finish([proc])[0]
    assert code == 0, out
    check_baseline(url, 3)


@pytest.mark.integration
def test_results_that_cannot_be_written_are_kept_and_stored_by_the_next_command(
    cli, fake, storage_url, tmp_path, monkeypatch
):
    from sweeper.execution import jobs

    monkeypatch.setenv("SWEEPER_PENDING", str(tmp_path / "pending"))
    monkeypatch.setattr(jobs, "WRITE_RETRIES", 2)
    monkeypatch.setattr(jobs.time, "sleep", lambda s: None)
    real = db.LeaseStore.commit
    calls = []

    def refuse(self, keys, owner, records):
        calls.append(keys)
        if len(calls) <= 2:  # the first job's two attempts
            raise db.StorageError("could not store runs (the server went away)")
        return real(self, keys, owner, records)

    monkeypatch.setattr(db.LeaseStore, "commit", refuse)
    code, msg = cli("baseline", *SMOKE, "--trials", "2", "--storage", storage_url)
    assert code == 1 and "kept in" in msg and "re-run the command" in msg, msg
    assert len(list((tmp_path / "pending").rglob("*.json"))) == 1
    code, msg = cli("baseline", *SMOKE, "--trials", "2", "--storage", storage_url)
    assert code == 0, msg
    assert not list((tmp_path / "pending").rglob("*.json"))
    check_baseline(storage_url, 2)
    first = min(trials(storage_url, "cartpole/baseline"), key=lambda t: t.number)
    assert (
        first.state == TrialState.COMPLETE
    )  # the kept rows were stored, the trial healed from them


@pytest.mark.integration
def test_a_crash_between_storing_and_telling_is_healed_from_the_rows(
    cli, fake, storage_url, monkeypatch
):
    from sweeper.errors import Interrupted
    from sweeper.stages import baseline

    real = baseline.studies.tell

    def crash(*a, **kw):
        raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(baseline.studies, "tell", crash)
    with pytest.raises(Interrupted):
        cli("baseline", *SMOKE, "--trials", "2", "--storage", storage_url)
    (trial,) = trials(storage_url, "cartpole/baseline")
    assert (
        trial.state == TrialState.RUNNING and len(rows(storage_url)) == 4
    )  # rows stored, never told
    monkeypatch.setattr(baseline.studies, "tell", real)
    code, msg = cli("baseline", *SMOKE, "--trials", "2", "--storage", storage_url)
    assert code == 0, msg
    check_baseline(storage_url, 2)
    healed = min(trials(storage_url, "cartpole/baseline"), key=lambda t: t.number)
    stored = rows(storage_url, study_name="cartpole/baseline")
    assert healed.value == pytest.approx(
        stored[stored.trial_number == healed.number].final_return.mean()
    )


@pytest.mark.integration
def test_an_orphan_running_trial_of_an_older_version_is_healed_or_failed(cli, fake, storage_url):
    code, msg = cli("baseline", *SMOKE, "--trials", "1", "--storage", storage_url)
    assert code == 0, msg
    study = optuna.load_study(study_name="cartpole/baseline", storage=_optuna_url(storage_url))
    orphan = (
        study.ask()
    )  # RUNNING, no lease, no rows: as a worker killed between ask and lease leaves it
    code, msg = cli("baseline", *SMOKE, "--trials", "2", "--storage", storage_url)
    assert code == 0, msg
    assert study.get_trials()[orphan.number].state == TrialState.FAIL
    check_baseline(storage_url, 2)


@pytest.mark.integration
def test_targets_are_capped_and_lowerable_and_grids_inherit_the_seed(cli, fake, storage_url):
    code, msg = cli(
        "baseline", *SMOKE, "--trials", "99999999999999999999", "--storage", storage_url
    )
    assert code == 2 and "allowed: 1..1,000,000" in msg
    assert (
        cli(
            "pipeline",
            *SMOKE,
            "--trials",
            "3",
            "--freeze-at",
            "2",
            "--seeds",
            "2",
            "--seed",
            "5",
            "--storage",
            storage_url,
        )[0]
        == 0
    )
    code, msg = cli(
        "baseline", *SMOKE, "--seed", "5", "--trials", "2", "--storage", storage_url
    )  # lowered
    assert code == 0, msg
    study = optuna.load_study(study_name="cartpole/baseline", storage=_optuna_url(storage_url))
    assert study.user_attrs["target"] == 2
    from sweeper.commands.status import run_status

    assert {r["study"]: r["target"] for r in run_status(storage_url)}["cartpole/baseline"] == 2
    # the grid made by `pipeline --seed 5` resumes without --seed, and refuses another one
    assert cli("grid", "outer-lr", *SMOKE, "--freeze-at", "2", "--storage", storage_url)[0] == 0
    code, msg = cli(
        "grid", "outer-lr", *SMOKE, "--freeze-at", "2", "--seed", "6", "--storage", storage_url
    )
    assert code == 2 and "seed=5" in msg


@pytest.mark.integration
def test_a_sweep_where_every_trial_fails_stops_at_the_failure_cap(
    cli, fake, storage_url, monkeypatch
):
    monkeypatch.setenv("FAKE_NO_SCORE", "1")
    code, msg = cli(
        "baseline", *SMOKE, "--trials", "5", "--max-failures", "3", "--storage", storage_url
    )
    assert code == 1 and "--max-failures 3" in msg, msg
    ts = trials(storage_url, "cartpole/baseline")
    assert [t.state for t in ts] == [TrialState.FAIL] * 3
    assert (
        len(rows(storage_url)) == 12
    )  # their agents are kept: real agents, they count for normalisation


@pytest.mark.integration
def test_final_refuses_a_partial_grid_unless_allowed_and_a_top_up_with_another_config(
    cli, fake, storage_url
):
    assert cli("baseline", *SMOKE, "--trials", "2", "--storage", storage_url)[0] == 0
    assert cli("grid", "outer-lr", *SMOKE, "--freeze-at", "2", "--storage", storage_url)[0] == 0
    with db.ResultsDB.open(storage_url) as r:  # make the grid partial: forget three points
        leases = db.LeaseStore(r.engine)
        held = [lease for lease in leases.leases("cartpole/outer-lr", "grid") if lease.item >= 37]
        with r._write_sessions.begin() as s:
            from sqlalchemy import delete

            from db.models import Lease

            s.execute(
                delete(Lease).where(Lease.study_name == "cartpole/outer-lr", Lease.item >= 37)
            )
    assert len(held) == 3
    final = [
        "final",
        "--task",
        "cartpole",
        "--method",
        "outer-lr",
        "--seeds",
        "3",
        "--trials",
        "2",
        "--storage",
        storage_url,
        "--quiet",
    ]
    code, msg = cli(*final)
    assert code == 2 and "37/40 points" in msg and "--allow-partial" in msg, msg
    code, msg = cli(*final, "--allow-partial")
    assert code == 0, msg
    check_finals(storage_url, ["outer-lr"], 3)
    study = optuna.load_study(study_name="cartpole/outer-lr", storage=_optuna_url(storage_url))
    record = dict(study.user_attrs["final_config"])
    record["hyperparameters"] = dict(record["hyperparameters"], outer_lr=9.5)
    study.set_user_attr(
        "final_config", record
    )  # as if another choice had trained the stored finals
    code, msg = cli(*final, "--allow-partial", "--seeds", "5")
    assert code == 2 and "Top them up with the same choice" in msg, msg
    check_finals(storage_url, ["outer-lr"], 3)


@pytest.mark.integration
def test_the_frozen_base_waits_for_lower_trials_and_never_moves(storage_url):
    from sweeper.stages import protocol as sweeps
    from sweeper.state.storage import open_storage

    with open_storage(storage_url) as st, sweeps.session(st, "test") as worker:
        study = optuna.create_study(
            study_name="cartpole/baseline", storage=st.optuna, direction="maximize"
        )
        study.set_user_attr("preset", "smoke")
        values = {0: 1.0, 2: 5.0, 3: 2.0}
        held = None
        for number in range(4):
            trial = study.ask()
            if number in values:
                study.tell(trial, values[number])
            else:
                held = trial  # trial 1, RUNNING under a live lease of this worker
                st.leases.claim(study.study_name, "trial", [trial.number], worker.id)
                st.leases.set_trial_number(
                    study.study_name, "trial", trial.number, worker.id, trial.number
                )
        # the first 3 complete are {0, 2, 3} now, but trial 1 would take trial 3's place: wait for it
        threading.Timer(1.0, lambda: study.tell(held, 10.0)).start()
        start = time.monotonic()
        best, _ = sweeps.frozen_base(st, worker, "cartpole", 3)
        assert time.monotonic() - start >= 0.9 and best.number == 1
        study.tell(study.ask(), 99.0)
        assert (
            sweeps.frozen_base(st, worker, "cartpole", 3)[0].number == 1
        )  # stored: read back, never moves
        assert study.user_attrs["frozen_base"] == {"3": 1}


def test_seeds_of_a_trial_are_distinct():
    from sweeper.stages.baseline import tuning_seeds

    for number in range(300):
        seeds = tuning_seeds(0, "hopper/baseline", number)
        assert len(set(seeds)) == S.SEEDS_PER_TRIAL and all(0 <= s <= 10_000 for s in seeds)


@pytest.mark.integration
def test_per_trial_sampler_draws_depend_only_on_seed_and_trial_number(tmp_path):
    def draws(url, asks):
        study = optuna.create_study(
            storage=url, sampler=O.tpe_sampler(7, O.TPE_ARGS), direction="maximize", study_name="s"
        )
        out = []
        for _ in range(asks):
            t = study.ask()
            out.append(t.suggest_float("x", 0, 1))
            study.tell(t, out[-1])
        return out

    a = draws(f"sqlite:///{tmp_path / 'a.db'}", 12)
    b = draws(f"sqlite:///{tmp_path / 'b.db'}", 12)
    assert a == b and len(set(a)) == 12


@pytest.mark.integration
def test_late_divergence_scores_the_point_and_records_the_step(cli, fake, storage_url, monkeypatch):
    monkeypatch.setenv("FAKE_DIVERGE_LATE_ABOVE", "3.5")
    assert cli("baseline", *SMOKE, "--trials", "1", "--storage", storage_url)[0] == 0
    assert cli("grid", "outer-lr", *SMOKE, "--freeze-at", "1", "--storage", storage_url)[0] == 0
    ts = trials(storage_url, "cartpole/outer-lr")
    assert (
        all(t.state == TrialState.COMPLETE for t in ts) and len(ts) == 40
    )  # diverged late: still scored
    df = rows(storage_url, study_name="cartpole/outer-lr")
    late = df[[hp["outer_lr"] > 3.5 for hp in df.hyperparameters]]
    assert len(late) == 20 and set(late.status) == {"diverged"} and late.final_return.notna().all()
    assert late.diverged_step.notna().all() and df[df.status == "ok"].diverged_step.isna().all()


@pytest.mark.integration
def test_with_zero_grids_start_the_momentum_and_bias_axes_at_zero(cli, fake, storage_url):
    assert cli("baseline", *SMOKE, "--trials", "1", "--storage", storage_url)[0] == 0
    for method, size in (("outer-nesterov", 100), ("biased-init", 110)):
        code, msg = cli(
            "grid", method, *SMOKE, "--freeze-at", "1", "--with-zero", "--storage", storage_url
        )
        assert code == 0, msg
        ts = [
            t for t in trials(storage_url, f"cartpole/{method}") if t.state == TrialState.COMPLETE
        ]
        assert len(ts) == size
        axis = "outer_momentum" if method == "outer-nesterov" else "bias_lr"
        assert min(t.params[axis] for t in ts) == 0.0
        study = optuna.load_study(study_name=f"cartpole/{method}", storage=_optuna_url(storage_url))
        assert study.user_attrs["with_zero"] is True
    # the variant is recorded: resuming without it is refused
    code, msg = cli("grid", "outer-nesterov", *SMOKE, "--freeze-at", "1", "--storage", storage_url)
    assert code == 2 and "with_zero" in msg
