"""The reproducibility card: every value from the tables and the recorded attributes, "not
recorded" where they hold nothing, hand-checked counts, seeds and wall times."""

import pandas as pd

from analysis.card import NOT_RECORDED, Provenance, reproducibility_card, wall_table
from studies.methods import GRIDS
from studies.search_space import space_signature
from tests.analysis.synthetic import Spec, as_stored, final_run, make_dataset, provenance


def _value(frame: pd.DataFrame, item: str, scope: str) -> str:
    rows = frame[(frame["item"] == item) & (frame["scope"] == scope)]
    assert len(rows) == 1, (item, scope, frame[["item", "scope"]].values.tolist())
    return rows["value"].iloc[0]


def _runs(rows: list[dict]) -> pd.DataFrame:
    return pd.DataFrame(rows)


def test_the_card_reports_what_the_storage_recorded():
    spec = Spec(suites={"minatar": ("breakout",)}, baseline_trials=4, final_seeds=3)
    runs, _, trials = make_dataset(spec)
    runs = as_stored(runs)
    card = reproducibility_card(runs, trials, provenance(runs, trials, spec, host="gpu-07"))
    o = card.overview
    assert _value(o, "tasks", "all") == "1 task: breakout (minatar)"
    sampler = _value(o, "HPO method", "baseline")
    assert sampler.startswith(
        "TPESampler(n_startup_trials=10, n_ei_candidates=24, multivariate=False, "
        "constant_liar=True), seed 0"
    )
    assert "11 dimensions (the paper's space" in _value(o, "search space", "baseline")
    assert _value(o, "search space", "outer-lr") == "5 points: σ (outer_lr) 0.5..2.5, 5 values"
    assert _value(o, "budget per agent", "all") == (
        "preset paper: 10,000,000 steps, 20 evaluations × 128 episodes, "
        "final evaluation 1280 episodes"
    )
    sweep_seeds = sorted(set(runs.loc[runs["phase"] == "sweep", "seed"]))
    assert (
        _value(o, "tuning seeds", "all")
        == f"{len(sweep_seeds)} seeds in {sweep_seeds[0]}..{sweep_seeds[-1]:,}"
    )
    assert (
        _value(o, "test seeds", "all")
        == "3 seeds in 50,000..50,002; disjoint from every tuning seed"
    )
    # 4 trials, 5 + 25 + 16 grid points, 3 final seeds x 4 methods
    assert _value(o, "hosts", "all") == "gpu-07: 4 trials, 46 grid points, 12 final seeds"
    assert _value(o, "device", "all").startswith(NOT_RECORDED)
    assert _value(o, "software", "recorded") == "optuna 4.9.0"
    assert "jax 0.10.2" in _value(o, "software", "report time")
    p = card.per_task
    best = int(trials.loc[trials["value"].idxmax(), "number"])
    assert _value(p, "frozen base", "breakout").startswith(
        f"trial #{best}, best of the first 4 completed"
    )
    assert (
        _value(p, "final configuration", "breakout / outer-nesterov")
        == "best of 25/25 grid points; σ=0.6, μ=0.5"
    )
    assert _value(p, "trials and agents", "breakout").startswith(
        "baseline: 4 completed trials of target 4 (1 failed), 16 agents"
    )
    assert _value(p, "tuning seeds", "breakout").endswith(
        "4 per trial (drawn from study seed 0 and the trial)"
    )
    assert list(p["scope"].str.partition(" / ")[0].unique()) == ["breakout"]  # grouped by task


def test_what_the_storage_does_not_record_is_said_so_and_never_invented():
    runs = _runs(
        [final_run("hopper", "brax", "baseline", 1_000_000 + i, 10.0) for i in range(2)]
        + [final_run("hopper", "brax", "baseline", 7, 5.0, phase="sweep")]
    )
    card = reproducibility_card(runs, None, Provenance())
    o, p = card.overview, card.per_task
    for item, scope in [
        ("HPO method", "baseline"),
        ("search space", "baseline"),
        ("hosts", "all"),
        ("software", "recorded"),
    ]:
        assert _value(o, item, scope) == NOT_RECORDED
    assert _value(p, "frozen base", "hopper") == NOT_RECORDED
    assert _value(p, "hosts", "hopper") == NOT_RECORDED
    assert _value(p, "final configuration", "hopper / baseline").startswith(NOT_RECORDED)
    assert _value(p, "budget per agent", "hopper") == (
        "preset not recorded: 1000 steps used, evaluations not recorded"
    )
    assert (
        _value(o, "test seeds", "all")
        == "2 seeds in 1,000,000..1,000,001; disjoint from every tuning seed"
    )
    assert "not installed" in _value(
        o, "software", "report time"
    )  # no versions given: none claimed


def test_shared_tuning_and_test_seeds_are_flagged():
    runs = _runs(
        [final_run("ant", "brax", "baseline", s, 1.0) for s in (3, 4)]
        + [final_run("ant", "brax", "baseline", s, 1.0, phase="sweep") for s in (4, 5)]
    )
    card = reproducibility_card(runs, None)
    assert (
        _value(card.overview, "test seeds", "all") == "2 seeds in 3..4; 1 shared with tuning seeds"
    )
    assert _value(card.per_task, "test seeds", "ant").endswith("1 shared with the tuning seeds")


def test_recorded_search_space_with_fixed_settings_and_a_strided_grid():
    runs = _runs([final_run("breakout", "minatar", "baseline", 1, 1.0, phase="sweep")])
    fixed = {"num_envs", "rollout_length"}
    studies = {
        "breakout/baseline": {
            "search_space": [d for d in space_signature() if d["name"] not in fixed],
            "sets": [["num_envs", 64], ["rollout_length", 16]],
        },
        "breakout/outer-lr": {
            "grid": [list(a) for a in GRIDS["outer-lr"].axes],
            "grid_stride": 5,
            "seed": 3,
        },
        "breakout/biased-init": {
            "grid": [[n, list(v)] for n, v in GRIDS["biased-init"].axes],
            "grid_stride": 5,
            "with_zero": True,
        },
    }
    card = reproducibility_card(runs, None, Provenance(studies=studies))
    p = card.per_task
    base = _value(p, "search space", "breakout / baseline")
    assert base.startswith(
        "9 dimensions (the paper's space less 2 dimensions fixed by --set): num_epochs 1..16"
    )
    assert base.endswith("Fixed: num_envs=64, rollout_length=16")
    # sigma 0.1..4.0 at every 5th value: 0.1, 0.6, ..., 3.6
    assert _value(p, "search space", "breakout / outer-lr") == (
        "8 points: σ (outer_lr) 0.1..3.6, 8 values (every 5th value of the paper's grid)"
    )
    # --with-zero puts 0.0 first on alpha: 0.0, 0.5, 1.0; mu 0.0, 0.5
    assert _value(p, "search space", "breakout / biased-init") == (
        "6 points: α (bias_lr) 0..1, 3 values × μ (bias_momentum) 0..0.5, 2 values (every 5th value of the paper's "
        "grid); 0.0 added (--with-zero)"
    )
    assert _value(p, "HPO method", "breakout / grids").endswith(
        "agent seeds from seed 3, not recorded"
    )


def test_wall_time_counts_each_batch_once():
    t0, t1 = pd.Timestamp("2024-01-01", tz="UTC"), pd.Timestamp("2024-01-02", tz="UTC")
    rows = []
    for seed, created, wall in [(0, t0, 100.0), (1, t0, 100.0), (2, t0, 100.0), (3, t1, 40.0)]:
        r = final_run("ant", "brax", "baseline", seed, 1.0)
        rows.append(
            {**r, "created_at": created, "wall_seconds": wall, "study_name": "ant/baseline"}
        )
    rows.append(
        {**final_run("ant", "brax", "baseline", 9, None, status="failed"), "wall_seconds": 999.0}
    )
    wall = wall_table(_runs(rows))
    assert wall.to_dict("records") == [
        {
            "task": "ant",
            "phase": "final",
            "agents": 4,
            "agent_seconds": 340.0,
            "batches": 2,
            "batch_seconds": 140.0,
        }
    ]
    card = reproducibility_card(_runs(rows), None)
    assert (
        _value(card.overview, "wall time", "all")
        == "2 min 20 s in 2 batches (5 min 40 s summed over 4 agents)"
    )


def test_malformed_records_from_a_shared_file_are_shown_not_fatal():
    runs = _runs([final_run("ant", "brax", "baseline", 1, 1.0, phase="sweep")])
    studies = {
        "ant/baseline": {
            "search_space": ["oops", {"name": "gamma"}],
            "sampler": "TPE",
            "frozen_base": [1],
        },
        "ant/outer-lr": {"grid": "not a grid", "final_config": "x"},
        "ant/biased-init": {"grid": [["bias_lr", [0.1, 0.5]]], "grid_stride": "two"},
    }
    card = reproducibility_card(runs, None, Provenance(studies=studies))
    p = card.per_task
    assert _value(p, "search space", "ant / outer-lr") == "unreadable record: not a grid"
    assert _value(p, "search space", "ant / biased-init").startswith("unreadable record")
    assert "oops" in _value(p, "search space", "ant / baseline")
    assert _value(p, "HPO method", "ant / baseline") == NOT_RECORDED
    assert _value(p, "frozen base", "ant") == NOT_RECORDED
