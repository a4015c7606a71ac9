"""``analysis.bootstrap`` against rliable's own ``get_interval_estimates``: the same draws, the
same percentiles, for one array, several, 3-D arrays and blocks of any size."""

import numpy as np
import pytest
from rliable import library as rly
from rliable import metrics

from analysis import bootstrap, stats

REPS = 300


def _rliable(scores, statistic, reps, seed, *keys):
    """rliable's estimate of a batched statistic, called one replication at a time."""

    def one(*arrays):
        return np.asarray(statistic(*(a[None] for a in arrays)))[0]

    with bootstrap.seeded(seed, *keys):
        points, intervals = rly.get_interval_estimates(
            {"x": scores},
            one,
            reps=reps,
            method="percentile",
            confidence_interval_size=bootstrap.CONFIDENCE,
        )
    ci = np.asarray(intervals["x"], dtype=float)
    return np.atleast_1d(points["x"]), ci[0], ci[1]


def _check(scores, statistic, **kw):
    point, lower, upper = _rliable(scores, statistic, REPS, 5, "suite", "method")
    est = bootstrap.interval_estimate(scores, statistic, REPS, 5, "suite", "method", **kw)
    np.testing.assert_allclose(est.point, point, rtol=0, atol=1e-12)
    np.testing.assert_allclose(est.lower, lower, rtol=0, atol=1e-12)
    np.testing.assert_allclose(est.upper, upper, rtol=0, atol=1e-12)
    assert np.all(est.lower <= est.upper)
    return est


def _column_means(s):
    return s.mean(axis=1).reshape(s.shape[0], -1)


def test_one_matrix_matches_rliable():
    rng = np.random.default_rng(0)
    _check(rng.random((9, 3)), _column_means)


def test_three_dimensional_arrays_resample_every_entry_within_its_column():
    rng = np.random.default_rng(1)
    _check(rng.random((6, 2, 4)), _column_means)


def test_independent_arrays_of_different_run_counts_match_rliable():
    rng = np.random.default_rng(2)
    x, y = rng.integers(0, 4, (7, 3)) / 3.0, rng.integers(0, 4, (5, 3)) / 3.0
    _check((x, y), stats._improvement)


def test_independent_arrays_of_one_shape_draw_in_one_call_as_rliable_does():
    rng = np.random.default_rng(3)
    x, y = rng.random((8, 2)), rng.random((8, 2))
    _check((x, y), stats._improvement)


@pytest.mark.parametrize("block", [1, 7, 64])
def test_blocks_of_any_size_give_the_same_interval(monkeypatch, block):
    rng = np.random.default_rng(4)
    scores = rng.random((10, 3))
    whole = bootstrap.interval_estimate(scores, stats._all_aggregates, REPS, 0, "k")
    monkeypatch.setattr(bootstrap, "BLOCK_ELEMENTS", block * scores.size)
    part = bootstrap.interval_estimate(scores, stats._all_aggregates, REPS, 0, "k")
    np.testing.assert_array_equal(part.lower, whole.lower)
    np.testing.assert_array_equal(part.upper, whole.upper)


def test_the_keys_and_the_seed_choose_the_draws_and_the_global_rng_is_restored():
    scores = np.random.default_rng(5).random((12, 2))
    np.random.seed(11)
    expected_next = np.random.random()
    np.random.seed(11)
    a = bootstrap.interval_estimate(scores, _column_means, REPS, 0, "a")
    assert np.random.random() == expected_next
    assert np.array_equal(
        a.lower, bootstrap.interval_estimate(scores, _column_means, REPS, 0, "a").lower
    )
    assert not np.array_equal(
        a.lower, bootstrap.interval_estimate(scores, _column_means, REPS, 0, "b").lower
    )
    assert not np.array_equal(
        a.lower, bootstrap.interval_estimate(scores, _column_means, REPS, 1, "a").lower
    )


def test_batched_aggregates_equal_rliable_metrics_on_matrices_with_ties():
    rng = np.random.default_rng(6)
    for shape in [(4, 2), (7, 3), (10, 1), (5, 6), (1, 3), (3, 1)]:
        block = rng.integers(0, 5, size=(4,) + shape) / 4.0  # 4 matrices at once
        got = stats._all_aggregates(block)
        for b, scores in enumerate(block):
            expected = [
                metrics.aggregate_median(scores),
                metrics.aggregate_iqm(scores),
                metrics.aggregate_mean(scores),
                metrics.aggregate_optimality_gap(scores, gamma=1.0),
            ]
            np.testing.assert_allclose(got[b], expected, rtol=0, atol=1e-12)


def test_batched_improvement_equals_rliable_and_profile_equals_pairwise_comparisons():
    rng = np.random.default_rng(7)
    taus = np.array([0.0, 0.25, 0.3, 0.75, 1.0])
    for nx, ny, tasks in [(4, 4, 2), (7, 3, 3), (1, 5, 1), (6, 6, 4)]:
        x = rng.integers(0, 5, size=(3, nx, tasks)) / 4.0  # ties within and across methods
        y = rng.integers(0, 5, size=(3, ny, tasks)) / 4.0
        got = stats._improvement(x, y)[:, 0]
        for b in range(3):
            assert got[b] == pytest.approx(
                metrics.probability_of_improvement(x[b], y[b]), abs=1e-12
            )
        x[0, 0, 0] = np.nan
        expected = (x.reshape(3, -1, 1) > taus).mean(axis=1)
        np.testing.assert_array_equal(stats._exceeding(x, taus), expected)
