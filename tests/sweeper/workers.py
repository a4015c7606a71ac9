"""Helpers of the concurrency and recovery tests: sweeper processes with the instant fake trainer
(``tests/sweeper/fake_trainer.py``), and the exactly-once checks of a storage's contents."""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections import Counter
from pathlib import Path

import optuna
from optuna.trial import TrialState

import db
from studies import methods as M
from studies import search_space as S
from sweeper.execution.jobs import NO_FINITE_EVALUATION
from tests.sweeper import warm

REPO = Path(__file__).resolve().parents[2]
SMOKE = ["--task", "cartpole", "--preset", "smoke", "--quiet"]


def env(**extra: object) -> dict[str, str]:
    out = dict(
        os.environ, PYTHONPATH=str(REPO)
    )  # the session's compilation cache too (tests/conftest.py)
    out.update({k: str(v) for k, v in extra.items()})
    return out


def spawn(*args: str, cold: bool = warm.COLD, **extra: object):
    """A ``sweeper`` process with the fake trainer; ``extra`` become environment variables.
    Forked from the warm server (``tests/sweeper/warm.py``), or started cold (``cold``): its
    output, stdout and stderr together, comes from ``communicate``."""
    return warm.start("tests.sweeper.fake_trainer", list(args), env(**extra), str(REPO), cold)


def finish(procs: list[subprocess.Popen], timeout: float = 240) -> list[tuple[int, str]]:
    out = []
    for p in procs:
        text, _ = p.communicate(timeout=timeout)
        out.append((p.returncode, text))
    return out


def run(
    *args: str, timeout: float = 240, cold: bool = warm.COLD, **extra: object
) -> tuple[int, str]:
    return finish([spawn(*args, cold=cold, **extra)], timeout)[0]


def wait_for(predicate, timeout: float = 60, every: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError("condition not reached in time")


def trials(url: str, name: str) -> list[optuna.trial.FrozenTrial]:
    """The study's trials; none while it does not exist yet. Opening a storage that a command is
    creating at that moment can collide with it (both create Optuna's tables and write its schema
    version, without the file lock the commands hold on SQLite): none then too, as the next poll
    sees it made. Only those two collisions count as none; any other error is raised."""
    import sqlalchemy.exc

    try:
        return optuna.load_study(study_name=name, storage=db.resolve_url(url)).get_trials()
    except (KeyError, sqlalchemy.exc.IntegrityError):
        return []
    except sqlalchemy.exc.OperationalError as e:
        if "already exists" in str(e):
            return []
        raise


def running(url: str, name: str) -> list[optuna.trial.FrozenTrial]:
    return [t for t in trials(url, name) if t.state == TrialState.RUNNING]


def training(url: str, name: str) -> list[optuna.trial.FrozenTrial]:
    """RUNNING trials fully made (leased, attributes set): their worker is training them."""
    return [t for t in running(url, name) if "owner" in t.user_attrs]


def rows(url: str, **kw) -> object:
    with db.ResultsDB.open(url, create=False) as r:
        return r.runs_frame(**kw)


def _done(t: optuna.trial.FrozenTrial) -> bool:
    return t.state == TrialState.COMPLETE or (
        t.state == TrialState.FAIL and t.user_attrs.get("failure") == NO_FINITE_EVALUATION
    )


def check_baseline(url: str, n: int, task: str = "cartpole") -> None:
    """Exactly ``n`` COMPLETE trials with ``n`` distinct configurations, nothing RUNNING, 4 rows per
    finished trial and no row of any other trial."""
    name = f"{task}/baseline"
    ts = trials(url, name)
    complete = [t for t in ts if t.state == TrialState.COMPLETE]
    assert len(complete) == n, Counter(t.state.name for t in ts)
    assert not [t for t in ts if t.state == TrialState.RUNNING]
    configs = {json.dumps(t.user_attrs["hyperparameters"], sort_keys=True) for t in complete}
    assert len(configs) == n
    _check_rows(url, name, ts)


def _check_rows(url: str, name: str, ts: list[optuna.trial.FrozenTrial]) -> None:
    df = rows(url, study_name=name)
    done = {t.number: t for t in ts if _done(t)}
    per_trial = df.groupby("trial_number").size().to_dict()
    assert set(per_trial) == set(done), (
        sorted(per_trial),
        sorted(done),
    )  # no orphan rows, none missing
    assert all(count == S.SEEDS_PER_TRIAL for count in per_trial.values()), per_trial
    for number, group in df.groupby("trial_number"):
        assert sorted(group.seed) == sorted(done[number].user_attrs["seeds"])


def check_grid(url: str, method: str, task: str = "cartpole", stride: int = 1) -> None:
    """Every grid point done exactly once, 4 rows each, nothing RUNNING."""
    name = f"{task}/{method}"
    ts = trials(url, name)
    assert not [t for t in ts if t.state == TrialState.RUNNING]
    done = Counter(t.user_attrs["grid_id"] for t in ts if _done(t))
    points = M.GRIDS[method].points(stride)
    assert sorted(done) == list(range(len(points))) and set(done.values()) == {1}, done
    axes = [a for a, _ in M.GRIDS[method].axes]
    got = sorted(tuple(t.params[a] for a in axes) for t in ts if _done(t))
    assert got == sorted(tuple(p[a] for a in axes) for p in points)
    _check_rows(url, name, ts)


def check_finals(url: str, methods: list[str], seeds: int, task: str = "cartpole") -> None:
    finals = rows(url, phase="final")
    for m in methods:
        got = sorted(finals[finals.study_name == f"{task}/{m}"].seed)
        assert got == [S.FINAL_SEED_START + i for i in range(seeds)], (m, got)
