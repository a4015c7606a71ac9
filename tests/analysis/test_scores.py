import numpy as np
import pandas as pd

from analysis.normalise import bounds_table, normalise
from analysis.scores import all_suite_scores, suite_scores
from tests.analysis.synthetic import final_run


def _normalised(rows):
    runs = pd.DataFrame(rows)
    return normalise(runs, bounds_table(runs))


def test_matrix_shape_and_values_follow_task_order():
    rows = [
        final_run(t, "brax", m, s, v, run_id=i)
        for i, (t, m, s, v) in enumerate(
            [
                ("ant", "baseline", 1, 0.0),
                ("ant", "baseline", 2, 10.0),
                ("hopper", "baseline", 1, 5.0),
                ("hopper", "baseline", 2, 15.0),
                ("ant", "outer-lr", 1, 5.0),
                ("ant", "outer-lr", 2, None),
                ("hopper", "outer-lr", 1, 10.0),
                ("hopper", "outer-lr", 2, 10.0),
            ]
        )
    ]
    ss = suite_scores(_normalised(rows), "brax", ["baseline", "outer-lr"])
    assert ss.tasks == ("ant", "hopper") and ss.methods == ("baseline", "outer-lr")
    np.testing.assert_allclose(ss.scores["baseline"], [[0.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(ss.scores["outer-lr"], [[0.5, 0.5], [0.0, 0.5]])  # diverged -> 0
    assert ss.run_ids["outer-lr"].shape == (2, 2)
    assert ss.missing == () and ss.notes == ()


def test_unequal_seed_counts_are_truncated_to_the_minimum_and_reported():
    rows = [final_run("ant", "brax", "baseline", s, float(s)) for s in (3, 1, 2)]
    rows += [final_run("hopper", "brax", "baseline", s, float(s)) for s in (5, 4)]
    ss = suite_scores(_normalised(rows), "brax", ["baseline"])
    assert ss.num_runs == 2
    np.testing.assert_allclose(ss.scores["baseline"][:, 0], [0.0, 0.5])  # lowest seeds 1, 2 of ant
    assert len(ss.notes) == 1 and "truncated to 2" in ss.notes[0]


def test_tasks_lacking_a_method_are_left_out_and_named():
    rows = [final_run("ant", "brax", m, 1, 1.0) for m in ("baseline", "outer-lr")]
    rows += [final_run("hopper", "brax", "baseline", 1, 1.0)]
    ss = suite_scores(_normalised(rows), "brax", ["baseline", "outer-lr", "biased-init"])
    assert ss.tasks == ("ant",)
    assert any("hopper" in m and "Outer-LR" in m for m in ss.missing)
    assert any("Biased init." in m and "not compared" in m for m in ss.missing)


def test_only_final_phase_and_suite_are_used():
    rows = [
        final_run("ant", "brax", "baseline", 1, 1.0, phase="sweep"),
        final_run("breakout", "minatar", "baseline", 1, 1.0),
        final_run("cartpole", "sanity", "baseline", 1, 1.0),
    ]
    suites = all_suite_scores(_normalised(rows))
    assert set(suites) == {"brax", "jumanji", "minatar"}  # no 'sanity' aggregate
    assert suites["brax"].empty and suites["brax"].missing
    assert suites["minatar"].tasks == ("breakout",)


def test_finals_of_one_method_with_two_configurations_are_left_out_and_named():
    rows = [
        final_run(t, "brax", m, s, float(s), run_id=10 * i + s)
        for i, (t, m) in enumerate(
            [
                ("ant", "baseline"),
                ("ant", "outer-lr"),
                ("hopper", "baseline"),
                ("hopper", "outer-lr"),
            ]
        )
        for s in (1, 2)
    ]
    rows[-1]["hyperparameters"] = dict(
        rows[-1]["hyperparameters"], outer_lr=2.5
    )  # hopper's outer-LR: mixed
    ss = suite_scores(_normalised(rows), "brax", ["baseline", "outer-lr"])
    assert ss.tasks == ("ant",)
    assert any("hopper" in m and "Outer-LR" in m and "2 configurations" in m for m in ss.missing), (
        ss.missing
    )
    # a record that predates a setting is its legacy value, not another configuration
    legacy = [dict(r, hyperparameters=dict(r["hyperparameters"])) for r in rows[:-1]]
    legacy[0]["hyperparameters"]["adv_norm"] = (
        "minibatch"  # ant baseline seed 1, as the old trainer
    )
    legacy.append(dict(rows[-1], hyperparameters=dict(rows[-2]["hyperparameters"])))
    ss = suite_scores(_normalised(legacy), "brax", ["baseline", "outer-lr"])
    assert ss.tasks == ("ant", "hopper") and ss.missing == ()


def test_an_opt_in_method_joins_where_it_covers_every_task_and_never_shrinks_the_comparison():
    rows = [
        final_run(t, "brax", m, s, 10.0 * s + i, run_id=100 * i + 10 * s + j)
        for i, t in enumerate(("ant", "hopper"))
        for j, m in enumerate(("baseline", "outer-lr"))
        for s in (1, 2, 3)
    ]
    rows += [
        final_run(t, "brax", "outer-adam", s, 5.0 * s, run_id=1000 + 10 * i + s)
        for i, t in enumerate(("ant", "hopper"))
        for s in (1, 2, 3, 4)
    ]  # more seeds: truncated to 3
    rows += [
        final_run("ant", "brax", "outer-rmsprop", s, 1.0, run_id=2000 + s) for s in (1, 2, 3)
    ]  # ant only
    rows += [
        final_run(
            t, "brax", "coopt-outer-lr", 1, 7.0, run_id=3000 + i
        )  # one seed: never truncates the rest
        for i, t in enumerate(("ant", "hopper"))
    ]
    runs = _normalised(rows)
    plain = suite_scores(runs, "brax", ["baseline", "outer-lr"])
    both = suite_scores(
        runs, "brax", ["baseline", "outer-lr"], extra=["outer-adam", "outer-rmsprop"]
    )
    assert plain.tasks == both.tasks == ("ant", "hopper") and plain.num_runs == both.num_runs == 3
    assert both.methods == ("baseline", "outer-lr", "outer-adam")
    for m in ("baseline", "outer-lr"):
        np.testing.assert_array_equal(plain.scores[m], both.scores[m])
    assert both.scores["outer-adam"].shape == (3, 2)
    assert [m for m in both.missing if "Outer-RMSProp" in m] == [
        "Brax: Outer-RMSProp has fewer than 3 final agents on hopper (of the 2 tasks compared); it is not in "
        "the Brax aggregates"
    ]
    assert plain.notes == () and len(both.notes) == 1 and "truncated to 3" in both.notes[0]
