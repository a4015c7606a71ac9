"""``--prefetch``: the next trial's program compiles on another thread while one trains, and
nothing about exactly-once changes (the fake trainer stands in for training)."""

import os
import threading
import time

import optuna
import pytest
from optuna.trial import TrialState

from sweeper.execution import runner
from sweeper.execution.jobs import InlineExecutor
from sweeper.stages import protocol as sweeps
from sweeper.state.storage import open_storage
from tests.sweeper.conftest import TINY_SETS
from tests.sweeper.fake_trainer import fake_train

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

OPTIONS = sweeps.SweepOptions(
    preset="smoke", sets=tuple(sorted((k, int(v)) for k, v in (s.split("=") for s in TINY_SETS)))
)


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
        log.append(
            ("prepare", threading.current_thread() is threading.main_thread(), time.monotonic())
        )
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
    assert [t.state for t in trials] == [
        TrialState.COMPLETE
    ] * 4  # exactly the target, none left RUNNING
    prepares = [e for e in events if e[0] == "prepare"]
    assert len(prepares) == 3 and not any(
        on_main for _, on_main, _ in prepares
    )  # trials 1-3, off the main thread
    ends = [t for name, _, t in events if name == "train end"]
    for k, (_, _, t) in enumerate(
        prepares
    ):  # trial k+1 was being compiled before trial k had trained
        assert t < ends[k]
        assert (
            k == 0 or t > ends[k - 1]
        )  # and only once trial k-1 was done: one job waits at a time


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


def _events(path) -> list[tuple[str, int, str, float]]:
    out = []
    for line in path.read_text().splitlines():
        event, pid, thread, t = line.split()
        out.append((event, int(pid), thread, float(t)))
    return out


def test_each_worker_process_compiles_its_next_trial_while_one_trains(tmp_path, monkeypatch):
    from sweeper.execution.pool import ProcessExecutor
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare

    log = tmp_path / "events"
    monkeypatch.setenv("FAKE_EVENTS_LOG", str(log))
    monkeypatch.setenv("FAKE_TRAIN_SECONDS", "1.0")
    url = f"sqlite:///{tmp_path / 's.db'}"
    with (
        open_storage(url) as st,
        ProcessExecutor(
            2, train=fake_train, capacity=fake_capacity, prefetch=True, prepare=fake_prepare
        ) as ex,
    ):
        sweeps.run_baseline(st, "cartpole", 6, OPTIONS, executor=ex)
    assert [t.state for t in _trials(url)] == [
        TrialState.COMPLETE
    ] * 6  # exactly the target, none left RUNNING
    events = _events(log)
    assert len({pid for _, pid, _, _ in events}) == 2 and os.getpid() not in {
        pid for _, pid, _, _ in events
    }
    prepares = [e for e in events if e[0] == "prepare"]
    assert len(prepares) == 6 and all(
        thread == "thread" for _, _, thread, _ in prepares
    )  # off the main thread
    # some trial's program was prepared while its worker was still training the one before
    spans = {pid: [] for _, pid, _, _ in events}
    starts = {}
    for event, pid, _, t in events:
        if event == "train-start":
            starts[pid] = t
        elif event == "train-end":
            spans[pid].append((starts.pop(pid), t))
    assert any(a < t < b for _, pid, _, t in prepares for a, b in spans[pid])


def test_a_dead_worker_gives_back_its_waiting_trial_too(tmp_path, monkeypatch):
    import signal

    from sweeper.execution.pool import ProcessExecutor
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare

    monkeypatch.setenv("FAKE_TRAIN_SECONDS", "2.0")
    url = f"sqlite:///{tmp_path / 's.db'}"
    killed = []

    def kill_once(event: str, fields: dict) -> None:
        if (
            event == "segment" and not killed and len(ex.running()) == 2
        ):  # one training, one waiting
            killed.append(ex._slots[0].process.pid)
            os.kill(killed[0], signal.SIGKILL)

    with (
        open_storage(url) as st,
        ProcessExecutor(
            1, train=fake_train, capacity=fake_capacity, prefetch=True, prepare=fake_prepare
        ) as ex,
    ):
        sweeps.run_baseline(st, "cartpole", 3, OPTIONS, progress=kill_once, executor=ex)
    trials = _trials(url)
    assert killed and sum(t.state == TrialState.COMPLETE for t in trials) == 3
    failed = [t for t in trials if t.state == TrialState.FAIL]
    assert len(failed) == 2 and all(
        t.user_attrs["failure"] == "worker process died" for t in failed
    )
