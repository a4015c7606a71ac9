"""``sweeper report`` on a real storage: the reproducibility card carries what the sweep commands
recorded (the sampler's arguments, the search space, the frozen base, the finals' configuration,
the workers' host, Optuna's version), all read back from the storage. Trains with the instant fake
trainer."""

import optuna
import pandas as pd
import pytest

from tests.sweeper.conftest import with_sets

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands


def test_the_card_is_read_from_the_storage(cli, tmp_path, monkeypatch):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setenv("SWEEPER_HOSTNAME", "card-host-7")
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    steps = [
        with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "3",
            "--preset",
            "smoke",
            "--seed",
            "5",
            "--storage",
            url,
            "--quiet",
        ),
        ["grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"],
        [
            "final",
            "--task",
            "cartpole",
            "--method",
            "outer-lr",
            "--seeds",
            "2",
            "--trials",
            "3",
            "--storage",
            url,
            "--quiet",
        ],
    ]
    for args in steps:
        code, out = cli(*args)
        assert code == 0, out
    out_dir = tmp_path / "report"
    code, out = cli("report", "--storage", url, "--out", str(out_dir), "--reps", "20")
    assert code == 0, out

    card = pd.read_csv(out_dir / "reproducibility.csv").set_index(["item", "scope"])["value"]
    tasks = pd.read_csv(out_dir / "reproducibility_tasks.csv").set_index(["item", "scope"])["value"]
    assert card[("HPO method", "baseline")].startswith(
        "TPESampler(n_startup_trials=10, n_ei_candidates=24, multivariate=False, constant_liar=True), seed 5"
    )
    space = tasks[("search space", "cartpole / baseline")]
    assert space.startswith("7 dimensions (the paper's space less 4 dimensions fixed by --set)")
    assert "Fixed: hidden_size=8, num_envs=4" in space
    assert (
        tasks[("search space", "cartpole / outer-lr")]
        == "40 points: σ (outer_lr) 0.1..4, 40 values"
    )
    assert card[("budget per agent", "all")].startswith("preset smoke: 4096 steps")
    assert card[("hosts", "all")] == "card-host-7: 3 trials, 40 grid points, 2 final seeds"
    assert (
        card[("test seeds", "all")]
        == "2 seeds in 1,000,000..1,000,001; disjoint from every tuning seed"
    )
    assert card[("software", "recorded")] == f"optuna {optuna.__version__}"
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    base = study.user_attrs["frozen_base"]["2"]
    assert tasks[("frozen base", "cartpole")].startswith(
        f"trial #{base}, best of the first 2 completed"
    )
    grid = optuna.load_study(study_name="cartpole/outer-lr", storage=url)
    chosen = grid.user_attrs["final_config"]
    assert tasks[("final configuration", "cartpole / outer-lr")] == (
        f"{chosen['source']}; σ={chosen['hyperparameters']['outer_lr']:g}"
    )
    wall = pd.read_csv(out_dir / "wall_time.csv")
    assert wall.set_index("phase")["agents"].to_dict() == {"final": 2, "sweep": 3 * 4 + 40 * 4}


def test_a_cartpole_pipeline_reports_its_finals_and_nothing_of_suites_never_run(
    cli, tmp_path, monkeypatch
):
    """Issue 25: after a cartpole-only pipeline the report has the four methods' finals per task
    (IQM, mean and their intervals, agents), no "missing" line for Brax / Jumanji / MinAtar, and no
    importance chart from 3 trials, but the reason."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    code, out = cli(
        *with_sets(
            "pipeline",
            "--task",
            "cartpole",
            "--preset",
            "smoke",
            "--trials",
            "3",
            "--freeze-at",
            "3",
            "--seeds",
            "3",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    out_dir = tmp_path / "report"
    code, out = cli("report", "--storage", url, "--out", str(out_dir), "--reps", "50")
    assert code == 0, out
    missing = [line.strip() for line in out.splitlines() if line.strip().startswith("missing:")]
    assert len(missing) == 1 and missing[0].startswith(
        "missing: cartpole: 3 completed baseline trials"
    ), out
    assert "at least 20 needed" in missing[0]
    for suite in ("Brax", "Jumanji", "MinAtar", "no suite has final agents"):
        assert suite not in out
    table = pd.read_csv(out_dir / "task_finals.csv")
    assert set(table["task"]) == {"cartpole"} and set(table["suite"]) == {"sanity"}
    assert sorted(table["method"].unique()) == [
        "baseline",
        "biased-init",
        "outer-lr",
        "outer-nesterov",
    ]
    assert table["agents"].eq(3).all() and len(table) == 4 * 2 * 2
    assert (
        (table["lower"] <= table["point"] + 1e-9) & (table["point"] <= table["upper"] + 1e-9)
    ).all()
    figures = {p.name for p in (out_dir / "figures").iterdir()}
    assert "task_finals_sanity.png" in figures and "baseline_importance_cartpole.png" not in figures
    page = (out_dir / "index.html").read_text()
    assert (
        "<details open><summary>Final agents per task and method" in page
    )  # the result here: unfolded
    assert "cartpole: no hyperparameter importance chart: 3 completed baseline trials" in page


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_trials_frame_read_from_the_rows_is_what_optuna_reads(backend, tmp_path, request):
    """The report reads Optuna's trial rows directly (db.optuna_rows.trial_rows), not through
    get_trials, which builds every attribute and intermediate value: the frame is what Optuna's
    own reading gives, for every state, parameter kind and value (an infinity included)."""
    import math

    import optuna

    from sweeper.commands.report import TRIAL_COLUMNS, load_studies, trials_frame
    from sweeper.state.storage import open_storage

    url = (
        f"sqlite:///{tmp_path / 's.db'}"
        if backend == "sqlite"
        else request.getfixturevalue("postgres").create_database()
    )
    with open_storage(url) as st:
        for name in ("hopper/baseline", "hopper/outer-lr"):
            study = optuna.create_study(
                study_name=name,
                storage=st.optuna,
                direction="maximize",
                sampler=optuna.samplers.RandomSampler(seed=0),
            )
            for i in range(9):
                trial = study.ask()
                x = trial.suggest_float("actor_lr", 1e-5, 1e-2, log=True)
                trial.suggest_int("log2_num_envs", 3, 9)
                trial.suggest_categorical("adv_norm", ["batch", "minibatch", "none"])
                trial.report(x, 10)
                if i == 2:
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                elif i == 3:
                    study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                elif i == 4:
                    study.tell(trial, math.inf)
                elif i != 8:  # the last stays RUNNING
                    study.tell(trial, x * 100)
        got = trials_frame(st)
        studies = load_studies(st)
        want = pd.DataFrame(
            [
                {
                    "study_name": n,
                    "task": n.split("/")[0],
                    "method": n.split("/")[1],
                    "number": t.number,
                    "value": t.value,
                    "state": t.state.name,
                    "params": dict(t.params),
                    "freeze_at": None,
                }
                for n, s in studies.items()
                for t in s.get_trials()
            ],
            columns=TRIAL_COLUMNS,
        )
    assert len(got) == 18 and set(got["state"]) == {"COMPLETE", "FAIL", "PRUNED", "RUNNING"}
    assert got.drop(columns="params").equals(want.drop(columns="params"))
    assert got["params"].tolist() == want["params"].tolist()
    assert got["value"].tolist().count(math.inf) == 2
