"""``baseline --pruner none|median|hyperband`` (issue 25, item 4), with the instant fake trainer,
whose agents' learning curves rise linearly to their final return (a hash of configuration and
seed): a trial with a low final return is low at every evaluation, which a pruner can see.

A pruned trial stops training at an evaluation boundary (the fake logs the segments it trains),
ends PRUNED with the evaluations it trained as Optuna intermediate values and no rows, and
``--trials`` still counts COMPLETE trials exactly. ``none`` (the default) changes nothing.
"""

import json
import sqlite3
import statistics
from collections import Counter

import optuna
import pytest
from optuna.trial import TrialState

from sweeper.state import pruning
from tests.sweeper.conftest import TINY_SETS, invoke, with_sets
from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train

QUICK_EVALS = 8  # the quick preset's evaluations per agent


@pytest.fixture
def fake(monkeypatch, tmp_path):
    """The fake trainer in this process; returns the file where it logs each segment it trains."""
    from sweeper.execution import runner

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setattr(runner, "prepare", fake_prepare)
    log = tmp_path / "segments.log"
    monkeypatch.setenv("FAKE_SEGMENTS_LOG", str(log))
    return log


def _study(url: str) -> optuna.Study:
    return optuna.load_study(study_name="cartpole/baseline", storage=url)


def _segments(log) -> Counter:
    """Segments trained per batch, keyed by its seeds (comma separated)."""
    if not log.exists():
        return Counter()
    return Counter(line.split()[0] for line in log.read_text().splitlines())


def _seeds_key(trial) -> str:
    return ",".join(str(s) for s in trial.user_attrs["seeds"])


def _run_rows(url: str) -> list[tuple]:
    with sqlite3.connect(url.removeprefix("sqlite:///")) as c:
        return c.execute(
            "SELECT trial_number, seed, final_return, status FROM runs ORDER BY trial_number, seed"
        ).fetchall()


def _baseline(url: str, trials: int, *extra: str, preset: str = "quick") -> tuple[int, str]:
    return invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            str(trials),
            "--preset",
            preset,
            "--storage",
            url,
            "--quiet",
            *extra,
        )
    )


@pytest.mark.integration
def test_median_prunes_bad_trials_early_and_the_target_counts_complete_ones(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = _baseline(url, 12, "--pruner", "median")
    assert code == 0, out
    study = _study(url)
    trials = sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    states = Counter(t.state for t in trials)
    assert states[TrialState.COMPLETE] == 12 and states[TrialState.PRUNED] >= 3, states
    assert set(states) == {TrialState.COMPLETE, TrialState.PRUNED}  # none left RUNNING, none FAILed
    assert study.user_attrs["pruner"] == "median"
    assert all(
        t.state == TrialState.COMPLETE for t in trials[: pruning.MEDIAN_STARTUP_TRIALS]
    )  # the warm-up
    trained = _segments(fake)
    warmup = QUICK_EVALS // 4
    for t in trials:
        if t.state == TrialState.COMPLETE:
            assert (
                trained[_seeds_key(t)] == QUICK_EVALS and len(t.intermediate_values) == QUICK_EVALS
            )
            continue
        k = len(t.intermediate_values)
        assert warmup <= k < QUICK_EVALS, (
            t.intermediate_values
        )  # stopped at an evaluation after the warm-up
        assert (
            trained[_seeds_key(t)] == k
        )  # in this process it stops exactly where the pruner said so
        assert (
            t.value == t.intermediate_values[max(t.intermediate_values)]
        )  # Optuna's value of a PRUNED trial
        # Optuna's median rule at the k-th evaluation over the trials COMPLETE before it (one at a time here)
        earlier = [c for c in trials if c.state == TrialState.COMPLETE and c.number < t.number]
        at_k = statistics.median(
            c.intermediate_values[sorted(c.intermediate_values)[k - 1]] for c in earlier
        )
        assert max(t.intermediate_values.values()) < at_k
    rows = _run_rows(url)  # only the trained agents: 4 per COMPLETE trial, none of the pruned ones
    complete = {t.number for t in trials if t.state == TrialState.COMPLETE}
    assert {r[0] for r in rows} == complete and len(rows) == 4 * len(complete)
    assert sum(trained.values()) < QUICK_EVALS * len(
        trials
    )  # fewer env steps than training every trial
    code, out = invoke(
        "status", "--storage", url, "--json"
    )  # status counts them apart from the failed
    (row,) = json.loads(out)
    assert code == 0 and (row["pruned"], row["failed"], row["complete"]) == (
        states[TrialState.PRUNED],
        0,
        12,
    ), row


@pytest.mark.integration
def test_hyperband_prunes_at_its_rungs(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = _baseline(url, 6, "--pruner", "hyperband")
    assert code == 0, out
    trials = _study(url).get_trials(deepcopy=False)
    states = Counter(t.state for t in trials)
    assert states[TrialState.COMPLETE] == 6 and states[TrialState.PRUNED] >= 1, states
    trained = _segments(fake)
    for t in trials:
        assert any(k.startswith("completed_rung_") for k in t.system_attrs), (
            t.system_attrs
        )  # Optuna's record
        if t.state == TrialState.PRUNED:
            assert trained[_seeds_key(t)] == len(t.intermediate_values) < QUICK_EVALS


@pytest.mark.integration
def test_worker_processes_stop_a_pruned_trial_early(fake, tmp_path, monkeypatch):
    """``--workers K``: the coordinator decides, the worker stops at its next evaluation boundary;
    every evaluation it trained is in the trial's intermediate values."""
    from sweeper.commands import sweep  # noqa: F401  (the CLI's modules, as a command loads them)
    from sweeper.execution.pool import ProcessExecutor
    from sweeper.stages import protocol as sweeps
    from sweeper.state.storage import open_storage

    monkeypatch.setenv("FAKE_TRAIN_SECONDS", "1.6")  # 0.2 s per evaluation: a stop arrives in time
    url = f"sqlite:///{tmp_path / 's.db'}"
    options = sweeps.SweepOptions(
        preset="quick",
        pruner="median",
        sets=tuple(sorted((k, int(v)) for k, v in (s.split("=") for s in TINY_SETS))),
    )
    with (
        open_storage(url) as st,
        ProcessExecutor(2, train=fake_train, capacity=fake_capacity) as ex,
    ):
        sweeps.run_baseline(st, "cartpole", 10, options, executor=ex)
    trials = _study(url).get_trials(deepcopy=False)
    states = Counter(t.state for t in trials)
    assert states[TrialState.COMPLETE] == 10 and states[TrialState.PRUNED] >= 1, states
    assert set(states) == {TrialState.COMPLETE, TrialState.PRUNED}
    trained = _segments(fake)
    pruned = [t for t in trials if t.state == TrialState.PRUNED]
    for t in pruned:
        assert trained[_seeds_key(t)] == len(t.intermediate_values)
    assert any(trained[_seeds_key(t)] < QUICK_EVALS for t in pruned), {
        t.number: trained[_seeds_key(t)] for t in pruned
    }
    assert {r[0] for r in _run_rows(url)} == {
        t.number for t in trials if t.state == TrialState.COMPLETE
    }


@pytest.mark.integration
def test_none_is_the_default_records_none_and_changes_nothing(fake, tmp_path, monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("--pruner none made a pruner")

    monkeypatch.setattr(pruning, "TrialPruner", refuse)
    default, explicit = f"sqlite:///{tmp_path / 'a.db'}", f"sqlite:///{tmp_path / 'b.db'}"
    assert _baseline(default, 8)[0] == 0
    assert _baseline(explicit, 8, "--pruner", "none")[0] == 0

    def facts(url):
        study = _study(url)
        return (
            [
                (t.number, t.state, t.params, t.value, t.intermediate_values, t.user_attrs["seeds"])
                for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
            ],
            _run_rows(url),
        )

    assert facts(default) == facts(explicit)
    trials, rows = facts(default)
    assert [t[1] for t in trials] == [TrialState.COMPLETE] * 8 and len(rows) == 32
    assert _study(default).user_attrs["pruner"] == "none" == _study(explicit).user_attrs["pruner"]
    trained = _segments(
        fake
    )  # both runs trained the same 8 trials (the same seeds), every evaluation
    assert len(trained) == 8 and set(trained.values()) == {2 * QUICK_EVALS}, trained


def test_a_bad_pruner_exits_2_naming_the_allowed_ones(fake, tmp_path):
    db = tmp_path / "s.db"
    for command in (["baseline", "--trials", "2"], ["pipeline"]):
        code, out = invoke(
            *command,
            "--task",
            "cartpole",
            "--preset",
            "smoke",
            "--storage",
            f"sqlite:///{db}",
            "--pruner",
            "asha",
            "--quiet",
        )
        assert code == 2 and "--pruner 'asha'" in out and "none | median | hyperband" in out, out
        assert len(out.strip().splitlines()) == 1 and "Traceback" not in out
    assert not db.exists()  # refused before the storage was opened


@pytest.mark.integration
def test_another_pruner_on_a_rerun_is_refused(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert _baseline(url, 2, preset="smoke")[0] == 0
    before = len(_study(url).trials)
    code, out = _baseline(url, 4, "--pruner", "median", preset="smoke")
    assert code == 2 and "pruner='none', not 'median'" in out, out
    assert len(_study(url).trials) == before and _study(url).user_attrs["pruner"] == "none"
    assert (
        _baseline(url, 3, "--pruner", "none", preset="smoke")[0] == 0
    )  # the study's own pruner resumes it


def test_pipeline_passes_the_pruner_to_its_baseline(fake, tmp_path, monkeypatch):
    from sweeper.errors import UsageError
    from sweeper.stages import protocol

    seen = []

    def baseline_only(
        storage, task, trials, options, *args, **kwargs
    ):  # the pipeline's first stage, then stop
        seen.append(options)
        raise UsageError("stop here")

    monkeypatch.setattr(protocol, "run_baseline", baseline_only)
    for extra, expected in (([], "none"), (["--pruner", "hyperband"], "hyperband")):
        code, out = invoke(
            *with_sets(
                "pipeline",
                "--task",
                "cartpole",
                "--preset",
                "smoke",
                "--storage",
                f"sqlite:///{tmp_path / 's.db'}",
                "--quiet",
                *extra,
            )
        )
        assert code == 2 and "stop here" in out, out
        assert seen[-1].pruner == expected


@pytest.mark.integration
def test_a_trial_that_trained_every_evaluation_is_complete_with_its_agents_at_two_workers(
    fake, tmp_path, monkeypatch
):
    """``--pruner median --workers 2`` with the instant fake trainer: a worker process trains every
    evaluation of a trial before the coordinator's stop reaches it. Such a trial was told PRUNED and
    its agents thrown away; it is COMPLETE with its 4 agents now, and a PRUNED trial is one that
    stopped before its last evaluation (no rows, what it trained as its intermediate values)."""
    from sweeper.commands import sweep  # noqa: F401  (the CLI's modules, as a command loads them)
    from sweeper.execution.pool import ProcessExecutor
    from sweeper.stages import protocol as sweeps
    from sweeper.state.storage import open_storage

    monkeypatch.setenv("FAKE_TRAIN_SECONDS", "0")
    stopped: list[int] = []
    decide = pruning.TrialPruner.should_prune

    def noted(self, storage, study, number, curve):
        stop = decide(self, storage, study, number, curve)
        if stop:
            stopped.append(number)
        return stop

    monkeypatch.setattr(pruning.TrialPruner, "should_prune", noted)
    url = f"sqlite:///{tmp_path / 's.db'}"
    options = sweeps.SweepOptions(
        preset="quick",
        pruner="median",
        sets=tuple(sorted((k, int(v)) for k, v in (s.split("=") for s in TINY_SETS))),
    )
    with (
        open_storage(url) as st,
        ProcessExecutor(2, train=fake_train, capacity=fake_capacity) as ex,
    ):
        sweeps.run_baseline(st, "cartpole", 12, options, executor=ex)
    assert stopped, "the pruner never said stop: nothing was checked"
    trials = _study(url).get_trials(deepcopy=False)
    states = Counter(t.state for t in trials)
    assert states[TrialState.COMPLETE] == 12, states
    assert set(states) <= {TrialState.COMPLETE, TrialState.PRUNED}, states
    trained = _segments(fake)
    for t in trials:
        if trained[_seeds_key(t)] == QUICK_EVALS:
            assert t.state == TrialState.COMPLETE, (t.number, t.state)
            assert len(t.intermediate_values) == QUICK_EVALS
        else:
            assert t.state == TrialState.PRUNED, (t.number, t.state, trained[_seeds_key(t)])
            assert len(t.intermediate_values) == trained[_seeds_key(t)] < QUICK_EVALS
    rows = _run_rows(url)
    complete = {t.number for t in trials if t.state == TrialState.COMPLETE}
    assert {r[0] for r in rows} == complete and len(rows) == 4 * len(complete)
