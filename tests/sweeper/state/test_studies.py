"""A plain Optuna study under a sweeper name (``cartpole/baseline``) is never adopted: ``import``
refuses it, and ``baseline`` refuses a storage that holds one, each in one line with exit 2 and
nothing changed (issue: a foreign study's value was reported as the sweep's own, and ``grid``
crashed on its trials' missing hyperparameters)."""

import optuna
import pytest

from sweeper.state.studies import recorded_attrs
from tests.sweeper.conftest import invoke, with_sets

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands


def _plain_study(url: str, trials: int = 3) -> None:
    study = optuna.create_study(study_name="cartpole/baseline", storage=url, direction="maximize")
    study.optimize(
        lambda t: t.suggest_float("actor_lr", 1e-5, 1e-2, log=True) * 1000, n_trials=trials
    )


def _summary(url: str) -> list[tuple]:
    return [
        (s.study_name, s.n_trials, sorted(s.user_attrs))
        for s in optuna.get_all_study_summaries(url)
    ]


def test_import_refuses_a_plain_optuna_study_under_a_sweeper_name(tmp_path):
    plain = f"sqlite:///{tmp_path / 'plain.db'}"
    _plain_study(plain)
    ours = f"sqlite:///{tmp_path / 'ours.db'}"
    code, out = invoke("status", "--storage", ours)  # an empty storage of ours
    before = _summary(ours)
    code, out = invoke("import", str(tmp_path / "plain.db"), "--storage", ours)
    assert code == 2 and "not made by sweeper" in out and "nothing was imported" in out, out
    assert len(out.strip().splitlines()) == 1 and "Traceback" not in out
    assert _summary(ours) == before


def test_baseline_refuses_to_adopt_a_plain_optuna_study(tmp_path):
    url = f"sqlite:///{tmp_path / 'adopted.db'}"
    _plain_study(url)
    before = _summary(url)
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "4",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 2 and "not made by sweeper" in out and "nothing was changed" in out, out
    assert "Traceback" not in out
    assert _summary(url) == before  # no trial added, no attribute recorded


def test_trials_carry_their_learning_curves_and_a_named_objective(tmp_path):
    url = f"sqlite:///{tmp_path / 'curves.db'}"
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    assert study.metric_names == ["final_return"]
    import db

    with db.ResultsDB.open(url, create=False) as r:
        evals = r.evaluations_frame()
        runs = r.runs_frame()
    for t in study.get_trials(states=(optuna.trial.TrialState.COMPLETE,)):
        assert len(t.intermediate_values) >= 2, t.intermediate_values
        ids = runs[runs.trial_number == t.number].id
        mine = evals[evals.run_id.isin(ids)].groupby("step").mean_return.mean()
        assert sorted(t.intermediate_values) == sorted(int(s) for s in mine.index)
        for (
            step,
            value,
        ) in t.intermediate_values.items():  # the mean over the trial's agents at that step
            assert abs(value - mine.loc[step]) < 1e-6


@pytest.mark.parametrize("recorded", ["task", "method"])
def test_a_study_with_only_some_of_the_recorded_attributes_is_never_adopted(tmp_path, recorded):
    """One of the attributes sweeper records (``task`` or ``method``) is not enough: ``baseline``
    and ``import`` refuse the study in one line with exit 2, and nothing changes."""
    path = tmp_path / "partial.db"
    url = f"sqlite:///{path}"
    _plain_study(url)
    optuna.load_study(study_name="cartpole/baseline", storage=url).set_user_attr(
        recorded, {"task": "cartpole", "method": "baseline"}[recorded]
    )
    before = _summary(url)
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "4",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 2 and "not made by sweeper" in out and "nothing was changed" in out, out
    assert len(out.strip().splitlines()) == 1 and "Traceback" not in out
    assert _summary(url) == before
    ours = f"sqlite:///{tmp_path / 'ours.db'}"
    invoke("status", "--storage", ours)
    code, out = invoke("import", str(path), "--storage", ours)
    assert code == 2 and "not made by sweeper" in out and "nothing was imported" in out, out
    assert _summary(ours) == []


def test_final_refuses_a_trial_without_recorded_hyperparameters(tmp_path):
    """A study that holds every recorded attribute but whose trials record no hyperparameters
    (sweeper did not train them): ``final`` refuses in one line with exit 2, never a KeyError."""
    url = f"sqlite:///{tmp_path / 'bare.db'}"
    _plain_study(url)
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    for key in recorded_attrs("cartpole/baseline"):
        study.set_user_attr(
            key, {"task": "cartpole", "method": "baseline", "preset": "smoke"}.get(key, [])
        )
    invoke("status", "--storage", url)  # the results tables
    code, out = invoke(
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--trials",
        "3",
        "--seeds",
        "2",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 2 and "records no hyperparameters" in out and "nothing was changed" in out, out
    assert len(out.strip().splitlines()) == 1 and "Traceback" not in out
