import math

import numpy as np
import pandas as pd
import pytest

from analysis import sensitivity as sens
from analysis.normalise import bounds_table, normalise
from tests.analysis.synthetic import final_run


def _grid_run(task, suite, method, params, value, seed, run_id):
    row = final_run(task, suite, method, seed, value, phase="sweep", run_id=run_id)
    row["hyperparameters"] = {**row["hyperparameters"], **params}
    return row


def _nesterov_runs():
    """ant: 2 x 2 grid; (0.2, 0.1): returns 0, 10 (mean 0.05 normalised); (0.2, 0.5): no seed ever
    scored; (0.4, 0.1): 20, 40 (0.3); (0.4, 0.5): 100 (1.0) and one seed never scored, so its trial
    failed. hopper lacks (0.4, 0.5)."""
    rows, i = [], 0
    cells = {
        (0.2, 0.1): [0.0, 10.0],
        (0.2, 0.5): [None, None],
        (0.4, 0.1): [20.0, 40.0],
        (0.4, 0.5): [100.0, None],
    }
    for (sigma, mu), values in cells.items():
        for seed, v in enumerate(values):
            i += 1
            rows.append(
                _grid_run(
                    "ant",
                    "brax",
                    "outer-nesterov",
                    {"outer_lr": sigma, "outer_momentum": mu},
                    v,
                    seed,
                    i,
                )
            )
    for sigma, mu in [(0.2, 0.1), (0.2, 0.5), (0.4, 0.1)]:
        for seed, v in enumerate([0.0, 10.0]):
            i += 1
            rows.append(
                _grid_run(
                    "hopper",
                    "brax",
                    "outer-nesterov",
                    {"outer_lr": sigma, "outer_momentum": mu},
                    v,
                    seed,
                    i,
                )
            )
    runs = pd.DataFrame(rows)
    return normalise(runs, bounds_table(runs))


def test_grid_points_are_trial_values_blank_where_a_seed_never_scored():
    pts = sens.grid_points(_nesterov_runs(), "outer-nesterov")
    ant = pts[pts["task"] == "ant"].set_index(["outer_lr", "outer_momentum"])
    assert ant.loc[(0.2, 0.1), "mean"] == pytest.approx(0.05)
    assert ant.loc[(0.2, 0.1), "sem"] == pytest.approx(np.std([0.0, 0.1], ddof=1) / np.sqrt(2))
    assert math.isnan(ant.loc[(0.2, 0.5), "mean"]) and ant.loc[(0.2, 0.5), "n_unscored"] == 2
    # one unscored seed fails the trial: the point is blank, as `sweeper final` never selects it
    assert math.isnan(ant.loc[(0.4, 0.5), "mean"]) and math.isnan(
        ant.loc[(0.4, 0.5), "mean_return"]
    )
    assert ant.loc[(0.4, 0.5), "n_seeds"] == 2 and ant.loc[(0.4, 0.5), "n_unscored"] == 1
    assert ant.loc[(0.4, 0.1), "mean_return"] == 30.0
    assert ant.loc[(0.4, 0.1), "sem_return"] == pytest.approx(
        np.std([20.0, 40.0], ddof=1) / np.sqrt(2)
    )
    raw = sens.raw(pts).set_index(["task", "outer_lr", "outer_momentum"])
    assert (
        raw.loc[("ant", 0.4, 0.1), "mean"] == 30.0
    )  # raw returns, as the paper's per-task figures


def test_a_seed_that_diverged_after_scoring_counts_with_its_score():
    runs = pd.concat(
        [
            pd.DataFrame(
                [
                    _grid_run(
                        "ant",
                        "brax",
                        "outer-lr",
                        {"outer_lr": 3.0},
                        v,
                        s,
                        s,
                    )
                    for s, v in enumerate([10.0, 30.0])
                ]
            ),
            pd.DataFrame([_grid_run("ant", "brax", "outer-lr", {"outer_lr": 1.0}, 0.0, 5, 5)]),
        ]
    )
    runs.loc[runs["seed"] == 1, "status"] = "diverged"
    pts = sens.grid_points(normalise(runs, bounds_table(runs)), "outer-lr").set_index("outer_lr")
    assert pts.loc[3.0, "mean_return"] == 20.0 and pts.loc[3.0, "n_diverged"] == 1


def test_heatmap_and_optimum():
    pts = sens.grid_points(_nesterov_runs(), "outer-nesterov")
    matrix = sens.heatmap(pts[pts["task"] == "ant"], "outer-nesterov")
    assert matrix.index.tolist() == [0.1, 0.5] and matrix.columns.tolist() == [
        0.2,
        0.4,
    ]  # rows mu, cols sigma
    assert math.isnan(matrix.loc[0.5, 0.2]) and math.isnan(matrix.loc[0.5, 0.4])
    # the star can never name a point whose trial failed
    assert sens.optimum(pts[pts["task"] == "ant"], "outer-nesterov") == {
        "outer_lr": 0.4,
        "outer_momentum": 0.1,
        "mean": pytest.approx(0.3),
    }


def test_suite_grid_is_nan_unless_every_task_has_the_point():
    pts = sens.grid_points(_nesterov_runs(), "outer-nesterov")
    grid = sens.suite_grid(pts, "brax", "outer-nesterov").set_index(["outer_lr", "outer_momentum"])
    # (0.4, 0.1): ant 0.3, hopper 0.5 (returns 0 and 10 on its own bounds 0..10) -> 0.4
    assert grid.loc[(0.4, 0.1), "mean"] == pytest.approx(0.4)
    assert grid.loc[(0.4, 0.1), "n_tasks"] == 2 and grid.loc[(0.4, 0.5), "n_tasks"] == 0
    assert math.isnan(grid.loc[(0.4, 0.5), "mean"])  # ant's trial failed there, hopper never ran it
    assert grid.loc[(0.2, 0.1), "n_tasks"] == 2
    assert math.isnan(grid.loc[(0.2, 0.5), "mean"])  # ant never scored there
    sem_ant = np.std([0.2, 0.4], ddof=1) / np.sqrt(2)
    sem_hop = np.std([0.0, 1.0], ddof=1) / np.sqrt(2)
    assert grid.loc[(0.4, 0.1), "sem"] == pytest.approx(np.sqrt(sem_ant**2 + sem_hop**2) / 2)


def test_baseline_sweep_from_trials_and_fallback_to_runs():
    trials = pd.DataFrame(
        {
            "study_name": ["ant/baseline"] * 4,
            "task": ["ant"] * 4,
            "method": ["baseline"] * 4,
            "number": [0, 1, 2, 3],
            "value": [5.0, 3.0, None, 8.0],
            "state": ["COMPLETE", "COMPLETE", "FAIL", "COMPLETE"],
        }
    )
    rows = []
    for n, values in enumerate([[1.0, 3.0], [4.0, None]]):
        for seed, v in enumerate(values):
            row = final_run(
                "hopper", "brax", "baseline", seed, v, phase="sweep", run_id=100 + 2 * n + seed
            )
            row.update(study_name="hopper/baseline", trial_number=n)
            rows.append(row)
    sweep = sens.baseline_sweep(trials, pd.DataFrame(rows))
    ant = sweep[sweep["task"] == "ant"]
    assert ant["number"].tolist() == [0, 1, 3] and ant["best_so_far"].tolist() == [5.0, 5.0, 8.0]
    assert set(ant["source"]) == {"optuna trials"} and set(ant["suite"]) == {"brax"}
    hopper = sweep[sweep["task"] == "hopper"]
    assert hopper["value"].tolist() == [2.0, 4.0] and set(hopper["source"]) == {"runs"}
    assert len(sens.baseline_sweep(None, None)) == 0


def test_final_curves_mean_and_std_per_evaluation():
    rows = [final_run("ant", "brax", "baseline", s, 1.0, run_id=s) for s in (1, 2)]
    ev = pd.DataFrame(
        {"run_id": [1, 1, 2, 2], "step": [100, 200, 110, 210], "mean_return": [1.0, 3.0, 3.0, 5.0]}
    )
    curves = sens.final_curves(pd.DataFrame(rows), ev)
    assert curves["eval_index"].tolist() == [1, 2]
    assert curves["step"].tolist() == [105, 205]
    assert curves["mean"].tolist() == [2.0, 4.0]
    assert curves["std"].tolist() == pytest.approx([np.sqrt(2), np.sqrt(2)])
