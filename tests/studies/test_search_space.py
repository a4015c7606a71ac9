import pytest

from studies.methods import GRIDS
from studies.search_space import BASELINE_SPACE, decimals


def test_grids_sizes_and_exact_values():
    assert len(GRIDS["outer-lr"].points()) == 40
    assert len(GRIDS["outer-nesterov"].points()) == 90
    assert len(GRIDS["biased-init"].points()) == 100
    lr = [p["outer_lr"] for p in GRIDS["outer-lr"].points()]
    assert lr[0] == 0.1 and lr[2] == 0.3 and lr[-1] == 4.0
    assert all(repr(v) == f"{v:.1f}" for v in lr)
    bi = GRIDS["biased-init"].points()
    assert {p["bias_momentum"] for p in bi} == set(decimals(0, 9))
    assert min(p["bias_lr"] for p in bi) == 0.1


def test_space_matches_paper_table():
    by = {d.name: d for d in BASELINE_SPACE}
    assert (by["num_envs"].low, by["num_envs"].high) == (6, 10)
    assert (by["rollout_length"].low, by["rollout_length"].high) == (2, 8)
    assert (by["num_minibatches"].low, by["num_minibatches"].high) == (0, 6)
    assert by["reward_scale"].scale == "log" and by["reward_scale"].high == 100.0
    assert len(BASELINE_SPACE) == 11


def test_one_two_five_is_the_decimal_ladder():
    from studies.search_space import one_two_five

    assert one_two_five(5, -5, 10) == (
        5e-05,
        0.0001,
        0.0002,
        0.0005,
        0.001,
        0.002,
        0.005,
        0.01,
        0.02,
        0.05,
    )
    assert one_two_five(1, 0, 4) == (1.0, 2.0, 5.0, 10.0)
    ladder = one_two_five(1, -3, 7)
    assert [round(b / a, 6) for a, b in zip(ladder, ladder[1:])] == [2.0, 2.5, 2.0, 2.0, 2.5, 2.0]
    with pytest.raises(ValueError, match="allowed: 1, 2, 5"):
        one_two_five(3, 0, 2)
