"""``sweeper export --format marl-eval``: the final agents as marl-eval JSON, read back from the file.

The storage is filled directly with ``RunRecord``s (no training): two hopper methods of two final
seeds, a breakout final agent that diverged after its first evaluation, and sweep / failed rows
that must stay out of the file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import db

SEEDS = (1_000_000, 1_000_001)


def _record(task, suite, method, seed, final, evals, phase="final", status="ok"):
    return db.RunRecord(
        study_name=f"{task}/{method}",
        trial_number=None if phase == "final" else 0,
        task=task,
        suite=suite,
        method=method,
        phase=phase,
        seed=seed,
        hyperparameters={"actor_lr": 3e-4},
        total_timesteps=3072,
        final_return=final,
        status=status,
        wall_seconds=1.0,
        evaluations=evals,
    )


@pytest.fixture
def store(tmp_path):
    url = f"sqlite:///{tmp_path / 'store' / 'sweeps.db'}"
    (tmp_path / "store").mkdir()
    records = []
    for offset, method in ((0.0, "baseline"), (100.0, "outer-lr")):
        for i, seed in enumerate(SEEDS):
            records.append(
                _record(
                    "hopper",
                    "brax",
                    method,
                    seed,
                    30.0 + offset + i,
                    ((1024, 10.0 + offset + i), (2048, 20.0 + offset + i)),
                )
            )
    records += [
        _record(
            "breakout",
            "minatar",
            "baseline",
            SEEDS[0],
            3.5,
            ((512, 3.5), (1024, math.nan)),
            status="diverged",
        ),
        _record(
            "breakout", "minatar", "baseline", SEEDS[1], None, ((512, 1.0),), status="failed"
        ),  # not an agent
        _record("hopper", "brax", "baseline", 5, 999.0, ((1024, 999.0),), phase="sweep"),
        _record(
            "freeway", "minatar", "baseline", 6, 1.0, ((1024, 1.0),), phase="sweep"
        ),  # no finals at all
    ]
    with db.ResultsDB.open(url) as r:
        r.add_runs(records)
    return url


def _read(path: Path):
    def no_nan(token):
        raise AssertionError(f"{token} in the file: not strict JSON")

    return json.loads(path.read_text(), parse_constant=no_nan)


def test_export_writes_the_final_agents_in_marl_evals_layout(cli, store, tmp_path):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "finals.json"
    code, msg = cli("export", str(out), "--format", "marl-eval", "--storage", store)
    assert code == 0, msg
    assert (
        "exported 5 final agents" in msg and "null values" in msg
    )  # the diverged breakout evaluation
    assert "metric episode_return" in msg and "report --bounds finals" in msg
    assert [p.name for p in out_dir.iterdir()] == ["finals.json"]  # no partial file left beside it
    data = _read(out)

    assert list(data) == ["brax", "minatar"]
    assert list(data["brax"]) == ["hopper"] and list(data["minatar"]) == [
        "breakout"
    ]  # freeway has no finals
    hopper = data["brax"]["hopper"]
    assert list(hopper) == ["baseline", "outer-lr"]
    for method, offset in (("baseline", 0.0), ("outer-lr", 100.0)):
        assert list(hopper[method]) == [
            "seed_1000000",
            "seed_1000001",
        ]  # not the sweep agent of seed 5
        for i, seed in enumerate(SEEDS):
            agent = hopper[method][f"seed_{seed}"]
            assert list(agent) == [
                "step_1",
                "step_2",
                "absolute_metrics",
            ]  # no initial evaluation: no step_0
            assert agent == {
                "step_1": {"step_count": 1024, "episode_return": [10.0 + offset + i]},
                "step_2": {"step_count": 2048, "episode_return": [20.0 + offset + i]},
                "absolute_metrics": {"episode_return": [30.0 + offset + i]},
            }
    breakout = data["minatar"]["breakout"]["baseline"]
    assert list(breakout) == ["seed_1000000"]  # the failed run is left out
    assert breakout["seed_1000000"] == {
        "step_1": {"step_count": 512, "episode_return": [3.5]},
        "step_2": {"step_count": 1024, "episode_return": [None]},
        "absolute_metrics": {"episode_return": [3.5]},
    }


def test_the_task_filter_is_honoured(cli, store, tmp_path):
    out = tmp_path / "hopper.json"
    code, msg = cli(
        "export", str(out), "--format", "marl-eval", "--task", "hopper", "--storage", store
    )
    assert code == 0, msg
    data = _read(out)
    assert list(data) == ["brax"] and list(data["brax"]) == ["hopper"]
    assert sum(len(agents) for agents in data["brax"]["hopper"].values()) == 4
    assert "exported 4 final agents" in msg and "note:" not in msg


@pytest.mark.integration
def test_no_final_runs_is_refused_and_writes_nothing(cli, store, tmp_path):
    out = tmp_path / "freeway.json"
    code, msg = cli(
        "export", str(out), "--format", "marl-eval", "--task", "freeway", "--storage", store
    )
    assert code == 2 and "no final runs of --task freeway" in msg and "\n" not in msg.strip()
    only_sweeps = f"sqlite:///{tmp_path / 'sweeps-only.db'}"
    with db.ResultsDB.open(only_sweeps) as r:
        r.add_runs([_record("hopper", "brax", "baseline", 5, 1.0, ((1024, 1.0),), phase="sweep")])
    code, msg = cli("export", str(out), "--format", "marl-eval", "--storage", only_sweeps)
    assert code == 2 and "no final runs to export" in msg
    assert not out.exists() and not list(tmp_path.glob(".freeway.json.partial-*"))


def test_a_bad_format_exits_2_with_one_line_naming_the_formats(
    store, tmp_path, capsys, monkeypatch
):
    from sweeper.commands import app as cli_module

    monkeypatch.setattr(
        cli_module, "install_signal_handlers", lambda: None
    )  # leave pytest's SIGINT alone
    out = tmp_path / "finals.csv"
    with pytest.raises(SystemExit) as exit_:
        cli_module.main(["export", str(out), "--format", "csv", "--storage", store])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --format 'csv' is not allowed; allowed: sqlite, marl-eval"
    assert not out.exists()


@pytest.mark.integration
def test_sqlite_stays_the_default_and_an_existing_file_is_kept(cli, store, tmp_path):
    out = tmp_path / "shared.db"
    code, msg = cli("export", str(out), "--storage", store)
    assert code == 0, msg
    assert out.read_bytes()[:16] == b"SQLite format 3\x00"
    existing = tmp_path / "finals.json"
    existing.write_text("{}")
    code, msg = cli("export", str(existing), "--format", "marl-eval", "--storage", store)
    assert code == 2 and "already exists" in msg
    assert existing.read_text() == "{}"
