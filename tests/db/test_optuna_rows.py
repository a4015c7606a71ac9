"""db.optuna_rows' writes on Optuna's tables (a trial's learning curve and attributes, a trial told,
grid points' trials created, in one transaction each) read back by Optuna as its own API's, and its
count of a study's trials by state."""

from __future__ import annotations

import math

import optuna
import pytest

from db.optuna_rows import record_intermediate_values
from db.storage import resolve_url

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

optuna.logging.set_verbosity(optuna.logging.WARNING)


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_intermediate_values_in_one_write_read_back_by_optuna(
    backend: str, tmp_path, request
) -> None:
    url = resolve_url(
        f"sqlite:///{tmp_path / 's.db'}"
        if backend == "sqlite"
        else request.getfixturevalue("postgres").create_database()
    )
    storage = optuna.storages.RDBStorage(url)
    study = optuna.create_study(storage=storage, study_name="t/baseline", direction="maximize")
    trial = study.ask()
    trial.report(-1.0, 0)
    assert record_intermediate_values(
        storage.engine,
        trial._trial_id,
        {0: 1.5, 10: float("nan"), 20: float("inf"), 30: float("-inf")},
    )
    assert record_intermediate_values(
        storage.engine, trial._trial_id, {30: 4.0}
    )  # a step again: replaced
    study.tell(trial, 2.0)
    got = optuna.load_study(study_name="t/baseline", storage=url).trials[0].intermediate_values
    assert sorted(got) == [0, 10, 20, 30]
    assert got[0] == 1.5 and math.isnan(got[10]) and got[20] == math.inf and got[30] == 4.0
    assert not record_intermediate_values(
        storage.engine, trial._trial_id, {40: 1.0}
    )  # finished: nothing
    assert (
        40
        not in optuna.load_study(study_name="t/baseline", storage=url).trials[0].intermediate_values
    )
    assert not record_intermediate_values(storage.engine, 10_000, {0: 1.0})  # no such trial


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_user_attrs_in_one_write_read_back_by_optuna(backend: str, tmp_path, request) -> None:
    from db.optuna_rows import set_user_attrs

    url = resolve_url(
        f"sqlite:///{tmp_path / 's.db'}"
        if backend == "sqlite"
        else request.getfixturevalue("postgres").create_database()
    )
    storage = optuna.storages.RDBStorage(url)
    study = optuna.create_study(storage=storage, study_name="t/baseline", direction="maximize")
    trial = study.ask()
    trial.set_user_attr("owner", "old")
    assert set_user_attrs(
        storage.engine,
        trial._trial_id,
        {"hyperparameters": {"gamma": 0.99, "n": [1, 2]}, "seeds": [3, 4], "owner": "w1"},
    )
    study.tell(trial, 1.0)
    got = optuna.load_study(study_name="t/baseline", storage=url).trials[0].user_attrs
    assert got == {"hyperparameters": {"gamma": 0.99, "n": [1, 2]}, "seeds": [3, 4], "owner": "w1"}
    assert not set_user_attrs(storage.engine, trial._trial_id, {"owner": "w2"})  # finished: nothing
    assert (
        optuna.load_study(study_name="t/baseline", storage=url).trials[0].user_attrs["owner"]
        == "w1"
    )


def _fresh(backend: str, tmp_path, request) -> tuple[str, optuna.storages.RDBStorage, optuna.Study]:
    url = resolve_url(
        f"sqlite:///{tmp_path / 's.db'}"
        if backend == "sqlite"
        else request.getfixturevalue("postgres").create_database()
    )
    storage = optuna.storages.RDBStorage(url)
    return (
        url,
        storage,
        optuna.create_study(storage=storage, study_name="t/baseline", direction="maximize"),
    )


def _as_optuna_tells(study: optuna.Study) -> list[tuple]:
    return [
        (t.number, t.state, t.values, t.intermediate_values, t.user_attrs)
        for t in optuna.load_study(study_name=study.study_name, storage=study._storage).trials
    ]


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_finish_trial_reads_back_as_optunas_tell(backend: str, tmp_path, request) -> None:
    """One transaction per trial told, and Optuna reads it back exactly as the trials that its own
    ``tell`` finished: COMPLETE with a value (an infinity too), FAIL with the failure, the curve."""
    from db.optuna_rows import finish_trial, study_id

    _, ours_storage, ours = _fresh(backend, tmp_path, request)
    theirs = optuna.create_study(storage=ours_storage, study_name="t/theirs", direction="maximize")
    cases = [
        (1.5, {0: 1.0, 10: 1.5}, None),
        (math.inf, {}, None),
        (None, {0: 2.0}, "no finite evaluation"),
    ]
    sid = study_id(ours_storage.engine, "t/baseline")
    assert sid is not None and study_id(ours_storage.engine, "t/none") is None
    for value, curve, failure in cases:
        mine, ref = ours.ask(), theirs.ask()
        assert finish_trial(
            ours_storage.engine,
            sid,
            mine.number,
            value=value,
            intermediate=curve,
            user_attrs=None if failure is None else {"failure": failure},
        )
        for step, v in curve.items():
            ref.report(v, step)
        if failure is None:
            theirs.tell(ref, value)
        else:
            ref.set_user_attr("failure", failure)
            theirs.tell(ref, state=optuna.trial.TrialState.FAIL)
    assert _as_optuna_tells(ours) == _as_optuna_tells(theirs)
    assert all(t.datetime_complete is not None for t in ours.get_trials())
    # a trial finished already (by another worker) is left as it is: False, nothing written
    assert not finish_trial(ours_storage.engine, sid, 0, value=9.0, intermediate={50: 9.0})
    assert not finish_trial(ours_storage.engine, sid, 99, value=9.0)  # no such trial
    assert _as_optuna_tells(ours) == _as_optuna_tells(theirs)
    with pytest.raises(ValueError, match="NaN"):
        finish_trial(ours_storage.engine, sid, ours.ask().number, value=math.nan)


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_running_trials_created_together_read_back_as_optunas(
    backend: str, tmp_path, request
) -> None:
    """Grid points' trials, a chunk in one transaction: numbered after the study's trials as
    Optuna numbers them, their fixed params and attributes read back by Optuna."""
    from db.optuna_rows import create_running_trials, state_counts, study_id

    _, storage, study = _fresh(backend, tmp_path, request)
    study.ask()  # trial 0 exists
    dist = optuna.distributions.FloatDistribution(0.1, 4.0)
    dj = optuna.distributions.distribution_to_json(dist)
    numbers = create_running_trials(
        storage.engine,
        study_id(storage.engine, "t/baseline"),
        [({"outer_lr": (0.5, dj)}, {"grid_id": 0}), ({"outer_lr": (2.0, dj)}, {"grid_id": 1})],
    )
    assert numbers == [1, 2]
    trials = optuna.load_study(study_name="t/baseline", storage=storage).trials
    assert [(t.number, t.state, t.params, t.distributions, t.user_attrs) for t in trials[1:]] == [
        (1, optuna.trial.TrialState.RUNNING, {"outer_lr": 0.5}, {"outer_lr": dist}, {"grid_id": 0}),
        (2, optuna.trial.TrialState.RUNNING, {"outer_lr": 2.0}, {"outer_lr": dist}, {"grid_id": 1}),
    ]
    study.tell(1, 3.0)
    storage.set_trial_user_attr(trials[2]._trial_id, "failure", "x")
    study.tell(2, state=optuna.trial.TrialState.FAIL)
    study.tell(study.ask(), state=optuna.trial.TrialState.FAIL)  # another failure
    counts = state_counts(storage.engine, study_id(storage.engine, "t/baseline"), "x")
    assert counts == {"RUNNING": 1, "COMPLETE": 1, "FAIL": 2, "FAIL:x": 1}
