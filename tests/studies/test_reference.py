"""The paper's published values (studies.reference), spot-checked against values read by hand
from the paper's appendix tables (hard-coded here: the .tex is not available in CI)."""

from __future__ import annotations

from pathlib import Path

import pytest

from studies import hparams, reference, tasks
from studies.reference import (
    DEGENERATE,
    METHODS,
    NORMALISATION_BOUNDS,
    PAPER_BASE,
    PAPER_OUTER,
    PAPER_TASKS,
    degenerate_note,
    paper_hparams,
)

PAPER_14 = {
    "ant",
    "halfcheetah",
    "hopper",
    "humanoid",
    "humanoidstandup",
    "walker2d",
    "game_2048",
    "snake",
    "rubiks_cube",
    "maze",
    "asterix",
    "breakout",
    "freeway",
    "space_invaders",
}
INT_NAMES = ("num_envs", "rollout_length", "num_epochs", "num_minibatches")

REPO = Path(__file__).resolve().parents[2]


def test_task_sets():
    assert set(PAPER_TASKS) == PAPER_14 and len(PAPER_TASKS) == 14
    assert set(PAPER_BASE) == set(PAPER_OUTER) == set(NORMALISATION_BOUNDS) == PAPER_14
    assert PAPER_14 <= set(tasks.TASKS)
    assert "cartpole" not in PAPER_BASE
    assert METHODS == ("baseline", "outer-lr", "outer-nesterov", "biased-init")


# --- spot values read directly from the paper's tables ---------------------------------------


def test_hopper_base_row():
    row = PAPER_BASE["hopper"]
    assert row["num_envs"] == 64
    assert row["rollout_length"] == 64
    assert row["num_epochs"] == 2
    assert row["num_minibatches"] == 64
    assert row["actor_lr"] == pytest.approx(6.3e-4)
    assert row["critic_lr"] == pytest.approx(3.6e-4)
    assert row["gamma"] == 1.0
    assert row["gae_lambda"] == pytest.approx(0.96)
    assert row["clip_eps"] == pytest.approx(0.17)
    assert row["max_grad_norm"] == pytest.approx(3.54)
    assert row["reward_scale"] == pytest.approx(3.95)


def test_other_base_spot_values():
    assert PAPER_BASE["snake"]["num_envs"] == 1024
    assert PAPER_BASE["snake"]["reward_scale"] == pytest.approx(20.48)
    assert PAPER_BASE["ant"]["actor_lr"] == pytest.approx(3.0e-4)
    assert PAPER_BASE["ant"]["rollout_length"] == 8
    assert PAPER_BASE["breakout"]["gamma"] == pytest.approx(0.90)
    assert PAPER_BASE["breakout"]["num_epochs"] == 14
    assert PAPER_BASE["space_invaders"]["actor_lr"] == pytest.approx(3.0e-5)
    assert PAPER_BASE["space_invaders"]["gae_lambda"] == 1.0
    assert PAPER_BASE["game_2048"]["gae_lambda"] == pytest.approx(0.04)
    assert PAPER_BASE["asterix"]["critic_lr"] == pytest.approx(2.1e-5)
    assert PAPER_BASE["rubiks_cube"]["rollout_length"] == 256
    assert PAPER_BASE["walker2d"]["reward_scale"] == pytest.approx(22.54)
    assert PAPER_BASE["freeway"]["num_minibatches"] == 2


def test_outer_spot_values():
    assert PAPER_OUTER["breakout"]["outer-lr"] == {"outer_lr": pytest.approx(1.1)}
    assert PAPER_OUTER["humanoid"]["outer-nesterov"] == {
        "outer_lr": pytest.approx(0.5),
        "outer_momentum": pytest.approx(0.7),
    }
    assert PAPER_OUTER["space_invaders"]["biased-init"] == {
        "bias_lr": pytest.approx(0.1),
        "bias_momentum": pytest.approx(0.9),
    }
    assert PAPER_OUTER["snake"]["outer-lr"]["outer_lr"] == pytest.approx(2.3)
    assert PAPER_OUTER["snake"]["outer-nesterov"]["outer_lr"] == pytest.approx(1.0)
    assert PAPER_OUTER["walker2d"]["biased-init"]["bias_momentum"] == 0.0


def test_bounds_spot_values():
    assert NORMALISATION_BOUNDS["ant"] == (pytest.approx(-2958.14), pytest.approx(13466.48))
    assert NORMALISATION_BOUNDS["space_invaders"] == (0.0, pytest.approx(191.80))
    assert NORMALISATION_BOUNDS["game_2048"] == (pytest.approx(989.50), pytest.approx(29084.63))
    assert NORMALISATION_BOUNDS["rubiks_cube"] == (0.0, pytest.approx(0.66))


# --- structure -------------------------------------------------------------------------------


@pytest.mark.parametrize("task", sorted(PAPER_14))
def test_base_row_complete_and_valid(task):
    row = PAPER_BASE[task]
    assert tuple(row) == hparams.BASE_NAMES
    for name in INT_NAMES:
        assert type(row[name]) is int, (task, name)
    for name, value in row.items():
        assert hparams.spec(name).validate(value) == value, (task, name)
    lo, hi = NORMALISATION_BOUNDS[task]
    assert isinstance(lo, float) and isinstance(hi, float) and lo < hi


@pytest.mark.parametrize("task", sorted(PAPER_14))
def test_base_row_within_paper_sweep_ranges(task):
    row = PAPER_BASE[task]
    assert row["num_envs"] in (64, 128, 256, 512, 1024)
    assert row["rollout_length"] in (4, 8, 16, 32, 64, 128, 256)
    assert row["num_epochs"] in range(1, 17)
    assert row["num_minibatches"] in (1, 2, 4, 8, 16, 32, 64)
    for name in ("actor_lr", "critic_lr"):
        assert 1e-5 <= row[name] <= 1e-3
    assert 0.9 <= row["gamma"] <= 1.0
    assert 0.0 <= row["gae_lambda"] <= 1.0
    assert 0.1 <= row["clip_eps"] <= 0.5
    assert 0.1 <= row["max_grad_norm"] <= 5.0
    assert 0.1 <= row["reward_scale"] <= 100.0


def _on_grid(value: float, lo: float, hi: float) -> bool:
    tenths = round(value * 10)
    return abs(value * 10 - tenths) < 1e-9 and round(lo * 10) <= tenths <= round(hi * 10)


def _off_grid(task: str) -> set[str]:
    o = PAPER_OUTER[task]
    off = set()
    if not _on_grid(o["outer-lr"]["outer_lr"], 0.1, 4.0):
        off.add("outer-lr")
    if not (
        _on_grid(o["outer-nesterov"]["outer_lr"], 0.1, 1.0)
        and _on_grid(o["outer-nesterov"]["outer_momentum"], 0.1, 0.9)
    ):
        off.add("outer-nesterov")
    if not (
        _on_grid(o["biased-init"]["bias_lr"], 0.1, 1.0)
        and _on_grid(o["biased-init"]["bias_momentum"], 0.0, 0.9)
    ):
        off.add("biased-init")
    return off


def test_outer_methods_have_their_keys():
    for task, methods in PAPER_OUTER.items():
        assert set(methods) == {"outer-lr", "outer-nesterov", "biased-init"}, task
        assert set(methods["outer-lr"]) == {"outer_lr"}
        assert set(methods["outer-nesterov"]) == {"outer_lr", "outer_momentum"}
        assert set(methods["biased-init"]) == {"bias_lr", "bias_momentum"}


def test_only_flagged_optima_are_off_grid():
    off = {(task, m) for task in PAPER_14 for m in _off_grid(task)}
    assert off == set(DEGENERATE) == {("maze", "outer-nesterov"), ("breakout", "biased-init")}
    assert PAPER_OUTER["maze"]["outer-nesterov"] == {"outer_lr": 0.9, "outer_momentum": 0.0}
    assert PAPER_OUTER["breakout"]["biased-init"] == {"bias_lr": 0.0, "bias_momentum": 0.5}


def test_degenerate_notes():
    for key, note in DEGENERATE.items():
        assert note and note.endswith(".") and note.count(". ") == 0, key
        assert degenerate_note(*key) == note
    assert "outer-LR" in degenerate_note("maze", "outer-nesterov")
    assert "plain PPO" in degenerate_note("breakout", "biased-init")
    assert degenerate_note("maze", "outer-lr") is None
    assert degenerate_note("breakout", "baseline") is None
    assert degenerate_note("cartpole", "outer-lr") is None
    with pytest.raises(KeyError, match="allowed: baseline, outer-lr, outer-nesterov, biased-init"):
        degenerate_note("maze", "nesterov")


# --- paper_hparams ---------------------------------------------------------------------------


def test_paper_hparams_baseline():
    hp = paper_hparams("hopper", "baseline")
    assert set(hp) == set(hparams.BASE_NAMES) | set(hparams.OUTER_NAMES)
    assert {k: hp[k] for k in hparams.BASE_NAMES} == PAPER_BASE["hopper"]
    assert {k: hp[k] for k in hparams.OUTER_NAMES} == hparams.BASELINE_OUTER
    assert {k: hp[k] for k in ("outer_lr", "outer_momentum", "bias_lr", "bias_momentum")} == {
        "outer_lr": 1.0,
        "outer_momentum": 0.0,
        "bias_lr": 0.0,
        "bias_momentum": 0.0,
    }
    assert (hp["adam_lr"], hp["rmsprop_lr"], hp["outer_reset_every"]) == (
        0.0,
        0.0,
        0,
    )  # no adaptive step


def test_paper_hparams_methods_merge():
    hp = paper_hparams("breakout", "outer-lr")
    assert hp["outer_lr"] == pytest.approx(1.1)
    assert (hp["outer_momentum"], hp["bias_lr"], hp["bias_momentum"]) == (0.0, 0.0, 0.0)
    assert hp["num_epochs"] == 14

    hp = paper_hparams("humanoid", "outer-nesterov")
    assert (hp["outer_lr"], hp["outer_momentum"]) == (pytest.approx(0.5), pytest.approx(0.7))
    assert (hp["bias_lr"], hp["bias_momentum"]) == (0.0, 0.0)
    assert hp["num_envs"] == 256

    hp = paper_hparams("space_invaders", "biased-init")
    assert (hp["bias_lr"], hp["bias_momentum"]) == (pytest.approx(0.1), pytest.approx(0.9))
    assert (hp["outer_lr"], hp["outer_momentum"]) == (1.0, 0.0)
    assert hp["actor_lr"] == pytest.approx(3.0e-5)


@pytest.mark.parametrize("task", sorted(PAPER_14))
@pytest.mark.parametrize("method", METHODS)
def test_paper_hparams_all_valid(task, method):
    hp = paper_hparams(task, method)
    for name, value in hp.items():
        hparams.spec(name).validate(value)


def test_paper_hparams_returns_fresh_dict():
    hp = paper_hparams("ant", "outer-lr")
    hp["num_envs"] = 1
    hp["outer_lr"] = 99.0
    assert PAPER_BASE["ant"]["num_envs"] == 128
    assert paper_hparams("ant", "outer-lr")["outer_lr"] == pytest.approx(0.5)


def test_paper_hparams_errors():
    with pytest.raises(KeyError, match="cartpole") as err:
        paper_hparams("cartpole", "baseline")
    for task in PAPER_14:
        assert task in str(err.value)
    with pytest.raises(KeyError, match="paper tasks: ant, halfcheetah"):
        paper_hparams("hoper", "baseline")
    with pytest.raises(KeyError, match="allowed: baseline, outer-lr, outer-nesterov, biased-init"):
        paper_hparams("hopper", "nesterov")


def test_gamma_note_is_one_line():
    note = reference.PAPER_GAMMA_NOTE
    assert "\n" not in note and "500" in note and "1.00" in note
    notes = (REPO / "docs" / "decisions" / "studies.md").read_text()  # where the module points
    assert "docs/decisions/studies.md" in reference.__doc__ and "1.00" in notes
