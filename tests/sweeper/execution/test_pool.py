"""``--workers K`` and several commands: on SQLite one command with 3 training processes, with real
training at the smoke budget (cartpole, tiny network); on PostgreSQL 3 separate commands, and a mix
of 2 commands with 2 workers each (the instant fake trainer: the storage's side of several
processes). Each gives a baseline of exactly N trials with N distinct configurations, a 40-point
outer-lr grid with 160 rows, and nothing left RUNNING; the SQLite one also finals of exactly the
requested seeds. Also: a worker process that dies is replaced and its work done again (fake
trainer)."""

from __future__ import annotations

import os
import signal

import pytest

from tests.sweeper.conftest import TINY_SETS
from tests.sweeper.workers import (
    SMOKE,
    check_baseline,
    check_finals,
    check_grid,
    finish,
    rows,
    spawn,
    trials,
    wait_for,
)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.xdist_group("real-workers"),
]  # in order: the first fills the cache

N = 3
SETS = [a for s in TINY_SETS for a in ("--set", s)]  # one compiled shape: TPE varies the 7 floats


def _protocol(url: str, commands: list[list[str]], finals: bool = True, real: bool = True) -> None:
    """Baseline, the outer-lr grid and (``finals``) the finals, each stage by ``commands`` (extra args
    per command), with the real trainer (``real``) or the fake; the processes share the session's
    compilation cache, as they would a machine's."""
    stages = [  # the grid at its default --chunk auto: one point per job on a CPU, the baseline's program
        ["baseline", *SMOKE, "--trials", str(N), *SETS],
        ["grid", "outer-lr", *SMOKE, "--freeze-at", str(N)],
    ]
    if finals:
        stages.append(
            [
                "final",
                "--task",
                "cartpole",
                "--method",
                "outer-lr",
                "--seeds",
                "4",
                "--trials",
                str(N),
                "--quiet",
            ]
        )
    for stage in stages:
        procs = [
            spawn(*stage, "--storage", url, *extra, SWEEPER_REAL_TRAINER=int(real))
            for extra in commands
        ]
        results = finish(procs, timeout=600)
        assert all(code == 0 for code, _ in results), results
    check_baseline(url, N)
    assert len(rows(url, study_name="cartpole/baseline", phase="sweep")) == 4 * N
    check_grid(url, "outer-lr")
    assert len(rows(url, study_name="cartpole/outer-lr", phase="sweep")) == 160
    if finals:
        check_finals(url, ["outer-lr"], 4)
    statuses = set(rows(url).status)
    assert statuses <= {"ok", "diverged"}


def test_one_command_with_three_workers_on_sqlite(tmp_path):
    _protocol(f"sqlite:///{tmp_path / 'sweeps.db'}", [["--workers", "3"]])


# Finals by several commands on PostgreSQL are checked with the fake trainer
# (state/test_leases.py: concurrent grids and finals, three concurrent pipelines); the real ones here
# are the SQLite scenario's.
def test_three_separate_commands_on_postgresql(postgres):
    _protocol(postgres.create_database(), [[], [], []], finals=False, real=False)


def test_two_commands_with_two_workers_each_on_postgresql(postgres):
    _protocol(
        postgres.create_database(),
        [["--workers", "2"], ["--workers", "2"]],
        finals=False,
        real=False,
    )


@pytest.mark.parametrize("storage", ["sqlite"])
def test_a_worker_process_that_dies_is_replaced_and_its_trial_redone(tmp_path, storage):
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    proc = spawn(
        "baseline",
        *SMOKE,
        "--trials",
        "4",
        "--storage",
        url,
        "--workers",
        "2",
        FAKE_TRAIN_SECONDS=4,
    )
    # the training processes are the coordinator's children: kill one while it trains
    children = wait_for(
        lambda: (
            _children(proc.pid)
            if len(_children(proc.pid)) >= 2
            and [t for t in trials(url, "cartpole/baseline") if "owner" in t.user_attrs]
            else None
        ),
        timeout=120,
    )
    os.kill(children[0], signal.SIGKILL)
    code, out = finish([proc])[0]
    assert code == 0 and "died" in out, out
    check_baseline(url, 4)
    failed = [t for t in trials(url, "cartpole/baseline") if t.state.name == "FAIL"]
    assert len(failed) <= 1 and all(
        t.user_attrs["failure"] == "worker process died" for t in failed
    )


def _children(pid: int) -> list[int]:
    """The training processes of coordinator ``pid`` (multiprocessing's spawned children, not its
    resource tracker)."""
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            kids = [int(c) for c in f.read().split()]
    except OSError:
        return []
    out = []
    for kid in kids:
        try:
            with open(f"/proc/{kid}/cmdline", "rb") as f:
                if b"spawn_main" in f.read():
                    out.append(kid)
        except OSError:
            pass
    return out


def test_workers_argument_is_checked(cli):
    for bad in ("0", "-2", "many", "100000"):
        code, msg = cli(
            "baseline", *SMOKE, "--trials", "2", "--workers", bad, "--storage", "sqlite:///:memory:"
        )
        assert code == 2 and "--workers" in msg and "auto" in msg, (bad, msg)
