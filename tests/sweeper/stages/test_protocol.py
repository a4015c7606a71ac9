"""The sweep protocol end to end at smoke budget on cartpole, through the CLI.

One module-scoped storage holds the whole protocol (``protocol``), built once, in order, by
whichever test needs it first: every test passes alone, in any order and on any xdist worker
(the group keeps the module on one worker, so the protocol is built once).
"""

import optuna
import pytest
from optuna.trial import TrialState

import db
from studies import methods as M
from studies.hparams import BASELINE_OUTER, OUTER_NAMES
from tests.sweeper.conftest import invoke, with_sets

# tests that use these module fixtures are left out of the fast tier (tests/conftest.py)
WHOLE_RUN_FIXTURES = {"protocol"}

pytestmark = pytest.mark.xdist_group("sweep-protocol")

BASELINE = ("baseline", "--task", "cartpole", "--preset", "smoke", "--quiet")


@pytest.fixture(scope="module")
def protocol(tmp_path_factory):
    """A storage with the whole smoke protocol on cartpole: 4 baseline trials, the three grids on
    the best of the first 3 (outer-LR trained for real, the larger two with the instant fake
    trainer) and 64 final seeds per method from the best of the first 4 trials."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    url = f"sqlite:///{tmp_path_factory.mktemp('sweep') / 'sweeps.db'}"
    code, out = invoke(*with_sets(*BASELINE, "--trials", "4", "--storage", url))
    assert code == 0, out
    for method in M.PROTOCOL_OUTER:
        with pytest.MonkeyPatch.context() as mp:
            if (
                method != "outer-lr"
            ):  # the 40-point grid trains for real; the larger ones test the plumbing
                mp.setattr(runner, "train", fake_train)
                mp.setattr(runner, "capacity", fake_capacity)
            code, out = invoke(
                "grid",
                method,
                "--task",
                "cartpole",
                "--freeze-at",
                "3",
                "--storage",
                url,
                "--quiet",
            )
            assert code == 0, out
    code, out = invoke(
        "final",
        "--task",
        "cartpole",
        "--method",
        "all",
        "--trials",
        "4",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0, out
    return url


def trials_of(url, name, state=TrialState.COMPLETE):
    return [
        t for t in optuna.load_study(study_name=name, storage=url).get_trials() if t.state == state
    ]


def runs(url, **kw):
    with db.ResultsDB.open(url, create=False) as r:
        return r.runs_frame(**kw)


@pytest.mark.integration
def test_baseline_counts_resume_and_extend(cli, tmp_path):
    store = f"sqlite:///{tmp_path / 'baseline.db'}"
    code, out = cli(*with_sets(*BASELINE, "--trials", "3", "--storage", store))
    assert code == 0, out
    assert len(trials_of(store, "cartpole/baseline")) == 3
    df = runs(store)
    assert len(df) == 12 and set(df.phase) == {"sweep"} and set(df.method) == {"baseline"}
    assert df.seed.between(0, 10_000).all()
    study = optuna.load_study(study_name="cartpole/baseline", storage=store)
    assert (
        study.user_attrs["sampler"]["name"] == "TPESampler"
        and study.user_attrs["optuna_version"] == optuna.__version__
    )
    # re-running adds nothing
    code, _ = cli(*with_sets(*BASELINE, "--trials", "3", "--storage", store))
    assert code == 0 and len(runs(store)) == 12
    # a larger target adds only the difference
    code, _ = cli(*with_sets(*BASELINE, "--trials", "4", "--storage", store))
    assert code == 0 and len(trials_of(store, "cartpole/baseline")) == 4 and len(runs(store)) == 16
    # a different preset or search space is refused
    code, out = cli(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "5",
            "--preset",
            "quick",
            "--storage",
            store,
        )
    )
    assert code == 2 and "preset" in out
    code, out = cli(
        "baseline", "--task", "cartpole", "--trials", "5", "--preset", "smoke", "--storage", store
    )
    assert code == 2
    assert len(runs(store)) == 16


@pytest.mark.integration
@pytest.mark.parametrize("method", M.PROTOCOL_OUTER)
def test_grids_exact_points_on_frozen_base(cli, protocol, method, monkeypatch):
    store = protocol
    done = trials_of(store, f"cartpole/{method}")
    size = len(M.GRIDS[method].points())
    assert len(done) == size
    axes = dict(M.GRIDS[method].axes)
    got = sorted(tuple(t.params[n] for n in axes) for t in done)
    assert got == sorted(tuple(p[n] for n in axes) for p in M.GRIDS[method].points())
    base_trials = sorted(trials_of(store, "cartpole/baseline"), key=lambda t: t.number)[:3]
    base = max(base_trials, key=lambda t: t.value).user_attrs["hyperparameters"]
    df = runs(store, study_name=f"cartpole/{method}", phase="sweep")
    assert len(df) == 4 * size
    for hp in df.hyperparameters:
        assert {k: v for k, v in hp.items() if k not in OUTER_NAMES} == {
            k: v for k, v in base.items() if k not in OUTER_NAMES
        }
        for name in OUTER_NAMES:
            if name not in axes:
                assert hp[name] == BASELINE_OUTER[name]
    # re-running evaluates nothing again
    code, _ = cli(
        "grid", method, "--task", "cartpole", "--freeze-at", "3", "--storage", store, "--quiet"
    )
    assert (
        code == 0 and len(runs(store, study_name=f"cartpole/{method}", phase="sweep")) == 4 * size
    )


def test_final_64_seeds_disjoint(cli, protocol):
    store = protocol
    df = runs(store)
    finals = df[df.phase == "final"]
    assert finals.groupby("method").size().to_dict() == {m: 64 for m in M.PROTOCOL_METHODS}
    assert not set(finals.seed) & set(df[df.phase == "sweep"].seed)
    code, _ = cli(
        "final",
        "--task",
        "cartpole",
        "--method",
        "all",
        "--trials",
        "4",
        "--storage",
        store,
        "--quiet",
    )
    assert code == 0 and len(runs(store, phase="final")) == 64 * len(M.PROTOCOL_METHODS)


@pytest.mark.integration
def test_export_import_roundtrip(cli, protocol, tmp_path):
    store = protocol
    out = tmp_path / "shared.db"
    code, msg = cli("export", str(out), "--storage", store)
    assert code == 0, msg
    empty = f"sqlite:///{tmp_path / 'other.db'}"
    code, msg = cli("import", str(out), "--storage", empty)
    assert code == 0, msg
    cols = [
        "study_name",
        "trial_number",
        "task",
        "method",
        "phase",
        "seed",
        "final_return",
        "status",
        "total_timesteps",
    ]
    a = (
        runs(store)
        .sort_values(["study_name", "trial_number", "seed", "phase", "method"])[cols]
        .reset_index(drop=True)
    )
    b = (
        runs(empty)
        .sort_values(["study_name", "trial_number", "seed", "phase", "method"])[cols]
        .reset_index(drop=True)
    )
    assert a.equals(b)
    with db.ResultsDB.open(store, create=False) as r1, db.ResultsDB.open(empty, create=False) as r2:
        assert len(r1.evaluations_frame()) == len(r2.evaluations_frame())
        assert sorted(r1.evaluations_frame().mean_return.fillna(-1)) == sorted(
            r2.evaluations_frame().mean_return.fillna(-1)
        )
    for name in ("cartpole/baseline", "cartpole/outer-lr"):
        assert sorted(t.value for t in trials_of(store, name)) == sorted(
            t.value for t in trials_of(empty, name)
        )
    # importing twice adds nothing
    code, _ = cli("import", str(out), "--storage", empty)
    assert code == 0 and len(runs(empty)) == len(runs(store))
    from sweeper.commands.status import run_status

    rows = {r["study"]: r for r in run_status(empty)}
    assert (
        rows["cartpole/baseline"]["complete"] == 4
        and rows["cartpole/outer-nesterov"]["complete"] == 90
    )
    assert rows["cartpole/outer-lr"]["finals"] == 64


def test_invalid_inputs_exit_2_and_write_nothing(cli, protocol, tmp_path):
    store = protocol
    before = len(runs(store))
    fresh = tmp_path / "never.db"
    url = f"sqlite:///{fresh}"
    cases = [
        ("baseline", "--task", "nope", "--trials", "2", "--storage", url),
        ("baseline", "--task", "cartpole", "--trials", "0", "--storage", url),
        ("grid", "outer-sgd", "--task", "cartpole", "--storage", store),
        ("final", "--task", "cartpole", "--method", "adam", "--storage", store),
        ("grid", "outer-lr", "--task", "cartpole", "--freeze-at", "500", "--storage", store),
        (
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--storage",
            f"sqlite:///{tmp_path}/afile/x.db",
        ),
        (
            "pipeline",
            "--task",
            "cartpole",
            "--trials",
            "0",
            "--storage",
            url,
        ),  # 0 is refused, not "the default"
        (
            "pipeline",
            "--task",
            "cartpole",
            "--seeds",
            "0",
            "--storage",
            url,
        ),  # refused before the baseline runs
        ("pipeline", "--task", "cartpole", "--chunk", "0", "--storage", url),
        ("pipeline", "--task", "cartpole", "--freeze-at", "0", "--storage", url),
    ]
    (tmp_path / "afile").write_text("not a directory")
    for args in cases:
        code, msg = cli(*args)
        assert code == 2, (args, msg)
    assert not fresh.exists()
    notdb = tmp_path / "notes.db"
    notdb.write_text("hello")
    code, msg = cli(
        "baseline", "--task", "cartpole", "--trials", "1", "--storage", f"sqlite:///{notdb}"
    )
    assert code == 2 and notdb.read_text() == "hello"
    code, msg = cli("import", str(notdb), "--storage", store)
    assert code == 2
    assert len(runs(store)) == before
