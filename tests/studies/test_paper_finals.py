"""``studies.paper_finals``: the paper-row finals' study names and the tasks and methods the paper
has rows for."""

import pytest

from studies import paper_finals as PF
from studies import reference
from studies.tasks import TASKS


def test_study_names_round_trip_and_never_look_like_a_tuned_study():
    for task in reference.PAPER_TASKS:
        for method in reference.METHODS:
            name = PF.study_name(task, method)
            assert name == f"{task}/{method}@paper"
            assert PF.parse(name) == (task, method) and PF.kind_of(name) == "paper"
            assert (
                PF.kind_of(f"{task}/{method}") == "tuned" and PF.parse(f"{task}/{method}") is None
            )
    for name in (
        "cartpole/baseline@paper",
        "hopper/outer-adam@paper",
        "hopper@paper",
        "hopper/outer-lr@paperx",
        None,
        3,
    ):
        assert not PF.is_paper_study(name) and PF.kind_of(name) == "tuned"


def test_a_suite_or_paper_names_its_paper_tasks():
    assert PF.tasks_of("paper") == reference.PAPER_TASKS and len(PF.tasks_of("paper")) == 14
    assert PF.tasks_of("brax") == (
        "ant",
        "halfcheetah",
        "hopper",
        "humanoid",
        "humanoidstandup",
        "walker2d",
    )
    assert PF.tasks_of("jumanji") == ("game_2048", "snake", "rubiks_cube", "maze")
    assert PF.tasks_of("minatar") == ("asterix", "breakout", "freeway", "space_invaders")
    assert all(TASKS[t].suite == s for s in PF.SUITES for t in PF.tasks_of(s))
    assert PF.tasks_of("maze") == ("maze",)
    assert PF.methods_of("all") == ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    assert PF.methods_of("outer-lr") == ("outer-lr",)
    assert PF.is_target("brax") and PF.is_target("paper") and not PF.is_target("hopper")


@pytest.mark.parametrize(
    "task, words", [("cartpole", "sanity task"), ("pong", "'pong'"), ("sanity", "'sanity'")]
)
def test_tasks_without_a_row_are_refused_in_one_line_naming_the_allowed(task, words):
    with pytest.raises(ValueError) as e:
        PF.tasks_of(task)
    text = str(e.value)
    assert (
        "\n" not in text
        and words in text
        and "brax, jumanji, minatar" in text
        and "game_2048" in text
    )


@pytest.mark.parametrize("method", ["outer-adam", "outer-rmsprop", "coopt-outer-lr", "nope"])
def test_methods_without_a_row_are_refused_in_one_line_naming_the_allowed(method):
    with pytest.raises(ValueError) as e:
        PF.methods_of(method)
    assert (
        "\n" not in str(e.value)
        and method in str(e.value)
        and "baseline | outer-lr" in str(e.value)
    )
