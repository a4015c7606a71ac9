"""An instant stand-in for ``sweeper.execution.runner.train``, for race and recovery tests.

Agents get made-up but deterministic results: the final return is a function of the configuration
and the seed, so distinct configurations and seeds are visible in the rows. Environment variables
shape it (they reach subprocesses too):

* ``FAKE_TRAIN_SECONDS``: wall time of one batch (spread over its segments, which report
  progress), default 0;
* ``FAKE_NO_SCORE_ABOVE``: agents whose ``outer_lr`` exceeds this never have a finite
  evaluation (final return None, status 'diverged');
* ``FAKE_NO_SCORE``: ``1`` makes every agent so;
* ``FAKE_DIVERGE_LATE_ABOVE``: agents whose ``outer_lr`` exceeds this diverge after their first
  evaluation: status 'diverged', a step recorded, but a finite final return (their best earlier);
* ``FAKE_CAPACITY``: the units per program that ``fake_capacity`` answers (``--chunk auto``),
  default 40 (a whole smoke grid, as the fixed default was);
* ``FAKE_CAPACITY_SECONDS``: how long ``fake_capacity`` takes (a real measurement compiles);
* ``FAKE_SEGMENTS_LOG``: a file that gets a line per evaluation segment trained (a pruned batch
  stops early: ``--pruner``);
* ``FAKE_EVENTS_LOG``: a file that gets a line per training start and end and per ``fake_prepare``
  (event, pid, main thread or not, time).
* ``FAKE_ASK_LOG``: a file that gets a line per Optuna ``Study.ask`` and per baseline suggestion
  of the command (pid, study, trial number, CPU seconds, wall seconds, ``ask`` | ``suggest``):
  TPE's own cost, apart from the orchestration's (``benchmarks/rehearse.py``).

``python -m tests.sweeper.fake_trainer ARGS...`` runs the ``sweeper`` CLI with the fake in place
(with ``SWEEPER_REAL_TRAINER=1``, with the real trainer: the same process setup for real runs).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time

from agents.results import AgentResult, BatchResult, Capacity, DeviceBudget


def _score(values: dict, seed: int) -> float:
    digest = hashlib.sha256((json.dumps(values, sort_keys=True) + str(seed)).encode()).digest()
    return int.from_bytes(digest[:4], "little") / 2**32 * 100.0


def fake_train(
    configs, seeds, on_segment=None, checkpoint_path=None, level=None, program_steps=None
) -> BatchResult:
    from sweeper.execution import runner

    static = runner.static_of(configs[0])
    delay = float(os.environ.get("FAKE_TRAIN_SECONDS", "0") or 0)
    limit = os.environ.get("FAKE_NO_SCORE_ABOVE")
    none = os.environ.get("FAKE_NO_SCORE") == "1"
    late = os.environ.get("FAKE_DIVERGE_LATE_ABOVE")
    steps = [static.batch_size * static.iters_per_eval * (i + 1) for i in range(static.evals)]
    agents = []
    for cfg, seed in zip(configs, seeds):
        unscored = none or (limit is not None and cfg.values["outer_lr"] > float(limit))
        diverged = unscored or (late is not None and cfg.values["outer_lr"] > float(late))
        final = None if unscored else _score(cfg.values, seed)
        returns = [None if unscored else final * (i + 1) / len(steps) for i in range(len(steps))]
        if diverged and not unscored:
            returns = [final] + [None] * (len(steps) - 1)
        agents.append(
            AgentResult(
                seed=int(seed),
                final_return=final,
                status="diverged" if diverged else "ok",
                eval_steps=tuple(steps),
                eval_returns=tuple(returns),
                diverged_step=(steps[0] + 1 if not unscored else steps[0]) if diverged else None,
            )
        )
    _log("train-start")
    for i, step in enumerate(steps):  # each evaluation reports the agents' returns of their curves
        time.sleep(delay / static.evals)
        _log_segment(seeds, i + 1, static.evals)
        if on_segment is not None:
            on_segment(
                runner.SegmentProgress(
                    i + 1, static.evals, step, tuple(a.eval_returns[i] for a in agents)
                )
            )
    used = static.used_timesteps
    _log("train-end")
    return BatchResult(tuple(agents), used, 1e6, 0.0, delay)


def _log_segment(seeds, segment: int, segments: int) -> None:
    """``FAKE_SEGMENTS_LOG``: one line per evaluation segment trained: the batch's seeds (comma
    separated), the segment (1-based) and the segments of its budget."""
    path = os.environ.get("FAKE_SEGMENTS_LOG")
    if path:
        with open(path, "a") as f:
            f.write(f"{','.join(str(int(s)) for s in seeds)} {segment} {segments}\n")


def fake_capacity(cfg, agents_per_unit: int) -> Capacity:
    """A stand-in for ``sweeper.execution.runner.capacity``: no compile, instant unless
    ``FAKE_CAPACITY_SECONDS`` makes it take as long as a real measurement (which compiles)."""
    time.sleep(float(os.environ.get("FAKE_CAPACITY_SECONDS", "0") or 0))
    units = int(os.environ.get("FAKE_CAPACITY", "40") or 40)
    return Capacity(
        units,
        agents_per_unit,
        1 << 20,
        DeviceBudget("cpu", 1, units * agents_per_unit << 20, "fake"),
    )


def _log(event: str) -> None:
    path = os.environ.get("FAKE_EVENTS_LOG")
    if path:
        import threading

        main = threading.current_thread() is threading.main_thread()
        with open(path, "a") as f:
            f.write(f"{event} {os.getpid()} {'main' if main else 'thread'} {time.time():.6f}\n")


def fake_prepare(configs, agents: int, program_steps=None) -> float:
    """A stand-in for ``sweeper.execution.runner.prepare`` that only notes when it ran (``FAKE_EVENTS_LOG``)."""
    _log("prepare")
    return 0.0


def fake_calibration_for(task, sets, recalibrate=False, on_measure=lambda task: None):
    """A stand-in for the budget's ``calibration_for`` where the fake trains: the fake's own,
    instant machine, so a sweep is priced without measuring anything (a real calibration starts a
    process and compiles) and whatever this host has cached (a test that prices with a calibration
    seeds one and puts the real ``calibration_for`` back)."""
    from sweeper.execution.calibrations import Calibration

    return Calibration(
        task=task,
        host="fake",
        device="cpu x1",
        compile_seconds=0.0,
        train_rate=1e12,
        episode_cost=0.0,
        agents=4,
        timesteps=4096,
    )


def install() -> None:
    from sweeper.commands import budget
    from sweeper.cost import budget as pricing
    from sweeper.execution import runner

    runner.train = fake_train
    runner.capacity = fake_capacity
    runner.prepare = fake_prepare
    budget.calibration_for = pricing.calibration_for = fake_calibration_for
    if os.environ.get("FAKE_ASK_LOG"):
        _time_asks(os.environ["FAKE_ASK_LOG"])


def _time_asks(path: str) -> None:
    """Log TPE's cost per baseline trial: Optuna's ``Study.ask`` and the suggestion of the trial's
    parameters (``stages.baseline.suggest_baseline``: TPE samples each parameter there), one line
    each: pid, study, trial number, CPU s, wall s, ``ask`` | ``suggest``."""
    import optuna

    from sweeper.stages import baseline

    def log(study: str, number: int, cpu: float, wall: float, what: str) -> None:
        with open(path, "a") as f:
            f.write(
                f"{os.getpid()} {study} {number} {time.process_time() - cpu:.6f} "
                f"{time.perf_counter() - wall:.6f} {what}\n"
            )

    ask, suggest = optuna.study.Study.ask, baseline.suggest_baseline

    def timed_ask(self, *args, **kwargs):
        cpu, wall = time.process_time(), time.perf_counter()
        trial = ask(self, *args, **kwargs)
        log(self.study_name, trial.number, cpu, wall, "ask")
        return trial

    def timed_suggest(trial, *args, **kwargs):
        cpu, wall = time.process_time(), time.perf_counter()
        values = suggest(trial, *args, **kwargs)
        log(trial.study.study_name, trial.number, cpu, wall, "suggest")
        return values

    optuna.study.Study.ask = timed_ask
    baseline.suggest_baseline = timed_suggest


if __name__ == "__main__":
    if os.environ.get("SWEEPER_REAL_TRAINER") != "1":
        install()
    from sweeper.commands.app import main

    main(sys.argv[1:])
