"""db.optuna_rows.record_intermediate_values: a trial's learning curve in one transaction, read back
by Optuna as if written value by value."""

from __future__ import annotations

import math

import optuna
import pytest

from db.optuna_rows import record_intermediate_values
from db.storage import resolve_url

optuna.logging.set_verbosity(optuna.logging.WARNING)


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_intermediate_values_in_one_write_read_back_by_optuna(backend: str, tmp_path, request) -> None:
    url = resolve_url(f"sqlite:///{tmp_path / 's.db'}" if backend == "sqlite"
                      else request.getfixturevalue("postgres").create_database())
    storage = optuna.storages.RDBStorage(url)
    study = optuna.create_study(storage=storage, study_name="t/baseline", direction="maximize")
    trial = study.ask()
    trial.report(-1.0, 0)
    assert record_intermediate_values(storage.engine, trial._trial_id,
                                      {0: 1.5, 10: float("nan"), 20: float("inf"), 30: float("-inf")})
    assert record_intermediate_values(storage.engine, trial._trial_id, {30: 4.0})  # a step again: replaced
    study.tell(trial, 2.0)
    got = optuna.load_study(study_name="t/baseline", storage=url).trials[0].intermediate_values
    assert sorted(got) == [0, 10, 20, 30]
    assert got[0] == 1.5 and math.isnan(got[10]) and got[20] == math.inf and got[30] == 4.0
    assert not record_intermediate_values(storage.engine, trial._trial_id, {40: 1.0})  # finished: nothing
    assert 40 not in optuna.load_study(study_name="t/baseline", storage=url).trials[0].intermediate_values
    assert not record_intermediate_values(storage.engine, 10_000, {0: 1.0})  # no such trial


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_user_attrs_in_one_write_read_back_by_optuna(backend: str, tmp_path, request) -> None:
    from db.optuna_rows import set_user_attrs

    url = resolve_url(f"sqlite:///{tmp_path / 's.db'}" if backend == "sqlite"
                      else request.getfixturevalue("postgres").create_database())
    storage = optuna.storages.RDBStorage(url)
    study = optuna.create_study(storage=storage, study_name="t/baseline", direction="maximize")
    trial = study.ask()
    trial.set_user_attr("owner", "old")
    assert set_user_attrs(storage.engine, trial._trial_id, {"hyperparameters": {"gamma": 0.99, "n": [1, 2]},
                                                            "seeds": [3, 4], "owner": "w1"})
    study.tell(trial, 1.0)
    got = optuna.load_study(study_name="t/baseline", storage=url).trials[0].user_attrs
    assert got == {"hyperparameters": {"gamma": 0.99, "n": [1, 2]}, "seeds": [3, 4], "owner": "w1"}
    assert not set_user_attrs(storage.engine, trial._trial_id, {"owner": "w2"})  # finished: nothing
    assert optuna.load_study(study_name="t/baseline", storage=url).trials[0].user_attrs["owner"] == "w1"
