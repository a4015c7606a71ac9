"""``analysis.finals_kind``: a report shows one kind of finals, tuned or paper-row, never both."""

import pandas as pd
import pytest

from analysis import finals_kind as K
from tests.analysis.synthetic import final_run


def _runs(paper: bool = True, tuned: bool = True) -> pd.DataFrame:
    rows = [final_run("hopper", "brax", "baseline", 1, 10.0, phase="sweep", run_id=1)]
    for i, method in enumerate(("baseline", "outer-lr")):
        for seed in (1_000_000, 1_000_001):  # both kinds use the same final seeds
            if tuned:
                rows.append(
                    {
                        **final_run("hopper", "brax", method, seed, 20.0 + i),
                        "study_name": f"hopper/{method}",
                        "id": len(rows) + 1,
                    }
                )
            if paper:
                rows.append(
                    {
                        **final_run("hopper", "brax", method, seed, 30.0 + i),
                        "study_name": f"hopper/{method}@paper",
                        "id": len(rows) + 1,
                    }
                )
    return pd.DataFrame(rows)


def test_auto_shows_the_tuned_finals_and_notes_the_paper_rows_left_out():
    kind, notes = K.choose(_runs())
    assert kind == "tuned" and len(notes) == 1
    assert "paper-row finals (4 agents of hopper)" in notes[0] and "--finals paper" in notes[0]
    shown = K.only(_runs(), kind)
    finals = shown[shown["phase"] == "final"]
    assert len(finals) == 4 and set(finals["study_name"]) == {"hopper/baseline", "hopper/outer-lr"}
    assert (shown["phase"] == "sweep").sum() == 1  # the other phases stay


def test_paper_rows_alone_are_shown_by_auto_and_either_kind_by_name():
    assert K.choose(_runs(tuned=False)) == ("paper", [])
    kind, notes = K.choose(_runs(), "paper")
    assert kind == "paper" and "tuned finals (4 agents of hopper)" in notes[0]
    finals = K.only(_runs(), "paper").query("phase == 'final'")
    assert set(finals["final_return"]) == {30.0, 31.0}
    assert K.choose(_runs(paper=False), "paper") == (
        "paper",
        [
            "this storage also holds tuned finals (4 agents of "
            "hopper); they are left out of this report, which never "
            "mixes the two kinds: `sweeper report --finals tuned` "
            "shows them"
        ],
    )
    assert "paper-row finals" in K.describe("paper") and "tuned finals" in K.describe("tuned")


def test_an_unknown_kind_is_refused_naming_the_allowed():
    with pytest.raises(
        ValueError, match=r"--finals 'both' is not allowed; allowed: auto \| tuned \| paper"
    ):
        K.choose(_runs(), "both")
