import numpy as np
import pandas as pd
import pytest

from analysis import normalise as norm
from analysis import task_improvement
from analysis.stats import improvement_interval
from tests.analysis.synthetic import Spec, make_dataset


def _finals(runs: pd.DataFrame, task: str, method: str) -> np.ndarray:
    rows = runs[(runs["phase"] == "final") & (runs["task"] == task) & (runs["method"] == method)]
    return rows["final_return"].to_numpy(float)


def _table(runs: pd.DataFrame) -> pd.DataFrame:
    bounds = norm.bounds_table(runs)
    return task_improvement.task_improvements(norm.normalise(runs, bounds), bounds, reps=200)


def test_each_outer_method_of_an_unaggregated_task_has_its_probability_of_improvement():
    runs, _, _ = make_dataset(Spec(suites={"sanity": ("cartpole",)}, final_seeds=6))
    table = _table(runs)
    assert list(table["task"].unique()) == ["cartpole"]
    assert "baseline" not in set(table["method"]) and len(table) == 3
    for r in table.itertuples():
        expected = improvement_interval(
            _finals(runs, "cartpole", r.method).reshape(-1, 1),
            _finals(runs, "cartpole", "baseline").reshape(-1, 1),
            200,
            0,
            "sanity",
            "cartpole",
            r.method,
            "task-improvement",
        )
        assert (r.point, r.lower, r.upper) == pytest.approx(expected)
        assert r.agents == r.baseline_agents == 6


def test_a_method_above_every_baseline_agent_scores_one_and_ties_score_a_half():
    runs, _, _ = make_dataset(Spec(suites={"sanity": ("cartpole",)}, final_seeds=4))
    finals = runs["phase"] == "final"
    runs.loc[finals, "final_return"] = 100.0
    runs.loc[finals & (runs["method"] == "outer-lr"), "final_return"] = 500.0
    table = _table(runs).set_index("method")
    assert table.at["outer-lr", "point"] == 1.0 and table.at["outer-lr", "lower"] == 1.0
    assert table.at["outer-nesterov", "point"] == 0.5


def test_an_unscored_agent_counts_as_the_tasks_minimum():
    runs, _, _ = make_dataset(Spec(suites={"sanity": ("cartpole",)}, final_seeds=4))
    finals = runs["phase"] == "final"
    runs.loc[finals, "final_return"] = 100.0
    lowest = runs.index[finals & (runs["method"] == "outer-lr")][0]
    runs.loc[lowest, "final_return"] = np.nan  # never scored: below every baseline agent
    point = _table(runs).set_index("method").at["outer-lr", "point"]
    assert point == pytest.approx((3 * 0.5 + 1 * 0.0) / 4)


def test_no_baseline_agents_no_row_and_the_markdown_says_so():
    runs, _, _ = make_dataset(Spec(suites={"sanity": ("cartpole",)}, final_seeds=4))
    runs = runs[~((runs["phase"] == "final") & (runs["method"] == "baseline"))]
    table = _table(runs)
    assert table.empty
    assert "No task has final agents" in task_improvement.markdown(table)
