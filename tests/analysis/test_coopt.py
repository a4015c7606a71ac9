"""The co-optimisation section's data (``analysis.coopt``) on hand-made tables."""

import pandas as pd
import pytest

from analysis import coopt
from analysis import normalise as norm


def trial_rows(task, method, values):
    return [
        {
            "study_name": f"{task}/{method}",
            "task": task,
            "method": method,
            "number": i,
            "value": v,
            "state": "COMPLETE" if v is not None else "FAIL",
            "params": {},
            "freeze_at": None,
        }
        for i, v in enumerate(values)
    ]


def final_rows(task, method, returns, start=0):
    return [
        {
            "id": start + i,
            "study_name": f"{task}/{method}",
            "trial_number": None,
            "task": task,
            "suite": "brax",
            "method": method,
            "phase": "final",
            "seed": 1_000_000 + i,
            "hyperparameters": {"x": method},
            "total_timesteps": 10,
            "final_return": r,
            "status": "ok",
            "wall_seconds": 1.0,
            "created_at": None,
        }
        for i, r in enumerate(returns)
    ]


def normalised(rows):
    runs = pd.DataFrame(rows)
    return norm.normalise(runs, norm.bounds_table(runs))


def test_best_so_far_per_study_counts_completed_trials_in_number_order():
    trials = pd.DataFrame(
        trial_rows("ant", "baseline", [1.0, 3.0, 2.0])
        + trial_rows("ant", "coopt-outer-lr", [2.0, None, 5.0])
        + trial_rows("hopper", "baseline", [9.0])
    )  # no co-optimisation on hopper: left out
    h = coopt.best_so_far(trials)
    assert set(h["task"]) == {"ant"}
    base = h[h["method"] == "baseline"]
    assert base["best_so_far"].tolist() == [1.0, 3.0, 3.0] and base["trial"].tolist() == [1, 2, 3]
    mine = h[h["method"] == "coopt-outer-lr"]
    assert (
        mine["trial"].tolist() == [1, 2]
        and mine["number"].tolist() == [0, 2]
        and mine["best_so_far"].tolist() == [2.0, 5.0]
    )
    assert (
        coopt.coopt_tasks(trials) == ["ant"]
        and coopt.coopt_tasks(trials[trials["task"] == "hopper"]) == []
    )


@pytest.mark.parametrize("shift, expected", [(100.0, 1.0), (-100.0, 0.0), (0.0, 0.5)])
def test_probability_of_improvement_over_the_frozen_base_of_the_same_method(shift, expected):
    base = [float(i) for i in range(8)]
    rows = final_rows("ant", "outer-lr", base) + final_rows(
        "ant", "coopt-outer-lr", [r + shift for r in base], 100
    )
    rows += final_rows("ant", "baseline", [50.0] * 8, 200)  # never the comparison
    table, missing = coopt.improvement(normalised(rows), reps=50, seed=0)
    assert missing == []
    assert table[["task", "method", "against", "seeds"]].values.tolist() == [
        ["ant", "coopt-outer-lr", "outer-lr", 8]
    ]
    row = table.iloc[0]
    assert (
        row["point"] == pytest.approx(expected)
        and 0.0 <= row["lower"] <= row["point"] <= row["upper"] <= 1.0
    )


def test_without_frozen_base_finals_there_is_nothing_to_compare():
    rows = final_rows("ant", "coopt-outer-nesterov", [1.0, 2.0]) + final_rows(
        "ant", "baseline", [0.0, 1.0], 10
    )
    table, missing = coopt.improvement(normalised(rows), reps=10, seed=0)
    assert (
        table.empty
        and len(missing) == 1
        and "no Outer-Nesterov final agents on the frozen base" in missing[0]
    )
    trials = pd.DataFrame(trial_rows("ant", "coopt-biased-init", [1.0]))
    assert coopt.missing_finals(trials, pd.DataFrame(rows)) == [
        "ant/coopt-biased-init: no final agents yet, so no probability of improvement "
        "(`sweeper final --task ant --method coopt-biased-init`)"
    ]
