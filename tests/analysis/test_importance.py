"""Baseline studies rebuilt from the trials frame, fANOVA importances, the freeze, and their figures."""

import math

import matplotlib
import pandas as pd
import pytest
from optuna.trial import TrialState

from analysis import importance as imp
from analysis.report import write_report
from tests.analysis.synthetic import Spec, baseline_trials, make_dataset

PNG = b"\x89PNG\r\n\x1a\n"


def test_rebuilt_study_keeps_trial_numbers_states_values_and_distributions():
    trials = baseline_trials("hopper", 8, "actor_lr", failed=(2, 5))
    rebuilt = imp.rebuild_baseline_studies(trials)["hopper"]
    study = rebuilt.study
    assert [t.number for t in study.trials] == list(range(8))
    assert [t.state for t in study.trials if t.number in (2, 5)] == [
        TrialState.FAIL,
        TrialState.FAIL,
    ]
    assert rebuilt.complete == 6 and rebuilt.dropped == 0
    row = trials.iloc[3]
    trial = study.trials[3]
    assert trial.value == pytest.approx(row["value"]) and trial.params == pytest.approx(
        row["params"]
    )
    assert trial.distributions["log2_num_envs"] == imp.DISTRIBUTIONS["log2_num_envs"]
    assert trial.distributions["actor_lr"].log and study.direction.name == "MAXIMIZE"


def test_rows_outside_the_search_space_are_dropped_not_fatal():
    trials = baseline_trials("hopper", 5, "actor_lr")
    trials.at[1, "params"] = {**trials.at[1, "params"], "actor_lr": 0.5}  # above its range
    trials.at[2, "params"] = {**trials.at[2, "params"], "log2_num_envs": 6.5}  # not an exponent
    trials.at[3, "params"] = {"not_a_param": 1.0}
    rebuilt = imp.rebuild_baseline_studies(trials)["hopper"]
    assert rebuilt.complete == 2 and rebuilt.dropped == 3
    assert [t.state for t in rebuilt.study.trials].count(TrialState.COMPLETE) == 2


@pytest.mark.parametrize("driver", ["clip_eps", "log2_num_envs", "actor_lr"])
def test_the_parameter_that_alone_drives_the_value_is_the_most_important(driver):
    table, skipped = imp.param_importances(
        imp.rebuild_baseline_studies(baseline_trials("ant", 60, driver, seed=3)), seed=0
    )
    assert skipped == {}
    assert set(table["param"]) == set(imp.DISTRIBUTIONS)  # every searched parameter, once
    assert len(table) == len(imp.DISTRIBUTIONS)
    assert table["importance"].sum() == pytest.approx(1.0)
    assert (table["importance"] >= 0).all()
    top = table.sort_values("rank").iloc[0]
    assert top["param"] == driver and top["rank"] == 1
    assert top["importance"] > 0.5  # it explains most of the variance, every other parameter little
    assert table.set_index("param").at["log2_num_envs", "hyperparameter"] == "num_envs"
    assert set(table["n_trials"]) == {60}


@pytest.mark.integration
def test_importances_are_per_task_and_reproducible():
    trials = pd.concat(
        [
            baseline_trials("ant", 50, "gamma", seed=1),
            baseline_trials("hopper", 50, "num_epochs", seed=2),
        ]
    )
    table, _ = imp.param_importances(imp.rebuild_baseline_studies(trials), seed=7)
    tops = table[table["rank"] == 1].set_index("task")["param"].to_dict()
    assert tops == {"ant": "gamma", "hopper": "num_epochs"}
    assert table.groupby("task")["importance"].sum().tolist() == pytest.approx([1.0, 1.0])
    again, _ = imp.param_importances(imp.rebuild_baseline_studies(trials), seed=7)
    pd.testing.assert_frame_equal(table, again)


def test_too_few_or_constant_trials_are_skipped_with_a_reason():
    one = baseline_trials("ant", 3, "gamma", failed=(0, 1))  # one completed trial
    constant = baseline_trials("hopper", 20, "gamma")
    constant["params"] = [constant["params"].iloc[0]] * len(constant)  # the same point 20 times
    none = baseline_trials("walker2d", 20, "gamma").assign(
        params=[{}] * 20
    )  # no parameters recorded
    table, skipped = imp.param_importances(
        imp.rebuild_baseline_studies(pd.concat([one, constant, none]))
    )
    assert len(table) == 0
    assert "1 completed baseline trial " in skipped["ant"] and "at least 20" in skipped["ant"]
    assert "never vary" in skipped["hopper"]
    assert "0 completed" in skipped["walker2d"]


def test_importances_need_20_completed_trials():
    """Under 20 COMPLETE trials the forest's ranking is noise (issue 25: a chart from 3 trials):
    19 completed (of 21, two FAILed) are skipped with the reason, 20 are computed."""
    assert imp.MIN_TRIALS == 20
    trials = pd.concat(
        [
            baseline_trials("ant", 21, "clip_eps", seed=4, failed=(5, 9)),
            baseline_trials("hopper", 20, "clip_eps", seed=4),
        ]
    )
    table, skipped = imp.param_importances(imp.rebuild_baseline_studies(trials))
    assert list(skipped) == ["ant"] and skipped["ant"].startswith("19 completed baseline trials")
    assert "at least 20 needed" in skipped["ant"] and "changes with its seed" in skipped["ant"]
    assert set(table["task"]) == {"hopper"} and set(table["n_trials"]) == {20}


@pytest.mark.integration
def test_importances_fitted_in_background_processes_are_the_ones_fitted_here():
    """The report fits the tasks' forests in other processes (PendingImportances, one per core):
    the same numbers, to the last bit, as one process, for every task; a skipped task stays skipped."""
    trials = pd.concat(
        [
            baseline_trials("ant", 30, "actor_lr", seed=2, failed=(4,)),
            baseline_trials("hopper", 25, "clip_eps", seed=3),
            baseline_trials("walker2d", 5, "clip_eps", seed=3),
        ]
    )
    studies = imp.rebuild_baseline_studies(trials)
    here, skipped_here = imp.param_importances(studies, seed=3, workers=1)
    pending = imp.PendingImportances(studies, seed=3, workers=2)
    assert pending._pool is not None and set(pending._futures) == {
        "ant",
        "hopper",
    }  # really in other processes
    there, skipped_there = pending.result()
    pd.testing.assert_frame_equal(here, there)
    assert list(skipped_here) == list(skipped_there) == ["walker2d"] and set(here["task"]) == {
        "ant",
        "hopper",
    }


def test_freeze_is_the_best_of_the_first_completed_trials():
    trials = baseline_trials("hopper", 12, "actor_lr", failed=(1, 3), freeze_at=5)
    assert imp.freeze_points(trials) == {"hopper": 5}
    study = imp.rebuild_baseline_studies(trials)["hopper"].study
    freeze = imp.freeze_of(study, 5)
    complete = trials[trials["state"] == "COMPLETE"].sort_values("number").head(5)
    assert freeze.cutoff == 6 and freeze.recorded  # completed 0, 2, 4, 5, 6
    assert freeze.base.number == int(complete.loc[complete["value"].idxmax(), "number"])
    assert imp.freeze_of(study, 11).cutoff is None  # only 10 completed
    default = imp.freeze_of(study, None)
    assert default.freeze_at == 500 and not default.recorded and default.cutoff is None


@pytest.mark.integration
def test_report_writes_importance_table_history_and_importance_figures(tmp_path):
    runs, evaluations, _ = make_dataset(
        Spec(
            suites={"brax": ("hopper", "ant")}, grid_methods=(), final_methods=(), baseline_trials=3
        )
    )
    trials = pd.concat(
        [
            baseline_trials("hopper", 40, "clip_eps", seed=5, failed=(3,), freeze_at=10),
            baseline_trials("ant", 1, "clip_eps"),
        ]
    )  # ant: too few trials for importances
    rc_before = {k: v for k, v in matplotlib.rcParams.items() if k != "backend"}
    summary = write_report(runs, evaluations, trials, tmp_path, reps=20, seed=0)
    assert not [m for m in summary.missing if m.startswith("error")], summary.missing
    names = {p.name for p in summary.figures}
    assert {
        "baseline_history_hopper.png",
        "baseline_importance_hopper.png",
        "baseline_history_ant.png",
    } <= names
    assert "baseline_importance_ant.png" not in names
    for name in ("baseline_history_hopper.png", "baseline_importance_hopper.png"):
        assert (tmp_path / "figures" / name).read_bytes().startswith(PNG)
    assert any(
        m.startswith("ant: 1 completed baseline trial") and "no hyperparameter importances" in m
        for m in summary.missing
    )
    table = pd.read_csv(tmp_path / "baseline_importances.csv")
    assert (tmp_path / "baseline_importances.csv") in summary.tables
    assert set(table["task"]) == {"hopper"} and set(table["param"]) == set(imp.DISTRIBUTIONS)
    assert math.isclose(table["importance"].sum(), 1.0, rel_tol=1e-9)
    assert table.sort_values("rank").iloc[0]["param"] == "clip_eps"
    assert (tmp_path / "baseline_importances.md").read_text().count(
        "hopper"
    ) == 1  # one wide row per task
    page = (tmp_path / "index.html").read_text()
    # the freeze: the 10th completed trial is #10 (trial 3 failed); the recorded point is used
    assert (
        "after the first 10 completed trials (up to #10; --freeze-at 10, recorded by its grids)"
        in page
    )
    assert (
        "freeze at 500 completed trials (the default: no grid recorded one) is not reached" in page
    )  # ant
    # Optuna's plots use pyplot and its ggplot style: neither leaks out of the report
    import matplotlib.pyplot as plt

    assert plt.get_fignums() == []
    assert {k: v for k, v in matplotlib.rcParams.items() if k != "backend"} == rc_before
