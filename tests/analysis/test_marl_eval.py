"""``analysis.marl_eval``: the marl-eval layout built from hand-made tables."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from analysis.marl_eval import ABSOLUTE, METRIC, count_agents, marl_eval_data, notes


def _run(
    id_,
    task="hopper",
    suite="brax",
    method="baseline",
    phase="final",
    seed=1_000_000,
    final=10.0,
    status="ok",
):
    return {
        "id": id_,
        "study_name": f"{task}/{method}",
        "trial_number": None,
        "task": task,
        "suite": suite,
        "method": method,
        "phase": phase,
        "seed": seed,
        "hyperparameters": {},
        "total_timesteps": 3000,
        "final_return": final,
        "status": status,
        "wall_seconds": 1.0,
        "created_at": pd.Timestamp("2025-01-01"),
    }


def _evals(rows):
    return pd.DataFrame(rows, columns=["run_id", "step", "mean_return"])


def test_layout_values_and_order():
    runs = pd.DataFrame(
        [
            _run(1, method="outer-lr", seed=1_000_001, final=7.5),
            _run(2, method="outer-lr", seed=1_000_000, final=6.25),
            _run(3, method="baseline", seed=1_000_000, final=5.0),
            _run(4, phase="sweep", seed=3, final=99.0),  # not a final agent
            _run(
                5, seed=1_000_001, final=None, status="failed"
            ),  # infrastructure failure: left out
            _run(6, task="breakout", suite="minatar", seed=1_000_000, final=2.0),
        ]
    )
    # unsorted on purpose, and 11 evaluations for run 3: step_10 must come after step_9 (not after step_1);
    # no evaluation at env step 0 (the trainer evaluates after each interval): the first is step_1
    evals = _evals(
        [
            (1, 2000, 2.0),
            (1, 1000, 1.0),
            (2, 1000, 0.5),
            (2, 2000, 0.75),
            (4, 1000, 50.0),
            (6, 400, 1.5),
        ]
        + [(3, 100 * (11 - i), float(11 - i)) for i in range(11)]
    )
    data = marl_eval_data(runs, evals)

    assert list(data) == ["brax", "minatar"]
    assert list(data["brax"]) == ["hopper"]
    assert list(data["brax"]["hopper"]) == [
        "baseline",
        "outer-lr",
    ]  # the usual method order, not alphabetical
    lr = data["brax"]["hopper"]["outer-lr"]
    assert list(lr) == ["seed_1000000", "seed_1000001"]
    assert (
        METRIC == "episode_return"
    )  # marl-eval makes it mean_episode_return, not mean_mean_episode_return
    assert lr["seed_1000001"] == {
        "step_1": {"step_count": 1000, METRIC: [1.0]},
        "step_2": {"step_count": 2000, METRIC: [2.0]},
        ABSOLUTE: {METRIC: [7.5]},
    }
    assert (
        list(lr["seed_1000001"])[-1] == ABSOLUTE
    )  # marl-eval reads the last key as the absolute metrics
    base = data["brax"]["hopper"]["baseline"]
    assert list(base) == ["seed_1000000"]  # the sweep row and the failed final are not there
    agent = base["seed_1000000"]
    assert list(agent) == [f"step_{i}" for i in range(1, 12)] + [ABSOLUTE]
    assert [agent[f"step_{i}"]["step_count"] for i in range(1, 12)] == [
        100 * i for i in range(1, 12)
    ]
    assert agent["step_11"][METRIC] == [11.0] and agent[ABSOLUTE] == {METRIC: [5.0]}
    assert data["minatar"]["breakout"]["baseline"]["seed_1000000"]["step_1"] == {
        "step_count": 400,
        METRIC: [1.5],
    }
    assert count_agents(data) == 4
    assert not any(
        "null" in line for line in notes(data)
    )  # (its seeds and evaluations are uneven on purpose)
    # plain Python types only: ints stay ints in the file
    assert type(lr["seed_1000001"]["step_1"]["step_count"]) is int
    json.dumps(data, allow_nan=False)


def test_an_initial_evaluation_is_step_0():
    """An evaluation at env step 0 (before any training) is ``step_0``, the one after the first
    interval ``step_1``: marl-eval's k-th entry is then the evaluation after k intervals."""
    runs = pd.DataFrame([_run(1), _run(2, seed=1_000_001)])
    data = marl_eval_data(
        runs, _evals([(1, 0, 0.5), (1, 1000, 1.0), (1, 2000, 2.0), (2, 1000, 3.0)])
    )
    agents = data["brax"]["hopper"]["baseline"]
    assert agents["seed_1000000"] == {
        "step_0": {"step_count": 0, METRIC: [0.5]},
        "step_1": {"step_count": 1000, METRIC: [1.0]},
        "step_2": {"step_count": 2000, METRIC: [2.0]},
        ABSOLUTE: {METRIC: [10.0]},
    }
    assert list(agents["seed_1000001"]) == ["step_1", ABSOLUTE]  # no initial evaluation: no step_0


def test_non_finite_values_become_null_and_are_noted():
    runs = pd.DataFrame(
        [
            _run(1, final=4.0, status="diverged"),
            _run(2, seed=1_000_001, final=None, status="diverged"),
        ]
    )
    evals = _evals([(1, 1000, 4.0), (1, 2000, math.nan), (2, 1000, math.inf), (2, 2000, None)])
    data = marl_eval_data(runs, evals)
    agents = data["brax"]["hopper"]["baseline"]
    assert agents["seed_1000000"]["step_1"][METRIC] == [4.0]
    assert agents["seed_1000000"]["step_2"][METRIC] == [None]
    assert agents["seed_1000001"]["step_1"][METRIC] == [None]
    assert agents["seed_1000001"][ABSOLUTE] == {METRIC: [None]}
    assert "null" in json.dumps(data, allow_nan=False)
    (line,) = notes(data)
    assert "null values" in line and "brax/hopper/baseline" in line


def test_uneven_seeds_and_evaluations_are_noted():
    runs = pd.DataFrame([_run(1), _run(2, method="outer-lr", seed=1_000_001)])
    data = marl_eval_data(runs, _evals([(1, 1000, 1.0), (1, 2000, 2.0), (2, 1000, 1.0)]))
    lines = notes(data)
    assert len(lines) == 2
    assert "same seeds" in lines[0] and "agents have 1, 2 evaluations" in lines[1]


def test_two_final_agents_with_one_seed_are_refused():
    runs = pd.DataFrame([_run(1), {**_run(2), "study_name": None}])
    with pytest.raises(ValueError, match="seed 1000000"):
        marl_eval_data(runs, _evals([]))


def test_no_final_agents_give_an_empty_dict():
    assert marl_eval_data(pd.DataFrame([_run(1, phase="sweep")]), None) == {}
    assert marl_eval_data(None, None) == {}
