"""``sweeper coopt METHOD``: base and outer hyperparameters searched together by the baseline's
TPE stage, its finals beside the frozen-base ones, and the report's Co-optimisation section.
Trains with the instant fake trainer at the smoke preset.

One module-scoped storage (``storage``) holds a smoke protocol on cartpole: 3 baseline trials, the
outer-LR grid on their best, a 3-trial co-optimisation of outer-LR, and 64 final seeds of outer-LR
and of its co-optimisation."""

import os
import subprocess
import sys

import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState

import db
from studies import coopt as C
from studies import methods as M
from studies import search_space as S
from tests.sweeper.conftest import invoke, with_sets
from tests.sweeper.workers import REPO, env

pytestmark = pytest.mark.xdist_group("coopt")

TASK = "cartpole"


def coopt(method, trials, url):
    return invoke(
        *with_sets(
            "coopt",
            method,
            "--task",
            TASK,
            "--preset",
            "smoke",
            "--trials",
            str(trials),
            "--storage",
            url,
            "--quiet",
        )
    )


def complete(url, name):
    return sorted(
        (
            t
            for t in optuna.load_study(study_name=name, storage=url).get_trials()
            if t.state == TrialState.COMPLETE
        ),
        key=lambda t: t.number,
    )


def runs(url, **kw):
    with db.ResultsDB.open(url, create=False) as r:
        return r.runs_frame(**kw)


@pytest.fixture
def fake(monkeypatch):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setattr(runner, "prepare", fake_prepare)


@pytest.fixture(scope="module")
def storage(tmp_path_factory):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train

    url = f"sqlite:///{tmp_path_factory.mktemp('coopt') / 'sweeps.db'}"
    steps = [
        with_sets(
            "baseline",
            "--task",
            TASK,
            "--preset",
            "smoke",
            "--trials",
            "3",
            "--storage",
            url,
            "--quiet",
        ),
        ["grid", "outer-lr", "--task", TASK, "--freeze-at", "3", "--storage", url, "--quiet"],
        with_sets(
            "coopt",
            "outer-lr",
            "--task",
            TASK,
            "--preset",
            "smoke",
            "--trials",
            "3",
            "--storage",
            url,
            "--quiet",
        ),
        [
            "final",
            "--task",
            TASK,
            "--method",
            "outer-lr",
            "--trials",
            "3",
            "--storage",
            url,
            "--quiet",
        ],
        [
            "final",
            "--task",
            TASK,
            "--method",
            "coopt-outer-lr",
            "--trials",
            "3",
            "--storage",
            url,
            "--quiet",
        ],
    ]
    with pytest.MonkeyPatch.context() as mp:
        for name, f in (
            ("train", fake_train),
            ("capacity", fake_capacity),
            ("prepare", fake_prepare),
        ):
            mp.setattr(runner, name, f)
        for args in steps:
            code, out = invoke(*args)
            assert code == 0, (args, out)
    return url


@pytest.mark.integration
@pytest.mark.parametrize(
    "method", [m for m in M.OUTER_METHODS if m != "outer-lr"]
)  # outer-lr: ``storage``
def test_trials_search_base_and_outer_together_and_resume_toward_a_larger_target(
    fake, tmp_path, method
):
    url = f"sqlite:///{tmp_path / 's.db'}"
    name = f"{TASK}/coopt-{method}"
    code, out = coopt(method, 3, url)
    assert code == 0, out
    assert f"{name}: 3/3 complete trials, 3 new" in out
    trials = complete(url, name)
    assert [t.number for t in trials] == [0, 1, 2]
    searched = {d.name: d for d in C.space(method)}
    fixed = {s.split("=")[0] for s in with_sets()[1::2]}
    for t in trials:
        # every searched dimension less the --set ones: the base's and the method's axes together
        names = {
            f"log2_{n}" if searched[n].scale == "pow2" else n for n in searched if n not in fixed
        }
        assert set(t.params) == names
        for axis in M.get(method).axes:
            lo, hi = M.get(method).grid.bounds(axis)
            assert lo <= t.params[axis] <= hi
            assert (
                t.user_attrs["hyperparameters"][axis] == t.params[axis]
            )  # what trained is what TPE asked
        assert (
            t.user_attrs["seeds"] == sorted(t.user_attrs["seeds"])
            and len(t.user_attrs["seeds"]) == S.SEEDS_PER_TRIAL
        )
    axis = M.get(method).axes[0]
    assert len({t.params[axis] for t in trials}) == 3  # sampled, not one fixed value
    df = runs(url)
    assert (
        len(df) == 3 * S.SEEDS_PER_TRIAL
        and set(df.method) == {f"coopt-{method}"}
        and set(df.phase) == {"sweep"}
    )
    assert set(df.study_name) == {name} and df.seed.between(*S.TUNING_SEED_RANGE).all()
    study = optuna.load_study(study_name=name, storage=url)
    from sweeper.state.studies import TPE_ARGS, sampler_record

    assert study.user_attrs["sampler"] == sampler_record(0, TPE_ARGS)  # the baseline's sampler
    assert study.user_attrs["search_space"] == S.space_signature(
        tuple(d for d in C.space(method) if d.name not in fixed)
    )
    # re-running adds nothing; a larger target adds only the difference
    code, out = coopt(method, 3, url)
    assert code == 0 and len(runs(url)) == 12, out
    code, out = coopt(method, 5, url)
    assert code == 0, out
    assert f"{name}: 5/5 complete trials, 2 new" in out
    assert [t.number for t in complete(url, name)] == [0, 1, 2, 3, 4] and len(runs(url)) == 20
    assert optuna.load_study(study_name=name, storage=url).user_attrs["target"] == 5


@pytest.mark.integration
def test_seeds_are_drawn_as_the_baseline_draws_them(storage):
    from sweeper.stages.baseline import tuning_seeds

    name = f"{TASK}/coopt-outer-lr"
    for t in complete(storage, name):
        assert t.user_attrs["seeds"] == tuning_seeds(0, name, t.number)
    df = runs(storage, study_name=name, phase="sweep")
    assert sorted(df.groupby("trial_number")["seed"].apply(sorted).tolist()) == sorted(
        tuning_seeds(0, name, n) for n in range(3)
    )


def test_finals_train_the_best_trial_with_fresh_seeds_beside_the_frozen_base_ones(storage):
    name = f"{TASK}/coopt-outer-lr"
    best = max(complete(storage, name), key=lambda t: t.value)
    finals = runs(storage, phase="final")
    assert finals.groupby("method").size().to_dict() == {
        "outer-lr": S.FINAL_SEEDS,
        "coopt-outer-lr": S.FINAL_SEEDS,
    }
    mine = finals[finals.method == "coopt-outer-lr"]
    assert set(mine.study_name) == {name}
    assert sorted(mine.seed) == [S.FINAL_SEED_START + i for i in range(S.FINAL_SEEDS)]
    assert not set(mine.seed) & set(runs(storage, phase="sweep").seed)
    for hp in mine.hyperparameters:
        assert hp == best.user_attrs["hyperparameters"]
    frozen = finals[finals.method == "outer-lr"].hyperparameters.iloc[0]
    assert (
        frozen["outer_lr"] != hp["outer_lr"] or frozen["actor_lr"] != hp["actor_lr"]
    )  # another configuration
    record = optuna.load_study(study_name=name, storage=storage).user_attrs["final_config"]
    assert (
        record["source"]
        == f"best of the first 3 completed coopt-outer-lr trials: trial {best.number}"
    )
    code, out = invoke(
        "final",
        "--task",
        TASK,
        "--method",
        "coopt-outer-lr",
        "--trials",
        "3",
        "--storage",
        storage,
        "--quiet",
    )
    assert code == 0 and "0 added, 64 stored" in out, out


@pytest.mark.integration
def test_the_report_compares_the_co_optimisation_with_the_baseline_and_the_frozen_base(
    storage, tmp_path
):
    out_dir = tmp_path / "report"
    code, out = invoke("report", "--storage", storage, "--out", str(out_dir), "--reps", "20")
    assert code == 0, out
    assert (out_dir / "figures" / f"coopt_history_{TASK}.png").read_bytes().startswith(b"\x89PNG")
    assert (out_dir / "figures" / "coopt_improvement.png").exists()
    html = (out_dir / "index.html").read_text()
    assert "<h2>Co-optimisation</h2>" in html and "Outer-LR (co-opt.)" in html
    history = pd.read_csv(out_dir / "coopt_history.csv")
    assert history.groupby("method").size().to_dict() == {"baseline": 3, "coopt-outer-lr": 3}
    assert (history.groupby("method")["best_so_far"].diff().dropna() >= 0).all()
    poi = pd.read_csv(out_dir / "coopt_improvement.csv")
    assert poi[["task", "method", "against", "seeds"]].values.tolist() == [
        [TASK, "coopt-outer-lr", "outer-lr", 64]
    ]
    row = poi.iloc[0]
    assert 0.0 <= row["lower"] <= row["point"] <= row["upper"] <= 1.0
    finals = pd.read_csv(out_dir / "task_finals.csv")
    assert set(finals["method"]) == {"outer-lr", "coopt-outer-lr"}  # beside each other per task


@pytest.mark.integration
def test_the_report_has_no_co_optimisation_section_without_a_study(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            TASK,
            "--preset",
            "smoke",
            "--trials",
            "2",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    code, out = invoke(
        "report", "--storage", url, "--out", str(tmp_path / "report"), "--reps", "10"
    )
    assert code == 0, out
    assert "Co-optimisation" not in (tmp_path / "report" / "index.html").read_text()
    assert not list((tmp_path / "report" / "figures").glob("coopt_*"))


def test_a_co_optimisation_at_another_preset_than_the_baseline_is_refused(fake, storage):
    code, out = invoke(
        *with_sets(
            "coopt",
            "outer-nesterov",
            "--task",
            TASK,
            "--preset",
            "quick",
            "--trials",
            "2",
            "--storage",
            storage,
            "--quiet",
        )
    )
    assert code == 2 and "used preset 'smoke'" in out and "--preset smoke" in out


@pytest.mark.integration
@pytest.mark.parametrize(
    "args, says",
    [
        (["coopt", "baseline"], "'baseline' has no outer hyperparameters to co-optimise"),
        (["coopt", "sgd"], "unknown outer method 'sgd'"),
        (["coopt", "coopt-outer-lr"], "'coopt-outer-lr' is a co-optimised variant already"),
        (
            ["coopt", "outer-lr", "--trials", "0"],
            "--trials 0 is not allowed; allowed: 1..1,000,000",
        ),
        (
            ["coopt", "outer-lr", "--trials", "-4"],
            "--trials -4 is not allowed; allowed: 1..1,000,000",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_what_is_allowed(tmp_path, args, says):
    path = tmp_path / "never.db"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "tests.sweeper.fake_trainer",
            *args,
            "--task",
            TASK,
            "--preset",
            "smoke",
            "--storage",
            f"sqlite:///{path}",
            "--quiet",
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], done.stderr
    if "--trials" not in args:
        assert lines[0].endswith(f"allowed: {', '.join(M.OUTER_METHODS)}")
    assert not os.path.exists(path)  # nothing written


def test_finals_of_a_co_optimisation_that_was_never_run_are_refused(storage):
    code, out = invoke(
        "final", "--task", TASK, "--method", "coopt-biased-init", "--storage", storage, "--quiet"
    )
    assert code == 2 and "run `sweeper coopt biased-init --task cartpole` first" in out
    code, out = invoke(
        "final", "--task", TASK, "--method", "coopt-sgd", "--storage", storage, "--quiet"
    )
    assert code == 2 and "unknown method 'coopt-sgd'" in out


@pytest.mark.integration
def test_workers_share_the_trials_and_stop_at_exactly_the_target(tmp_path):
    from tests.sweeper.workers import rows, run, trials

    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = run(
        *with_sets(
            "coopt",
            "biased-init",
            "--task",
            TASK,
            "--preset",
            "smoke",
            "--trials",
            "4",
            "--storage",
            url,
            "--workers",
            "2",
            "--quiet",
        ),
        FAKE_TRAIN_SECONDS=0.5,
    )
    assert code == 0, out
    name = f"{TASK}/coopt-biased-init"
    states = sorted((t.number, t.state.name) for t in trials(url, name))
    assert states == [(n, "COMPLETE") for n in range(4)], states
    df = rows(url, study_name=name)
    assert len(df) == 16 and not df.duplicated(["trial_number", "seed"]).any()
