"""``sweeper report`` on a real storage: the reproducibility card carries what the sweep commands
recorded (the sampler's arguments, the search space, the frozen base, the finals' configuration,
the workers' host, Optuna's version), all read back from the storage. Trains with the instant fake
trainer."""

import optuna
import pandas as pd

from tests.sweeper.conftest import with_sets


def test_the_card_is_read_from_the_storage(cli, tmp_path, monkeypatch):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setenv("SWEEPER_HOSTNAME", "card-host-7")
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    steps = [with_sets("baseline", "--task", "cartpole", "--trials", "3", "--preset", "smoke", "--seed", "5",
                       "--storage", url, "--quiet"),
             ["grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"],
             ["final", "--task", "cartpole", "--method", "outer-lr", "--seeds", "2", "--trials", "3", "--storage", url,
              "--quiet"]]
    for args in steps:
        code, out = cli(*args)
        assert code == 0, out
    out_dir = tmp_path / "report"
    code, out = cli("report", "--storage", url, "--out", str(out_dir), "--reps", "20")
    assert code == 0, out

    card = pd.read_csv(out_dir / "reproducibility.csv").set_index(["item", "scope"])["value"]
    tasks = pd.read_csv(out_dir / "reproducibility_tasks.csv").set_index(["item", "scope"])["value"]
    assert card[("HPO method", "baseline")].startswith(
        "TPESampler(n_startup_trials=10, n_ei_candidates=24, multivariate=False, constant_liar=True), seed 5")
    space = tasks[("search space", "cartpole / baseline")]
    assert space.startswith("7 dimensions (the paper's space less 4 dimensions fixed by --set)")
    assert "Fixed: hidden_size=8, num_envs=4" in space
    assert tasks[("search space", "cartpole / outer-lr")] == "40 points: σ (outer_lr) 0.1..4, 40 values"
    assert card[("budget per agent", "all")].startswith("preset smoke: 4096 steps")
    assert card[("hosts", "all")] == "card-host-7: 3 trials, 40 grid points, 2 final seeds"
    assert card[("test seeds", "all")] == "2 seeds in 1,000,000..1,000,001; disjoint from every tuning seed"
    assert card[("software", "recorded")] == f"optuna {optuna.__version__}"
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    base = study.user_attrs["frozen_base"]["2"]
    assert tasks[("frozen base", "cartpole")].startswith(f"trial #{base}, best of the first 2 completed")
    grid = optuna.load_study(study_name="cartpole/outer-lr", storage=url)
    chosen = grid.user_attrs["final_config"]
    assert tasks[("final configuration", "cartpole / outer-lr")] == (
        f"{chosen['source']}; σ={chosen['hyperparameters']['outer_lr']:g}")
    wall = pd.read_csv(out_dir / "wall_time.csv")
    assert wall.set_index("phase")["agents"].to_dict() == {"final": 2, "sweep": 3 * 4 + 40 * 4}
