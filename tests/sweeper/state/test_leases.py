"""Concurrent sweep commands on one real PostgreSQL storage, with the instant fake trainer: each
race the exactly-once issue reproduced, and the end state that must hold after it."""

from __future__ import annotations

import json
import signal

import optuna
import pytest

from studies import methods as M
from tests.sweeper.workers import (
    SMOKE,
    check_baseline,
    check_finals,
    check_grid,
    finish,
    rows,
    run,
    spawn,
    trials,
)

METHODS = ["baseline", "outer-lr", "outer-nesterov", "biased-init"]


@pytest.fixture
def pg(postgres):
    return postgres.create_database()


def test_workers_starting_together_on_a_new_database_share_the_baseline_exactly(pg):
    # 4 commands at once on an empty database: schema creation races, TPE start-up draws, the target
    procs = [
        spawn("baseline", *SMOKE, "--trials", "12", "--storage", pg, FAKE_TRAIN_SECONDS=0.3)
        for _ in range(4)
    ]
    for code, out in finish(procs):
        assert code == 0, out
    check_baseline(pg, 12)
    # every worker trained some of them: they shared the work instead of repeating it
    assert len({t.user_attrs["owner"] for t in trials(pg, "cartpole/baseline")}) >= 2


def test_concurrent_grids_and_finals_do_each_point_and_seed_once(pg):
    code, out = run("baseline", *SMOKE, "--trials", "3", "--storage", pg)
    assert code == 0, out
    procs = [
        spawn(
            "grid",
            "outer-lr",
            *SMOKE[:2],
            "--freeze-at",
            "3",
            "--chunk",
            "5",
            "--storage",
            pg,
            "--quiet",
            FAKE_TRAIN_SECONDS=0.2,
        )
        for _ in range(3)
    ]
    results = finish(procs)
    assert all(code == 0 for code, _ in results), results
    check_grid(pg, "outer-lr")
    assert len(rows(pg, study_name="cartpole/outer-lr")) == 160
    procs = [
        spawn(
            "final",
            "--task",
            "cartpole",
            "--method",
            "outer-lr",
            "--seeds",
            "12",
            "--trials",
            "3",
            "--storage",
            pg,
            "--quiet",
            FAKE_TRAIN_SECONDS=0.2,
        )
        for _ in range(3)
    ]
    assert all(code == 0 for code, _ in finish(procs))
    check_finals(pg, ["outer-lr"], 12)
    # the stored configuration of the finals is the best grid point's
    study = optuna.load_study(
        study_name="cartpole/outer-lr",
        storage=pg.replace("postgresql://", "postgresql+psycopg2://"),
    )
    best = max((t for t in study.get_trials() if t.value is not None), key=lambda t: t.value)
    stored = study.user_attrs["final_config"]["hyperparameters"]
    assert stored["outer_lr"] == best.params["outer_lr"]


def test_three_concurrent_pipelines_give_the_whole_protocol_exactly_once(pg):
    args = [
        "pipeline",
        *SMOKE,
        "--trials",
        "6",
        "--freeze-at",
        "4",
        "--seeds",
        "8",
        "--chunk",
        "20",
        "--storage",
        pg,
    ]
    results = finish([spawn(*args, FAKE_TRAIN_SECONDS=0.2) for _ in range(3)])
    assert all(code == 0 for code, _ in results), results
    check_baseline(pg, 6)
    for method in M.PROTOCOL_GRIDS:  # the pipeline's
        check_grid(pg, method)
    check_finals(pg, METHODS, 8)
    # a fourth run finds everything done and trains nothing
    before = len(rows(pg))
    code, out = run(*args)
    assert code == 0, out
    assert len(rows(pg)) == before


def test_diverged_grid_points_are_done_once_and_never_retrained(pg):
    code, out = run("baseline", *SMOKE, "--trials", "2", "--storage", pg)
    assert code == 0, out
    grid = ["grid", "outer-lr", *SMOKE[:2], "--freeze-at", "2", "--storage", pg, "--quiet"]
    results = finish([spawn(*grid, FAKE_NO_SCORE_ABOVE=3.0) for _ in range(2)])
    assert all(code == 0 for code, _ in results), results
    check_grid(pg, "outer-lr")
    failed = [t for t in trials(pg, "cartpole/outer-lr") if t.state == optuna.trial.TrialState.FAIL]
    assert sorted(t.params["outer_lr"] for t in failed) == [
        round(3.1 + i / 10, 1) for i in range(10)
    ]
    code, out = run(*grid, FAKE_NO_SCORE_ABOVE=3.0)  # a resume trains none of them again
    assert code == 0, out
    assert len(rows(pg, study_name="cartpole/outer-lr")) == 160


def test_distinct_tpe_configurations_across_workers_and_resumes(pg, tmp_path):
    # resuming 2 -> 4 (one process after another) gives new configurations, not trial 0's again
    for target in (2, 4):
        code, out = run("baseline", *SMOKE, "--trials", str(target), "--storage", pg)
        assert code == 0, out
    configs = [json.dumps(t.params, sort_keys=True) for t in trials(pg, "cartpole/baseline")]
    assert len(set(configs)) == 4
    # and the study stays reproducible: the same seed on a new storage draws the same sequence
    other = f"sqlite:///{tmp_path / 'again.db'}"
    for target in (2, 4):
        assert run("baseline", *SMOKE, "--trials", str(target), "--storage", other)[0] == 0
    assert [
        json.dumps(t.params, sort_keys=True) for t in trials(other, "cartpole/baseline")
    ] == configs


@pytest.mark.integration
def test_two_commands_on_one_sqlite_file_the_second_is_refused(tmp_path):
    url = f"sqlite:///{tmp_path / 'one.db'}"
    first = spawn("baseline", *SMOKE, "--trials", "3", "--storage", url, FAKE_TRAIN_SECONDS=3)
    from tests.sweeper.workers import running, wait_for

    wait_for(lambda: running(url, "cartpole/baseline"), timeout=120)
    code, out = run("baseline", *SMOKE, "--trials", "3", "--storage", url)
    assert code == 2 and "in use by another sweeper command" in out and "--workers" in out, out
    assert finish([first])[0][0] == 0
    check_baseline(url, 3)


def test_three_pipelines_one_killed_one_terminated_then_a_rerun_is_exact(pg):
    from tests.sweeper.workers import training, wait_for

    args = [
        "pipeline",
        *SMOKE,
        "--trials",
        "6",
        "--freeze-at",
        "4",
        "--seeds",
        "8",
        "--chunk",
        "20",
        "--storage",
        pg,
    ]
    # trials long enough that two are training at once however the three start-ups are staggered
    procs = [spawn(*args, FAKE_TRAIN_SECONDS=2.0) for _ in range(3)]
    wait_for(lambda: len(training(pg, "cartpole/baseline")) >= 2, timeout=120)
    procs[0].send_signal(signal.SIGKILL)
    procs[1].send_signal(signal.SIGTERM)
    codes = [code for code, _ in finish(procs)]
    assert codes[:2] == [-signal.SIGKILL, 128 + signal.SIGTERM] and codes[2] == 0, codes
    code, out = run(*args)
    assert code == 0, out
    check_baseline(pg, 6)
    for method in M.PROTOCOL_GRIDS:  # the pipeline's
        check_grid(pg, method)
    check_finals(pg, METHODS, 8)
