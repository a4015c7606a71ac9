"""An import that merges a file into a study while a sweep asks trials of it, on PostgreSQL.

The import plans its merge (which trials the destination lacks, under which numbers) and then
writes it. A sweep that numbered a trial in between would share a number with an imported trial.
The window is made deterministic: the import is held between its plan and its write
(``db.import_results`` wrapped, in this process) until a ``baseline`` started inside the window
(the fake trainer, 0.5 s a trial, another process) has asked for its trial: it waits on the study's
lock, or (without the import's lock) its trial is RUNNING. Then both finish, and the study must hold one
trial per number, every agent of the file and of the sweep, and both commands must end well (or
one be refused with one line).
"""

from __future__ import annotations

import json
import time
from collections import Counter

import pytest
from optuna.trial import TrialState

import db
from tests.sweeper.conftest import invoke
from tests.sweeper.workers import SMOKE, finish, rows, spawn, trials

BASELINE = "cartpole/baseline"
ROUNDS = 10


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Two exports of one study (one uuid): its first 3 trials, and its first 6 (fake trainer)."""
    from sweeper.execution import runner
    from tests.sweeper import fake_trainer

    where = tmp_path_factory.mktemp("race")
    url = f"sqlite:///{where / 'theirs.db'}"
    real, runner.train = runner.train, fake_trainer.fake_train
    try:
        for args in (
            ["baseline", *SMOKE, "--trials", "3"],
            ["export", str(where / "three.db")],
            ["baseline", *SMOKE, "--trials", "6"],
            ["export", str(where / "six.db")],
        ):
            code, out = invoke(*args, "--storage", url)
            assert code == 0, out
    finally:
        runner.train = real
    return where / "three.db", where / "six.db"


def _file_runs(path) -> Counter:
    with db.ResultsDB.open(f"sqlite:///{path}", create=False) as r:
        df = r.runs_frame()
    return Counter(zip(df.study_name, df.trial_number, df.seed, df.final_return))


def _held_import(
    monkeypatch, postgres, url: str, procs: list, pending, window_s: float = 60.0
) -> None:
    """Hold the import between its plan and its write until a baseline started now has asked for a
    trial: it waits on an advisory lock (the study's), or a 4th trial of the study exists."""
    real = db.import_results

    def held(*args, **kwargs):
        procs.append(
            spawn(
                "baseline",
                *SMOKE,
                "--trials",
                "7",
                "--storage",
                url,
                FAKE_TRAIN_SECONDS=0.5,
                SWEEPER_PENDING=pending,
            )
        )
        end = time.monotonic() + window_s
        while time.monotonic() < end and procs[-1].poll() is None:
            waiting = postgres.sql(
                url, "SELECT count(*) FROM pg_locks WHERE locktype = 'advisory' AND NOT granted"
            )
            stored = postgres.sql(url, "SELECT count(*) FROM trials")
            if waiting[0][0] or stored[0][0] > 3:
                break
            time.sleep(0.05)
        else:
            raise AssertionError("the baseline never asked for a trial inside the import's window")
        return real(*args, **kwargs)

    monkeypatch.setattr(db, "import_results", held)


def test_an_import_and_a_sweep_of_one_study_never_give_two_trials_one_number(
    postgres, files, monkeypatch, tmp_path
):
    three, six = files
    theirs = _file_runs(six)
    outcomes = Counter()
    for i in range(ROUNDS):
        url = postgres.create_database()
        code, out = invoke(
            "import", str(three), "--storage", url
        )  # the same study, its first 3 trials
        assert code == 0, out
        procs: list = []
        with monkeypatch.context() as m:
            _held_import(m, postgres, url, procs, tmp_path / "pending")
            code, out = invoke("import", str(six), "--storage", url)
        ((rc, text),) = finish(procs)
        assert code in (0, 2) and rc == 0, (i, code, out, rc, text)
        if code == 2:  # refused: one line, nothing of it written
            assert len(out.strip().splitlines()) == 1 and "nothing" in out, (i, out)
        outcomes[code] += 1
        ts = trials(url, BASELINE)
        numbers = [t.number for t in ts]
        assert sorted(numbers) == list(range(len(ts))), (
            i,
            Counter(numbers),
        )  # one trial per number
        complete = [t for t in ts if t.state == TrialState.COMPLETE]
        assert len(complete) == len(ts) == 7, (
            i,
            Counter(t.state.name for t in ts),
        )  # nothing RUNNING or FAIL
        df = rows(url, study_name=BASELINE)
        for t in complete:  # every trial with its 4 agents, whose mean is its value
            mine = df[df.trial_number == t.number]
            assert sorted(mine.seed) == sorted(t.user_attrs["seeds"]), (i, t.number)
            assert t.value == pytest.approx(mine.final_return.mean())
        assert len(df) == 4 * len(complete)  # and no other agent
        stored = Counter(zip(df.study_name, df.trial_number, df.seed, df.final_return))
        if code == 0:  # none of the file's agents lost
            assert not theirs - stored, (i, theirs - stored)
        params = {json.dumps(t.params, sort_keys=True) for t in complete}
        assert len(params) == len(complete)  # no trial trained twice
    assert outcomes[0] + outcomes[2] == ROUNDS
