"""Studies recorded before a trainer setting existed (``studies.hparams.LEGACY``) go on as they were
trained: resumed baseline trials, grids on their base and their finals use the legacy values."""

import json
import sqlite3

import optuna
import pytest

import db
from studies import hparams as H
from tests.sweeper.conftest import with_sets
from tests.sweeper.fake_trainer import fake_capacity, fake_train

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands


@pytest.fixture
def fake(monkeypatch):
    from sweeper.execution import runner

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)


def _drop_names(path, names, studies_too: bool = False) -> None:
    """Delete ``names`` from the hyperparameters of every trial and agent of the SQLite storage
    ``path`` (and, with ``studies_too``, the studies' ``trainer`` record)."""
    con = sqlite3.connect(path)
    with con:
        if studies_too:
            con.execute("DELETE FROM study_user_attributes WHERE key = 'trainer'")
        for rid, value in con.execute(
            "SELECT trial_user_attribute_id, value_json FROM trial_user_attributes "
            "WHERE key = 'hyperparameters'"
        ).fetchall():
            hp = {k: v for k, v in json.loads(value).items() if k not in names}
            con.execute(
                "UPDATE trial_user_attributes SET value_json = ? WHERE trial_user_attribute_id = ?",
                (json.dumps(hp), rid),
            )
        for rid, value in con.execute("SELECT id, hyperparameters FROM runs").fetchall():
            hp = {k: v for k, v in json.loads(value).items() if k not in names}
            con.execute("UPDATE runs SET hyperparameters = ? WHERE id = ?", (json.dumps(hp), rid))
    con.close()


def make_legacy(path):
    """Rewrite a storage as the trainer before ``H.LEGACY`` would have left it: no ``trainer``
    record on the studies, no legacy names in the trials' or the agents' hyperparameters."""
    _drop_names(path, H.LEGACY, studies_too=True)


def hyperparameters(url, study):
    with db.ResultsDB.open(url, create=False) as r:
        return list(r.runs_frame(study_name=study).hyperparameters)


def test_a_new_study_records_the_current_trainer(cli, fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = cli(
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
    today = {k: H.spec(k).default for k in H.LEGACY}
    assert study.user_attrs["trainer"] == today
    assert today["adv_norm"] == "batch" and today["lr_schedule"] == "iteration"
    assert all(
        {k: hp[k] for k in H.LEGACY} == today for hp in hyperparameters(url, "cartpole/baseline")
    )


# the network and optimizer options (issue 32) came after the trainer record: a study recorded with
# adv_norm and lr_schedule alone predates them
NETWORK_OPTIONS = ("activation", "kernel_init", "bias_init", "optimizer", "vf_coef")


def test_a_study_recorded_before_the_network_options_goes_on_with_the_old_network(
    cli, fake, tmp_path
):
    path = tmp_path / "old.db"
    url = f"sqlite:///{path}"
    smoke = ("--task", "cartpole", "--preset", "smoke", "--storage", url, "--quiet")
    code, out = cli(*with_sets("baseline", "--trials", "2", *smoke))
    assert code == 0, out
    _drop_names(path, NETWORK_OPTIONS)
    con = sqlite3.connect(path)
    with con:
        con.execute(
            "UPDATE study_user_attributes SET value_json = ? WHERE key = 'trainer'",
            (json.dumps({"adv_norm": "batch", "lr_schedule": "iteration"}),),
        )
    con.close()
    legacy = {k: H.LEGACY[k] for k in NETWORK_OPTIONS}
    code, out = cli(*with_sets("baseline", "--trials", "3", *smoke, "--set", "activation=tanh"))
    assert (
        code == 2 and f"activation={legacy['activation']}" in out and "predates the setting" in out
    )
    code, out = cli(*with_sets("baseline", "--trials", "3", *smoke))
    assert code == 0, out
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    # the record grows by the values its trials were trained with; what it held stays
    assert study.user_attrs["trainer"] == {
        "adv_norm": "batch",
        "lr_schedule": "iteration",
        **legacy,
    }
    new = [t for t in study.get_trials() if t.number == 2][0]
    assert {k: new.user_attrs["hyperparameters"][k] for k in NETWORK_OPTIONS} == legacy
    code, out = cli(
        *with_sets("baseline", "--trials", "4", *smoke)
    )  # and resumes again with the grown record
    assert code == 0, out
    assert len(optuna.load_study(study_name="cartpole/baseline", storage=url).get_trials()) == 4


def test_a_legacy_study_goes_on_with_the_legacy_trainer(cli, fake, tmp_path):
    path = tmp_path / "old.db"
    url = f"sqlite:///{path}"
    code, out = cli(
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
    make_legacy(path)
    # a value other than the legacy one is refused: the study's trials were trained without it
    code, out = cli(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "3",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
            "--set",
            "adv_norm=batch",
        )
    )
    assert code == 2 and "adv_norm=minibatch" in out
    code, out = cli(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "3",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    assert study.user_attrs["trainer"] == H.LEGACY
    new = [t for t in study.get_trials() if t.number == 2][0]
    assert {k: new.user_attrs["hyperparameters"][k] for k in H.LEGACY} == H.LEGACY
    # a grid on the legacy base trains its points the way the base was trained
    code, out = cli(
        "grid", "outer-lr", "--task", "cartpole", "--freeze-at", "3", "--storage", url, "--quiet"
    )
    assert code == 0, out
    assert all(
        {k: hp[k] for k in H.LEGACY} == H.LEGACY for hp in hyperparameters(url, "cartpole/outer-lr")
    )
    code, out = cli(
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--seeds",
        "4",
        "--trials",
        "3",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0, out
    with db.ResultsDB.open(url, create=False) as r:
        finals = r.runs_frame(phase="final")
    assert len(finals) == 4 and all(
        {k: hp[k] for k in H.LEGACY} == H.LEGACY for hp in finals.hyperparameters
    )


def strip_outer(path):
    """Rewrite a storage as it was before the adaptive outer optimizers (``H.LEGACY_OUTER``): no
    such names in the trials' or the agents' hyperparameters."""
    _drop_names(path, H.LEGACY_OUTER)


def test_a_storage_from_before_the_adaptive_optimizers_resumes_and_tops_up_its_finals(
    cli, fake, tmp_path
):
    from analysis.scores import configuration_key

    path = tmp_path / "old.db"
    url = f"sqlite:///{path}"
    base = with_sets(
        "baseline", "--task", "cartpole", "--preset", "smoke", "--storage", url, "--quiet"
    )
    assert cli(*base, "--trials", "2")[0] == 0
    assert (
        cli(
            "grid",
            "outer-lr",
            "--task",
            "cartpole",
            "--freeze-at",
            "2",
            "--storage",
            url,
            "--quiet",
        )[0]
        == 0
    )
    final = (
        "final",
        "--task",
        "cartpole",
        "--method",
        "outer-lr",
        "--trials",
        "2",
        "--storage",
        url,
        "--quiet",
    )
    assert cli(*final, "--seeds", "2")[0] == 0
    strip_outer(path)
    assert not any(
        set(hp) & set(H.LEGACY_OUTER) for hp in hyperparameters(url, "cartpole/outer-lr")
    )
    # the baseline and the grid go on; the finals are topped up with the same configuration
    assert cli(*base, "--trials", "3")[0] == 0
    assert (
        cli(
            "grid",
            "outer-lr",
            "--task",
            "cartpole",
            "--freeze-at",
            "2",
            "--storage",
            url,
            "--quiet",
        )[0]
        == 0
    )
    code, out = cli(*final, "--seeds", "4")
    assert code == 0, out
    with db.ResultsDB.open(url, create=False) as r:
        finals = r.runs_frame(phase="final")
    assert len(finals) == 4
    assert (
        sum(bool(set(hp) & set(H.LEGACY_OUTER)) for hp in finals.hyperparameters) == 2
    )  # the top-up's record them
    assert (
        finals.hyperparameters.map(configuration_key).nunique() == 1
    )  # one configuration all the same
    # and a later command sees one configuration in those finals, not finals mixed by an earlier version
    code, out = cli(*final, "--seeds", "5")
    assert code == 0, out
    with db.ResultsDB.open(url, create=False) as r:
        assert len(r.runs_frame(phase="final")) == 5
