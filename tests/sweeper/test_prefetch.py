"""``--prefetch``: the next trial's program compiles on another thread while one trains, and
nothing about exactly-once changes (the fake trainer stands in for training)."""

import threading
import time

import optuna
import pytest
from optuna.trial import TrialState

from sweeper import runner, sweeps
from sweeper.jobs import InlineExecutor
from sweeper.storage import open_storage
from tests.sweeper.conftest import TINY_SETS
from tests.sweeper.fake_trainer import fake_train

OPTIONS = sweeps.SweepOptions(preset="smoke", sets=tuple(sorted(
    (k, int(v)) for k, v in (s.split("=") for s in TINY_SETS))))


@pytest.fixture
def events(monkeypatch):
    log: list[tuple] = []

    def train(cfgs, seeds, on_segment=None, checkpoint_path=None, **kw):
        log.append(("train start", cfgs[0].values["num_envs"], time.monotonic()))
        time.sleep(0.3)
        out = fake_train(cfgs, seeds, on_segment)
        log.append(("train end", cfgs[0].values["num_envs"], time.monotonic()))
        return out

    def prepare(cfgs, agents, program_steps=None):
        log.append(("prepare", threading.current_thread() is threading.main_thread(), time.monotonic()))
        return 0.0

    monkeypatch.setattr(runner, "train", train)
    monkeypatch.setattr(runner, "prepare", prepare)
    return log


def _trials(url: str) -> list:
    return optuna.load_study(study_name="cartpole/baseline", storage=url).get_trials()


def test_the_next_trial_compiles_on_a_thread_while_one_trains(tmp_path, events):
    url = f"sqlite:///{tmp_path / 's.db'}"
    with open_storage(url) as st:
        sweeps.run_baseline(st, "cartpole", 4, OPTIONS, executor=InlineExecutor(prefetch=True))
    trials = _trials(url)
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 4  # exactly the target, none left RUNNING
    prepares = [e for e in events if e[0] == "prepare"]
    assert len(prepares) == 3 and not any(on_main for _, on_main, _ in prepares)  # trials 1-3, off the main thread
    ends = [t for name, _, t in events if name == "train end"]
    for k, (_, _, t) in enumerate(prepares):  # trial k+1 was being compiled before trial k had trained
        assert t < ends[k]
        assert k == 0 or t > ends[k - 1]  # and only once trial k-1 was done: one job waits at a time


def test_without_prefetch_nothing_is_prepared(tmp_path, events):
    url = f"sqlite:///{tmp_path / 's.db'}"
    with open_storage(url) as st:
        sweeps.run_baseline(st, "cartpole", 2, OPTIONS, executor=InlineExecutor(prefetch=False))
    assert [e for e in events if e[0] == "prepare"] == []
    assert [t.state for t in _trials(url)] == [TrialState.COMPLETE] * 2


def test_an_interrupt_releases_the_waiting_trial_too(tmp_path, monkeypatch, events):
    calls = []

    def interrupted(cfgs, seeds, on_segment=None, checkpoint_path=None, **kw):
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "train", interrupted)
    url = f"sqlite:///{tmp_path / 's.db'}"
    with open_storage(url) as st, pytest.raises(KeyboardInterrupt):
        sweeps.run_baseline(st, "cartpole", 4, OPTIONS, executor=InlineExecutor(prefetch=True))
    trials = _trials(url)
    assert len(calls) == 1 and len(trials) == 2  # one training, one waiting
    assert all(t.state == TrialState.FAIL for t in trials)  # both released, neither left RUNNING
    with open_storage(url) as st:  # and the sweep resumes to exactly its target
        monkeypatch.setattr(runner, "train", fake_train)
        sweeps.run_baseline(st, "cartpole", 3, OPTIONS, executor=InlineExecutor(prefetch=True))
    assert sum(t.state == TrialState.COMPLETE for t in _trials(url)) == 3
