"""Every long sweep is priced, whatever its preset: a default-count pipeline at each preset is
refused off a terminal with ``sweeper plan``'s price, or goes on where plan prices it within the
limit; the Python API refuses the same without ``yes=True``. The fake trainer and a seeded
calibration keep it instant (nothing is measured)."""

from __future__ import annotations

import json

import pytest

from studies.formatting import duration
from studies.presets import PRESETS
from tests.sweeper.commands.test_conventions import _run, _seed_calibration, _trials


def _plan_seconds(*args: str) -> float:
    code, out, err = _run("plan", *args, "--json")
    assert code == 0, err
    return json.loads(out)["wall_seconds"]


@pytest.mark.integration
@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_default_count_pipeline_is_priced_at_every_preset(fake, monkeypatch, tmp_path, preset):
    from sweeper.cost import budget

    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    url = f"sqlite:///{tmp_path / 's.db'}"
    planned = _plan_seconds("--task", "cartpole", "--preset", preset)
    code, out, err = _run(
        "pipeline", "--task", "cartpole", "--preset", preset, "--storage", url, "--quiet"
    )
    if planned <= budget.LIMIT_SECONDS:
        assert code == 0, err
        assert _trials(url) == PRESETS[preset].pipeline_trials
        return
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith(
        f"`pipeline --task cartpole` trains at --preset {preset}: about {duration(planned)} on "
        "this machine, as `sweeper plan` prices it; pass --yes to start it anyway, or try it "
        "small: --trials 3 --freeze-at 3 --seeds 4 (`sweeper plan` prices them)"
    ), err
    # refused before anything trained, and the new storage's file is not left behind
    assert sorted(p.name for p in tmp_path.glob("s.db*")) == []
    assert _trials(url) == 0


@pytest.mark.integration
def test_the_default_counts_of_smoke_and_paper_are_refused(fake, monkeypatch, tmp_path):
    """The presets' names say nothing of a pipeline's size: smoke's and paper's defaults are the
    paper's 600 trials and 64 seeds, hours even at smoke."""
    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    url = f"sqlite:///{tmp_path / 's.db'}"
    for preset in ("smoke", "paper"):
        assert _run("pipeline", "--task", "cartpole", "--preset", preset, "--storage", url)[0] == 2


@pytest.mark.integration
def test_the_api_refuses_without_yes_and_names_the_price(fake, monkeypatch, tmp_path, capsys):
    import sweeper.api as sw

    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    url = f"sqlite:///{tmp_path / 's.db'}"
    planned = _plan_seconds("--task", "cartpole", "--preset", "smoke")
    capsys.readouterr()
    with pytest.raises(sw.ArgumentError) as refused:
        sw.pipeline("cartpole", preset="smoke", storage=url)
    assert str(refused.value) == (
        f"`pipeline --task cartpole` trains at --preset smoke: about {duration(planned)} on this "
        "machine, as `sweeper plan` prices it; pass yes=True to start it anyway, or try it small: "
        "trials=3, freeze_at=3, seeds=4"
    )
    assert capsys.readouterr() == ("", "")  # refused without a word printed
    assert not (tmp_path / "s.db").exists()  # nor a file made
    assert _trials(url) == 0
    with pytest.raises(sw.ArgumentError, match="about 5 h 35 min on this machine"):
        sw.baseline("cartpole", preset="paper", trials=1, storage=url)
    result = sw.baseline("cartpole", preset="paper", trials=1, storage=url, yes=True)
    assert result["complete"] == 1
    with pytest.raises(sw.ArgumentError, match="yes 'no' is not allowed; allowed: True or False"):
        sw.baseline("cartpole", preset="paper", trials=1, storage=url, yes="no")


@pytest.mark.integration
def test_a_small_explicit_preset_run_measures_nothing(fake, monkeypatch, tmp_path):
    """Priced on the slow machine alone (``budget.SLOW``): no calibration read or measured."""
    from sweeper.commands import budget

    monkeypatch.setattr(
        budget, "calibration_for", lambda *a, **k: pytest.fail("a calibration was needed")
    )
    for db, args in (
        ("smoke", ("baseline", "--preset", "smoke", "--trials", "3")),
        ("smoke", ("grid", "biased-init", "--preset", "smoke", "--freeze-at", "2")),
        ("smoke", ("final", "--method", "baseline", "--preset", "smoke", "--trials", "2")),
        ("quick", ("baseline", "--preset", "quick", "--trials", "2")),
        ("demo", ("pipeline", "--preset", "demo")),
    ):
        url = f"sqlite:///{tmp_path / db}.db"
        code, _, err = _run(*args, "--task", "cartpole", "--storage", url, "--quiet")
        assert code == 0, (args, err)


def test_on_a_terminal_an_explicit_preset_asks_too(fake, monkeypatch, tmp_path):
    from sweeper.commands import budget

    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    monkeypatch.setattr(budget, "interactive", lambda: True)
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, _, err = _run(
        "pipeline", "--task", "cartpole", "--preset", "smoke", "--storage", url, input="n\n"
    )
    assert code == 1 and "trains at --preset smoke: about " in err and "Start it? [y/N]" in err
    assert "not started; try it small: --trials 3 --freeze-at 3 --seeds 4" in err
    assert _trials(url) == 0
