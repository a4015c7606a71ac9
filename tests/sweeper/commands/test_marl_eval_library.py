"""The marl-eval round trip against the REAL marl-eval (id-marl-eval 0.0.4, in its own venv
``.venv-marl-eval/``, made by ``bash benchmarks/peers/marl_eval/setup.sh``; ``.ci/run`` makes it).

A hand-built storage (``db.RunRecord``s, no training) is exported with ``sweeper export --format
marl-eval``; marl-eval's own ``data_process_pipeline`` and ``create_matrices_for_rliable`` read the
file in a subprocess of that venv, and rliable's IQM and mean of its matrices are compared with
what ``sweeper report --bounds finals`` computes from the same storage. Point estimates only (the
intervals are bootstraps of different draws); marl-eval divides by ``max - min + 1e-6``, hence the
relative tolerance. The storage also holds sweep agents outside the finals' range, so the report's
default bounds (every agent) give other numbers, which is checked too: the test can tell them apart.
"""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pandas as pd
import pytest

import db
from tests.sweeper.workers import REPO
from tests.unavailable import unavailable

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

PEER = REPO / ".venv-marl-eval" / "bin" / "python"
SETUP = "bash benchmarks/peers/marl_eval/setup.sh"
SCRIPT = REPO / "tests" / "sweeper" / "marl_eval_peer.py"
TOL = dict(rel=1e-5, abs=1e-6)


def _peer() -> str:
    if not PEER.exists():
        message = f"marl-eval's venv {PEER.parent.parent} is missing: run `{SETUP}` (.ci/run does)"
        unavailable(message)
    return str(PEER)


def _record(task, suite, method, seed, final, evals, phase="final"):
    return db.RunRecord(
        study_name=f"{task}/{method}",
        trial_number=None if phase == "final" else 0,
        task=task,
        suite=suite,
        method=method,
        phase=phase,
        seed=seed,
        hyperparameters={"actor_lr": 3e-4},
        total_timesteps=4096,
        final_return=final,
        status="ok",
        wall_seconds=1.0,
        evaluations=evals,
    )


def _storage(tmp_path) -> str:
    """MinAtar (breakout, freeway; three methods, five seeds) and the sanity suite (cartpole; four
    methods, four seeds, each with an initial evaluation at env step 0), plus sweep agents."""
    rng = np.random.default_rng(7)
    records = []
    minatar = {"baseline": 0.4, "outer-lr": 0.6, "outer-nesterov": 0.5}
    for task, scale, batch in (("breakout", 10.0, 1024), ("freeway", 30.0, 1536)):
        for method, quality in minatar.items():
            for seed in range(1_000_000, 1_000_005):
                final = float(scale * (quality + rng.normal(0, 0.15)))
                evals = tuple(
                    (batch * k, float(final * k / 4 + rng.normal(0, 0.5))) for k in (1, 2, 3)
                )
                records.append(_record(task, "minatar", method, seed, final, evals))
        records.append(
            _record(task, "minatar", "baseline", 3, 3 * scale, ((batch, 0.0),), phase="sweep")
        )
    for method, quality in {
        "baseline": 0.5,
        "outer-lr": 0.7,
        "outer-nesterov": 0.45,
        "biased-init": 0.6,
    }.items():
        for seed in range(1_000_000, 1_000_004):
            final = float(200 * (quality + rng.normal(0, 0.1)))
            evals = ((0, float(rng.uniform(15, 25))), (2048, final / 2), (4096, float(final * 0.9)))
            records.append(_record("cartpole", "sanity", method, seed, final, evals))
    records.append(
        _record("cartpole", "sanity", "baseline", 3, 500.0, ((2048, 9.0),), phase="sweep")
    )
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    with db.ResultsDB.open(url) as r:
        r.add_runs(records)
    return url


def test_marl_eval_gives_the_reports_numbers(cli, tmp_path):
    peer = _peer()
    url = _storage(tmp_path)
    exported = tmp_path / "finals.json"
    code, msg = cli("export", str(exported), "--format", "marl-eval", "--storage", url)
    assert code == 0 and "exported 46 final agents" in msg, msg
    data = json.loads(exported.read_text())
    agent = data["sanity"]["cartpole"]["baseline"]["seed_1000000"]
    assert list(agent) == [
        "step_0",
        "step_1",
        "step_2",
        "absolute_metrics",
    ]  # step_0: the initial evaluation
    assert agent["step_0"]["step_count"] == 0 and list(agent["absolute_metrics"]) == [
        "episode_return"
    ]
    for bounds in ("finals", "data"):
        code, msg = cli(
            "report",
            "--storage",
            url,
            "--out",
            str(tmp_path / bounds),
            "--bounds",
            bounds,
            "--reps",
            "50",
        )
        assert code == 0, msg

    run = subprocess.run(
        [peer, str(SCRIPT), str(exported)],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ, MPLBACKEND="Agg"),
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    theirs = json.loads(run.stdout.strip().splitlines()[-1])
    assert set(theirs) == {"minatar", "sanity"}
    # the metric's name: marl-eval's matrices are mean_episode_return and its normalised form
    assert theirs["minatar"]["matrices"] == ["mean_episode_return", "mean_norm_episode_return"]

    ours = pd.read_csv(tmp_path / "finals" / "metrics.csv").set_index(
        ["suite", "method", "metric"]
    )["point"]
    minatar = theirs["minatar"]["methods"]
    assert sorted(minatar) == ["baseline", "outer-lr", "outer-nesterov"]
    for method, got in minatar.items():
        assert got["shape"] == [5, 2]  # runs x tasks
        assert got["iqm"] == pytest.approx(ours[("minatar", method, "iqm")], **TOL), method
        assert got["mean"] == pytest.approx(ours[("minatar", method, "mean")], **TOL), method

    # the curves: marl-eval's k-th logged step is the report's (k+1)-th evaluation index
    curves = pd.read_csv(tmp_path / "finals" / "sample_efficiency.csv")
    for method, got in minatar.items():
        mine = curves[(curves["suite"] == "minatar") & (curves["method"] == method)].sort_values(
            "eval_index"
        )
        assert got["curve_iqm"] == pytest.approx(mine["point"].tolist(), **TOL), method
    # marl-eval's x axis: k times the mean step interval (from 0), so its first point, the evaluation
    # after one interval, is drawn at 0 (README, "marl-eval"); the interval itself is the storage's
    assert theirs["minatar"]["evaluation_interval"] == pytest.approx((1024 + 1536) / 2)

    # the sanity suite (not aggregated by the report): its one task's row of the per-task table
    tasks = pd.read_csv(tmp_path / "finals" / "task_finals.csv")
    tasks = tasks[tasks["task"] == "cartpole"].set_index(["method", "scale", "metric"])["point"]
    sanity = theirs["sanity"]["methods"]
    assert sorted(sanity) == ["baseline", "biased-init", "outer-lr", "outer-nesterov"]
    for method, got in sanity.items():
        assert got["shape"] == [4, 1]
        assert got["iqm"] == pytest.approx(tasks[(method, "normalised", "iqm")], **TOL), method
        assert got["mean"] == pytest.approx(tasks[(method, "normalised", "mean")], **TOL), method
        assert got["raw_iqm"] == pytest.approx(tasks[(method, "raw", "iqm")], rel=1e-12), method
        assert got["raw_mean"] == pytest.approx(tasks[(method, "raw", "mean")], rel=1e-12), method
        assert len(got["curve_iqm"]) == 3  # step_0 (the initial evaluation), step_1, step_2

    # the report's default bounds (every sweep and final agent) are another normalisation
    default = pd.read_csv(tmp_path / "data" / "metrics.csv").set_index(
        ["suite", "method", "metric"]
    )["point"]
    gaps = [
        abs(got["iqm"] - default[("minatar", method, "iqm")]) for method, got in minatar.items()
    ]
    assert min(gaps) > 0.01, gaps
