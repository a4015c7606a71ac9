"""``--stop-after DURATION``: a sweep stops claiming new units once that much wall time has passed,
stores what is in flight, says so in one line and exits 0; running it again resumes. The same
from ``sweeper.api`` (the line among the warnings) and in ``sweeper plan`` (what fits)."""

from __future__ import annotations

import json

import pytest

import sweeper.api as sw
from sweeper.stages.requests import PipelineRequest, stop_after_seconds
from tests.sweeper.conftest import with_sets


def _pipeline(url: str, *more: str) -> list[str]:
    return with_sets(
        "pipeline",
        "--task",
        "cartpole",
        "--preset",
        "smoke",
        "--trials",
        "3",
        "--freeze-at",
        "2",
        "--seeds",
        "2",
        "--storage",
        url,
        "--quiet",
        *more,
    )


@pytest.mark.parametrize(
    "text,seconds",
    [("90m", 5400.0), ("3h", 10800.0), ("1h30m", 5400.0), ("45s", 45.0), ("5400", 5400.0)],
)
def test_a_duration_reads_in_seconds(text, seconds):
    assert stop_after_seconds(text) == seconds
    assert stop_after_seconds(None) is None


@pytest.mark.parametrize("bad", ["", "0", "-5m", "90x", "1h30", "m", "400d", "inf"])
def test_a_bad_duration_is_refused_before_anything_is_written(cli, tmp_path, bad):
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    code, out = cli(*_pipeline(url, "--stop-after", bad))
    assert code == 2
    assert "--stop-after" in out and "allowed: a positive duration" in out
    assert len(out.strip().splitlines()) == 1
    assert not (tmp_path / "sweeps.db").exists()


def test_a_pipeline_stops_at_its_limit_and_resumes(cli, fake, tmp_path):
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    code, out = cli(*_pipeline(url, "--stop-after", "0.001", "--json"))
    assert code == 0, out
    lines = out.splitlines()
    said = [line for line in lines if line.startswith("stopped at")]  # on stderr, before the JSON
    assert said == [
        "stopped at its time limit (--stop-after 0.001): nothing new claimed after it, the work in "
        "flight stored; run the same command again to resume"
    ]
    doc = json.loads("\n".join(lines[lines.index("{") :]))
    assert doc["stopped"] == "at its time limit (--stop-after 0.001)"
    assert list(doc["stages"]) == ["baseline", "finals"]  # no grid after a stage cut short
    assert doc["stages"]["baseline"]["complete"] < 3
    code, out = cli(*_pipeline(url, "--stop-after", "0.001"))
    assert code == 0 and "cartpole: pipeline stopped at its time limit (--stop-after 0.001)" in out
    code, out = cli(*_pipeline(url))  # the same command, no limit: it finishes the rest
    assert code == 0, out
    assert "cartpole: pipeline complete" in out and "stopped at" not in out


def test_units_in_flight_finish_and_are_stored(cli, fake, tmp_path, monkeypatch):
    monkeypatch.setenv("FAKE_TRAIN_SECONDS", "3")
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    args = ["baseline", "--task", "cartpole", "--preset", "smoke", "--trials", "3"]
    code, out = cli(*with_sets(*args, "--storage", url, "--quiet", "--stop-after", "2s"))
    assert code == 0, out
    assert "cartpole/baseline: 1/3 complete trials, 1 new" in out  # claimed in time, stored


def test_the_api_stops_too_and_says_so_in_its_warnings(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    sets = {"num_envs": 4, "rollout_length": 8, "num_epochs": 1, "num_minibatches": 2}
    result = sw.pipeline(
        "cartpole",
        preset="smoke",
        trials=3,
        freeze_at=2,
        seeds=2,
        storage=url,
        overrides=sets,
        stop_after=0.001,
    )
    assert result["stopped"] == "at its time limit (--stop-after 0.001)"
    assert any("run the same command again to resume" in w for w in result.warnings)
    with pytest.raises(sw.ArgumentError, match="--stop-after '1 week' is not allowed"):
        sw.baseline("cartpole", preset="smoke", storage=url, stop_after="1 week")
    with pytest.raises(sw.ArgumentError, match="stop_afterr= is not allowed"):
        sw.grid("outer-lr", "cartpole", storage=url, stop_afterr="1h")


def test_plan_says_how_much_of_the_work_fits():
    request = PipelineRequest(task="cartpole", stop_after="3h")
    (note,) = request.plan_notes(
        [("baseline", 3600.0), ("outer-lr grid", 7200.0), ("finals", 7200.0)]
    )
    assert note.key == "stop_after"
    assert note.value == {
        "seconds": 10800.0,
        "fit": ["baseline", "outer-lr grid"],
        "share": 0.6,
        "runs": 2,
    }
    assert note.text.startswith(
        "with --stop-after 3h: 2 of 3 rows fit whole (baseline, outer-lr grid)"
    )
    assert PipelineRequest(task="cartpole").plan_notes([("baseline", 1.0)]) == ()


def test_plan_takes_the_option_and_refuses_a_bad_one(cli):
    code, out = cli("plan", "--task", "cartpole", "--preset", "smoke", "--stop-after", "soon")
    assert code == 2 and "--stop-after 'soon' is not allowed" in out


def test_plan_stop_after_from_the_cached_calibration(cli, monkeypatch, tmp_path):
    from sweeper.cost import calibration as C
    from tests.sweeper.cost.test_plan import FIXED, _seed_cache

    _seed_cache(monkeypatch, tmp_path, "breakout", FIXED)
    monkeypatch.setattr(C, "_measure", lambda task, sets: pytest.fail("not the cached calibration"))
    sets = [a for k, v in FIXED.items() for a in ("--set", f"{k}={v}")]
    args = ["plan", "--task", "breakout", "--preset", "quick", *sets]
    code, out = cli(*args, "--json", "--stop-after", "1s")
    assert code == 0, out
    limit = json.loads(out)["stop_after"]
    assert limit["seconds"] == 1.0 and limit["fit"] == [] and limit["runs"] >= 2
    code, out = cli(*args, "--stop-after", "400d")
    assert code == 2
    code, out = cli(*args, "--stop-after", "300d")
    assert code == 0, out
    assert "with --stop-after 300d: 5 of 5 rows fit whole" in out and "1 run(s) of it" in out
    code, out = cli(*args, "--json")
    assert code == 0 and "stop_after" not in json.loads(out)
