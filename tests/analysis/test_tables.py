import numpy as np
import pandas as pd
import pytest

from analysis import sensitivity as sens
from analysis import tables
from analysis.normalise import bounds_table, normalise
from analysis.scores import SuiteScores
from analysis.stats import aggregates, probability_of_improvement
from tests.analysis.synthetic import Spec, final_run, make_dataset


def test_metrics_table_columns_and_metric_names():
    rng = np.random.default_rng(0)
    ss = SuiteScores(
        "jumanji", ("a", "b"), {"baseline": rng.random((5, 2)), "outer-lr": rng.random((5, 2))}
    )
    metrics = tables.metrics_table(
        aggregates([ss], reps=50), probability_of_improvement([ss], reps=50)
    )
    assert list(metrics.columns) == ["suite", "method", "metric", "point", "lower", "upper"]
    assert set(metrics["metric"]) == {
        "median",
        "iqm",
        "mean",
        "optimality_gap",
        "probability_of_improvement",
    }
    poi = metrics[metrics["metric"] == "probability_of_improvement"]
    assert poi["method"].tolist() == ["outer-lr"]
    assert metrics["metric"].tolist()[:2] == [
        "median",
        "median",
    ]  # grouped by metric, methods in order
    assert list(tables.metrics_table().columns) == list(metrics.columns)


def test_base_hyperparameters_come_from_grids_minus_outer_ones():
    runs, _, trials = make_dataset(
        Spec(
            suites={"brax": ("ant",)},
            baseline_trials=3,
            final_seeds=2,
            sigmas=(1.0,),
            nesterov_sigmas=(0.5,),
            nesterov_mus=(0.5,),
            bias_alphas=(0.1,),
            bias_mus=(0.0,),
        )
    )
    base, notes = tables.base_hyperparameters(runs, trials)
    assert base["task"].tolist() == ["ant"] and notes == []
    assert "outer_lr" not in base.columns and base["num_envs"].iloc[0] == 64
    assert base["source"].iloc[0].startswith("outer-method grids")
    assert list(base.columns[3:14]) == list(tables.BASE_NAMES)


def test_base_hyperparameters_fall_back_to_the_best_baseline_trial():
    runs, _, trials = make_dataset(
        Spec(suites={"brax": ("ant",)}, baseline_trials=4, grid_methods=(), final_methods=())
    )
    best = trials.dropna(subset=["value"]).sort_values("value").iloc[-1]
    base, _ = tables.base_hyperparameters(runs, trials)
    assert base["actor_lr"].iloc[0] == pytest.approx(1e-4 * (best["number"] + 1))
    assert f"#{int(best['number'])}" in base["source"].iloc[0]
    # freeze_at counts completed trials in trial order
    base, _ = tables.base_hyperparameters(runs, trials, freeze_at=1)
    assert base["actor_lr"].iloc[0] == pytest.approx(1e-4)


def test_optimal_outer_is_the_best_trial_value_with_improvement_and_effective_lr():
    rows = []
    for i, (sigma, values) in enumerate([(0.5, [1.0, 2.0]), (1.5, [5.0, 6.0]), (2.0, [9.0, None])]):
        for seed, v in enumerate(values):
            row = final_run("ant", "brax", "outer-lr", seed, v, phase="sweep", run_id=10 * i + seed)
            row["hyperparameters"] = {**row["hyperparameters"], "outer_lr": sigma}
            rows.append(row)
    for seed, v in enumerate([4.0, 6.0]):  # the grids' base in the baseline sweep: value 5
        row = final_run("ant", "brax", "baseline", seed, v, phase="sweep", run_id=100 + seed)
        row["trial_number"] = 7
        rows.append(row)
    for i, (sigma, mu) in enumerate([(0.5, 0.5), (0.2, 0.9)]):
        for seed in range(2):
            row = final_run(
                "ant",
                "brax",
                "outer-nesterov",
                seed,
                3.0 + i,
                phase="sweep",
                run_id=200 + 10 * i + seed,
            )
            row["hyperparameters"] = {
                **row["hyperparameters"],
                "outer_lr": sigma,
                "outer_momentum": mu,
            }
            rows.append(row)
    runs = pd.DataFrame(rows)
    rn = normalise(runs, bounds_table(runs))
    pts = {m: sens.grid_points(rn, m) for m in ("outer-lr", "outer-nesterov")}
    best = tables.optimal_outer(pts, tables.base_values(runs)).set_index("method")
    # sigma 2.0 has the best finite seed, but one seed never scored: its trial failed, so 1.5 wins
    assert best.loc["outer-lr", "outer_lr"] == 1.5
    assert best.loc["outer-lr", ["n_seeds", "n_diverged", "grid_points"]].tolist() == [2, 0, 3]
    assert best.loc["outer-lr", "base_return"] == 5.0 and best.loc[
        "outer-lr", "improvement_pct"
    ] == pytest.approx(10.0)
    assert best.loc["outer-nesterov", "effective_lr"] == pytest.approx(0.2 / 0.1)
    assert np.isnan(best.loc["outer-lr", "effective_lr"])
    md = tables.outer_markdown(best.reset_index())
    assert "| ant | 1.5 | +10.0% | 0.2 | 0.9 | 2.00 | -20.0% |" in md


def test_markdown_table():
    md = tables.markdown_table(pd.DataFrame({"a": ["x|y"], "b": [0.123456], "c": [float("nan")]}))
    assert md == "| a | b | c |\n| --- | --- | --- |\n| x\\|y | 0.1235 |  |\n"
