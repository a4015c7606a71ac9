"""``sweeper.execution.levels``: the low compile level where it wins for a job's budget, chosen from this
host's calibration of the task, and an override that is checked."""

from __future__ import annotations

import json

import pytest

from sweeper.execution import calibrations as C
from sweeper.execution import levels


def test_the_low_level_wins_only_for_short_programs():
    # breakout as measured here: 17.1 s / 10.4 s to compile, the low level trains at 0.64x
    args = dict(compile_default=17.1, rate_default=20_000.0, compile_low=10.4, rate_low=12_800.0)
    assert levels.faster_level(4 * 4096, **args) == "low"  # a smoke trial: 0.8 s of training
    assert (
        levels.faster_level(20_000 * 11.0, **args) == "low"
    )  # 11 s of training: 10.4 + 17.2 < 17.1 + 11
    assert levels.faster_level(20_000 * 13.0, **args) == "default"
    assert levels.faster_level(2 * 10_000_000, **args) == "default"  # the paper's budget
    assert levels.faster_level(100, 17.1, 20_000.0, 10.4, 0.0) == "default"  # not measured


def test_the_setting_is_checked():
    assert levels.setting({}) == "default" and levels.setting({levels.ENV_VAR: "auto"}) == "auto"
    assert levels.setting({levels.ENV_VAR: " LOW "}) == "low"
    with pytest.raises(ValueError, match="allowed: auto, default, low"):
        levels.setting({levels.ENV_VAR: "fast"})


def _row(**kw):
    row = {
        "device": "cpu x1",
        "compile_seconds": 17.1,
        "train_rate": 20_000.0,
        "episode_cost": 0.01,
        "agents": 4,
        "timesteps": 4096,
        "agent_bytes": 1,
        "budget_bytes": 1,
        "budget": "test",
        "low_compile_seconds": 10.4,
        "low_train_rate": 12_800.0,
    }
    row.update(kw)
    return row


def test_auto_uses_the_calibration_of_the_task_and_default_without_one(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv(levels.ENV_VAR, "auto")
    assert levels.level_for("breakout", 4 * 4096) == "default"  # nothing calibrated
    path = C.cache_file()
    path.parent.mkdir(parents=True)
    # the task's defaults win over a calibration with settings; another task's is not used
    path.write_text(
        json.dumps(
            {
                C.key_of("breakout", {}): _row(),
                C.key_of("breakout", {"num_envs": 8}): _row(low_train_rate=1.0),
                C.key_of("hopper", {}): _row(low_train_rate=1.0),
                "not json": {},
            }
        )
    )
    assert levels.level_for("breakout", 4 * 4096) == "low"
    assert levels.level_for("breakout", 2 * 10_000_000) == "default"
    assert levels.level_for("hopper", 4 * 4096) == "default"
    monkeypatch.setenv(levels.ENV_VAR, "default")
    assert levels.level_for("breakout", 4 * 4096) == "default"


@pytest.mark.integration
def test_a_bad_setting_is_a_one_line_usage_error(monkeypatch):
    import subprocess
    import sys

    env = dict(__import__("os").environ, SWEEPER_COMPILE_LEVEL="fast")
    out = subprocess.run(
        [sys.executable, "-m", "sweeper.commands.app", "tasks"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "error: SWEEPER_COMPILE_LEVEL='fast' is not allowed; allowed: auto, default, low"
    ]
