import numpy as np
import pandas as pd
import pytest
from rliable import metrics

from analysis import stats
from analysis.scores import SuiteScores

REPS = 200

# 4 runs x 2 tasks. Sorted, the 8 scores are 0.1 0.2 0.3 0.4 0.5 0.7 0.8 0.9: the IQM is the
# mean of the middle four, (0.3 + 0.4 + 0.5 + 0.7) / 4 = 0.475. Task means 0.35 and 0.625.
MATRIX = np.array([[0.1, 0.9], [0.2, 0.5], [0.3, 0.7], [0.8, 0.4]])


def _suite(**scores):
    n_tasks = next(iter(scores.values())).shape[1]
    return SuiteScores("brax", tuple(f"t{i}" for i in range(n_tasks)), scores)


def _point(df, metric, method="baseline"):
    row = df[(df["metric"] == metric) & (df["method"] == method)]
    assert len(row) == 1
    return row.iloc[0]


def test_aggregates_hand_computed():
    df = stats.aggregates([_suite(baseline=MATRIX)], reps=REPS, seed=0)
    assert list(df.columns) == ["suite", "method", "metric", "point", "lower", "upper"]
    assert set(df["metric"]) == {"median", "iqm", "mean", "optimality_gap"}
    assert _point(df, "iqm")["point"] == pytest.approx(0.475)
    assert _point(df, "mean")["point"] == pytest.approx((0.35 + 0.625) / 2)
    assert _point(df, "median")["point"] == pytest.approx((0.35 + 0.625) / 2)
    # optimality gap: mean of max(1 - x, 0) = mean(0.9 0.1 0.8 0.5 0.7 0.3 0.2 0.6) = 0.5125
    assert _point(df, "optimality_gap")["point"] == pytest.approx(0.5125)
    for row in df.itertuples():
        assert row.lower <= row.point + 1e-12 and row.point <= row.upper + 1e-12


def test_optimality_gap_clips_scores_above_one():
    scores = np.array([[1.2, 0.5], [0.8, 0.0]])  # gaps 0, 0.5, 0.2, 1.0
    df = stats.aggregates([_suite(baseline=scores)], reps=REPS, seed=0)
    assert _point(df, "optimality_gap")["point"] == pytest.approx(0.425)


def test_median_of_task_means():
    scores = np.array([[0.0, 0.2, 0.9], [0.2, 0.4, 0.7]])  # task means 0.1, 0.3, 0.8
    df = stats.aggregates([_suite(baseline=scores)], reps=REPS, seed=0)
    assert _point(df, "median")["point"] == pytest.approx(0.3)


def test_probability_of_improvement_tiny_paired_example():
    x = np.array([[1.0, 0.5], [2.0, 0.5]])
    y = np.array([[1.0, 0.5], [0.0, 0.6]])
    # task 0: pairs (1,1) tie, (1,0) (2,1) (2,0) wins -> (3 + 0.5) / 4 = 0.875
    # task 1: (0.5,0.5) twice tie, (0.5,0.6) twice loss -> (0 + 0.5 * 2) / 4 = 0.25
    expected = (0.875 + 0.25) / 2
    assert stats.improvement_probability(x, y) == pytest.approx(expected)
    assert metrics.probability_of_improvement(x, y) == pytest.approx(expected)
    df = stats.probability_of_improvement(
        [_suite(**{"baseline": y, "outer-lr": x})], reps=REPS, seed=0
    )
    assert list(df["method"]) == ["outer-lr"]
    assert list(df["metric"]) == ["probability_of_improvement"]
    assert df["point"].iloc[0] == pytest.approx(expected)
    assert df["lower"].iloc[0] <= expected <= df["upper"].iloc[0]


def test_vectorised_metrics_match_rliable_with_ties():
    rng = np.random.default_rng(3)
    for shape in [(4, 2), (7, 3), (10, 1), (5, 6)]:
        scores = rng.integers(0, 5, size=shape) / 4.0
        other = rng.integers(0, 5, size=(shape[0] + 2, shape[1])) / 4.0
        assert stats.iqm(scores) == pytest.approx(metrics.aggregate_iqm(scores))
        assert stats.improvement_probability(scores, other) == pytest.approx(
            metrics.probability_of_improvement(scores, other)
        )
        assert stats.improvement_probability(scores, scores) == pytest.approx(0.5)


def test_bootstrap_is_seeded_and_leaves_global_rng_alone():
    rng = np.random.default_rng(0)
    suite = _suite(baseline=rng.random((16, 3)))
    np.random.seed(123)
    before = np.random.random()
    np.random.seed(123)
    a = stats.aggregates([suite], reps=REPS, seed=7)
    assert np.random.random() == before  # global state restored
    b = stats.aggregates([suite], reps=REPS, seed=7)
    c = stats.aggregates([suite], reps=REPS, seed=8)
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a["lower"], c["lower"])


def test_performance_profile_hand_computed():
    scores = np.array([[0.0, 0.5], [1.0, 0.25]])
    taus = np.array([0.0, 0.3, 1.0])
    df = stats.performance_profiles([_suite(baseline=scores)], taus=taus, reps=REPS, seed=0)
    # fraction of the 4 scores strictly above tau: 3/4, 2/4, 0
    assert df["point"].tolist() == pytest.approx([0.75, 0.5, 0.0])
    assert set(df.columns) == {"suite", "method", "tau", "point", "lower", "upper"}


def test_sample_efficiency_uses_evaluation_index_and_mean_step():
    # 4 runs x 2 tasks, 3 evaluations; task b evaluates at other steps than task a
    ids = np.array([[1, 5], [2, 6], [3, 7], [4, 8]], dtype=object)
    suite = SuiteScores("brax", ("a", "b"), {"baseline": MATRIX}, {"baseline": ids})
    rows = []
    for rid in range(1, 9):
        task = "a" if rid <= 4 else "b"
        for k in range(3):
            step = (k + 1) * (100 if task == "a" else 120)
            value = np.nan if (rid == 8 and k == 2) else (rid % 4 + k) / 10
            rows.append({"run_id": rid, "step": step, "normalised": value, "task": task})
    ev = pd.DataFrame(rows)
    curves, notes = stats.sample_efficiency([suite], ev, reps=REPS, seed=0)
    assert curves["eval_index"].tolist() == [1, 2, 3]
    assert curves["step"].tolist() == pytest.approx([110, 220, 330])
    # index 1: values (rid % 4)/10 for rid 1..8 = .1 .2 .3 0 .1 .2 .3 0 -> sorted 0 0 .1 .1 .2 .2 .3 .3
    assert curves["point"].iloc[0] == pytest.approx(0.15)
    # the NaN evaluation counts as 0 and is reported; so does an evaluation that is absent
    assert len(notes) == 1 and "1 intermediate evaluations" in notes[0]
    arrays, steps, notes = stats.evaluation_arrays(
        suite, ev[~((ev["run_id"] == 7) & (ev["step"] == 360))]
    )
    assert arrays["baseline"].shape == (4, 2, 3)
    assert arrays["baseline"][3, 1, 2] == 0.0 and arrays["baseline"][2, 1, 2] == 0.0
    assert arrays["baseline"][0, 0, 2] == pytest.approx(
        0.3
    )  # run 1, third evaluation: (1 + 2) / 10
    assert len(notes) == 1 and "2 intermediate evaluations" in notes[0]
