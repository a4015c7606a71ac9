import math

import numpy as np
import pandas as pd
import pytest

from analysis import normalise as norm
from tests.analysis.synthetic import final_run


def _runs():
    rows = [
        final_run("ant", "brax", "baseline", 1, 10.0, phase="sweep", run_id=1),
        final_run("ant", "brax", "outer-lr", 2, 20.0, phase="sweep", run_id=2),
        final_run(
            "ant", "brax", "outer-lr", 3, None, phase="sweep", run_id=3
        ),  # diverged sweep agent
        final_run("ant", "brax", "baseline", 4, 30.0, run_id=4),  # final
        final_run("ant", "brax", "baseline", 5, None, run_id=5),  # diverged final agent
        final_run("ant", "brax", "outer-lr", 6, float("inf"), run_id=6),  # inf: diverged too
        final_run(
            "ant", "brax", "baseline", 7, 1000.0, phase="adhoc", run_id=7
        ),  # never in the bounds
        final_run("ant", "brax", "baseline", 8, -1000.0, phase="adhoc", run_id=8),
        final_run(
            "ant", "brax", "baseline", 9, None, status="failed", run_id=9
        ),  # failed: not an agent
        final_run("freeway", "minatar", "baseline", 1, 5.0, phase="sweep", run_id=10),
        final_run("freeway", "minatar", "baseline", 2, 5.0, run_id=11),  # degenerate bounds
        final_run(
            "ant", "brax", "outer-lr", 12, 25.0, status="diverged", run_id=12
        ),  # diverged late: scored
    ]
    return pd.DataFrame(rows)


def test_bounds_are_min_max_over_sweep_and_final_agents_only():
    bounds = norm.bounds_table(_runs())
    assert list(bounds.columns) == ["task", "suite", "min", "max", "source", "num_agents"]
    ant = bounds.set_index("task").loc["ant"]
    assert (ant["min"], ant["max"]) == (10.0, 30.0)  # adhoc -1000 / 1000 excluded
    assert ant["source"] == "observed" and ant["num_agents"] == 4  # the late-diverging agent counts
    assert bounds["task"].tolist() == ["ant", "freeway"]  # suite order: brax before minatar


def test_normalise_values_and_unscored_final_counts_as_minimum():
    runs = _runs()
    out = norm.normalise(runs, norm.bounds_table(runs)).set_index("id")
    assert out.loc[1, "normalised"] == 0.0
    assert out.loc[2, "normalised"] == pytest.approx(0.5)
    assert out.loc[4, "normalised"] == 1.0
    assert math.isnan(out.loc[3, "normalised"])  # diverged sweep agent: NaN
    assert out.loc[5, "normalised"] == 0.0 and out.loc[5, "counted_as_min"]
    assert out.loc[6, "normalised"] == 0.0 and out.loc[6, "counted_as_min"]
    assert math.isnan(out.loc[9, "normalised"]) and not out.loc[9, "counted_as_min"]
    assert out.loc[7, "normalised"] == pytest.approx(49.5)  # adhoc runs are scaled, not bounding
    assert out.loc[11, "normalised"] == 0.0  # degenerate bounds: 0
    # an agent that diverged after its best evaluation keeps that score, it is not the minimum
    assert out.loc[12, "normalised"] == pytest.approx(0.75) and not out.loc[12, "counted_as_min"]
    assert out.loc[12, "diverged"] and not out.loc[12, "unscored"]


def test_diverged_finals_are_counted_per_suite_and_method():
    runs = _runs()
    counts = norm.diverged_finals(norm.normalise(runs, norm.bounds_table(runs)))
    ant = counts.set_index(["suite", "method"])
    assert ant.loc[("brax", "baseline")].tolist() == [
        2,
        1,
        1,
        1,
    ]  # agents, diverged, unscored, failed
    assert ant.loc[("brax", "outer-lr")].tolist() == [
        2,
        1,
        1,
        0,
    ]  # inf: unscored; 12: diverged, scored
    assert ant.loc[("minatar", "baseline")].tolist() == [1, 0, 0, 0]


def test_reference_bounds_replace_observed_ones_where_given():
    runs = _runs()
    bounds = norm.bounds_table(runs, reference={"ant": (0.0, 100.0)}).set_index("task")
    assert (bounds.loc["ant", "min"], bounds.loc["ant", "max"], bounds.loc["ant", "source"]) == (
        0.0,
        100.0,
        "reference",
    )
    assert bounds.loc["freeway", "source"] == "observed"
    out = norm.normalise(runs, bounds.reset_index()).set_index("id")
    assert out.loc[4, "normalised"] == pytest.approx(0.3)
    label = norm.normalisation_label(bounds.reset_index(), ["ant"])
    assert label == "normalised to the paper's published bounds"
    assert "observed" in norm.normalisation_label(bounds.reset_index())


def test_warnings_name_degenerate_and_exceeded_bounds():
    runs = _runs()
    bounds = norm.bounds_table(runs, reference={"ant": (0.0, 25.0)})
    warnings = norm.bounds_warnings(bounds, norm.normalise(runs, bounds))
    assert any(w.startswith("freeway: degenerate") for w in warnings)
    assert any(w.startswith("ant: 1 agents score outside the published bounds") for w in warnings)


def test_task_without_finite_returns_has_nan_bounds():
    runs = pd.DataFrame([final_run("snake", "jumanji", "baseline", 1, None)])
    bounds = norm.bounds_table(runs)
    assert np.isnan(bounds["min"].iloc[0]) and np.isnan(bounds["max"].iloc[0])
    out = norm.normalise(runs, bounds)
    assert out["normalised"].tolist() == [0.0]
    assert "no sweep or final agent" in norm.bounds_warnings(bounds)[0]


def test_empty_and_json_inputs():
    assert len(norm.bounds_table(pd.DataFrame())) == 0
    assert len(norm.normalise(None, norm.bounds_table(None))) == 0
    row = final_run("ant", "brax", "baseline", 1, 3.0)
    row["hyperparameters"] = '{"outer_lr": 1.5}'
    out = norm.normalise(pd.DataFrame([row]), norm.bounds_table(pd.DataFrame([row])))
    assert out["hyperparameters"].iloc[0] == {"outer_lr": 1.5}


def test_normalise_evaluations_uses_final_bounds_and_counts_nan_as_minimum():
    runs = _runs()
    bounds = norm.bounds_table(runs)
    ev = pd.DataFrame(
        {"run_id": [4, 4, 5, 99], "step": [10, 20, 10, 10], "mean_return": [20.0, 40.0, None, 1.0]}
    )
    out = norm.normalise_evaluations(ev, runs, bounds)
    assert out["run_id"].tolist() == [4, 4, 5]  # unknown run 99 dropped
    assert out["normalised"].tolist() == pytest.approx([0.5, 1.5, 0.0])


def test_finals_bounds_are_over_the_final_agents_returns_and_evaluations():
    """``--bounds finals``: what marl-eval takes from the export, per task: the final agents'
    (not failed) final returns and finite evaluations, every method; sweep and adhoc agents out."""
    runs = pd.concat(
        [
            _runs(),
            pd.DataFrame(
                [final_run("hopper", "brax", "baseline", 1, 7.0, phase="sweep", run_id=13)]
            ),
        ],
        ignore_index=True,
    )
    evaluations = pd.DataFrame(
        {
            "run_id": [4, 4, 12, 9, 1, 11],
            "step": [100, 200, 100, 100, 100, 100],
            "mean_return": [-3.0, float("nan"), 40.0, -99.0, -50.0, 2.0],
        }
    )
    bounds = norm.finals_bounds_table(runs, evaluations).set_index("task")
    ant = bounds.loc["ant"]
    # final returns 30, 25 (6 is inf, 5 never scored); evaluations -3 and 40 (NaN ignored; run 9 failed,
    # run 1 a sweep agent)
    assert (ant["min"], ant["max"], ant["source"]) == (-3.0, 40.0, "finals")
    assert ant["num_agents"] == 4  # final agents 4, 5, 6, 12 (9 failed)
    assert (bounds.at["freeway", "min"], bounds.at["freeway", "max"]) == (2.0, 5.0)
    hopper = bounds.loc["hopper"]  # no final agents: its observed bounds, said so
    assert (hopper["min"], hopper["max"], hopper["source"]) == (7.0, 7.0, "observed")
    assert "final agents" in norm.describe_bounds(
        bounds.reset_index()
    ) and "hopper" in norm.describe_bounds(bounds.reset_index())
    assert norm.normalisation_label(bounds.reset_index(), ["ant"]) == (
        "normalised to task min/max over the final agents (marl-eval's)"
    )


def test_published_bounds_stand_in_only_for_tasks_without_sweep_agents_and_say_so():
    runs = pd.DataFrame(
        _runs().to_dict("records")
        + [
            final_run(
                "hopper", "brax", "baseline", 1, 100.0, run_id=20
            ),  # paper-row finals: no sweep agent
            final_run("hopper", "brax", "outer-lr", 1, 300.0, run_id=21),
        ]
    )
    published = {"ant": (0.0, 100.0), "hopper": (21.03, 3697.39)}
    bounds = norm.bounds_table(runs, fallback=published).set_index("task")
    assert (
        bounds.loc["hopper", "min"],
        bounds.loc["hopper", "max"],
        bounds.loc["hopper", "source"],
    ) == (21.03, 3697.39, "reference")
    assert (bounds.loc["ant", "min"], bounds.loc["ant", "max"], bounds.loc["ant", "source"]) == (
        10.0,
        30.0,
        "observed",
    )
    table = bounds.reset_index()
    text = norm.describe_bounds(table, fallback=True)
    assert (
        text.startswith("1 of 3 tasks (hopper) have no sweep agents")
        and "NORMALISATION_BOUNDS" in text
    )
    assert "Minimum and maximum returns used for normalization" in text and "ant, freeway" in text
    assert norm.normalisation_label(table, ["hopper"], fallback=True) == (
        "normalised to the paper's published bounds (no sweep agents here)"
    )
    assert "observed min/max elsewhere" in norm.normalisation_label(table, fallback=True)
    # explicit published bounds (--bounds paper) win over the stand-in, everywhere
    assert set(norm.bounds_table(runs, reference=published, fallback={})["source"]) == {
        "reference",
        "observed",
    }
    assert norm.bounds_table(runs, reference=published).set_index("task").loc["ant", "max"] == 100.0
