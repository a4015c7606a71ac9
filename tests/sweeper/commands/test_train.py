"""`sweeper train`: JSON output fields, recording, and bad input."""

import json

import pytest

import db
from tests.sweeper.conftest import with_sets


@pytest.mark.integration
def test_train_json_and_adhoc_record(cli, tmp_path):
    out = tmp_path / "out.json"
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, msg = cli(
        *with_sets(
            "train",
            "--task",
            "cartpole",
            "--preset",
            "smoke",
            "--seeds",
            "2",
            "--seed",
            "5",
            "--out",
            str(out),
            "--storage",
            url,
            "--quiet",
            "--method",
            "outer-lr",
            "--set",
            "outer_lr=1.3",
        )
    )
    assert code == 0, msg
    d = json.loads(out.read_text())
    for key in (
        "task",
        "method",
        "hyperparameters",
        "seeds",
        "final_returns",
        "status",
        "eval_steps",
        "eval_returns",
        "total_timesteps",
        "steps_per_second",
        "compile_seconds",
        "program_seconds",
        "eval_seconds",
        "final_eval_seconds",
    ):
        assert key in d
    # the evaluations and the final one are parts of the program's run
    assert 0 < d["final_eval_seconds"] and 0 < d["eval_seconds"]
    assert d["eval_seconds"] + d["final_eval_seconds"] < d["program_seconds"]
    assert (
        d["seeds"] == [5, 6]
        and d["method"] == "outer-lr"
        and d["hyperparameters"]["outer_lr"] == 1.3
    )
    assert d["hyperparameters"]["hidden_size"] == 8 and len(d["eval_returns"]) == 2
    assert len(d["eval_steps"]) == d["hyperparameters"]["num_evals"]
    assert all(s in ("ok", "diverged") for s in d["status"])
    with db.ResultsDB.open(url, create=False) as r:
        df = r.runs_frame()
    assert list(df.phase) == ["adhoc", "adhoc"] and sorted(df.seed) == [5, 6]


def test_train_bad_input_exit_2_one_line(cli, tmp_path):
    url = f"sqlite:///{tmp_path / 'never.db'}"
    for args in (
        ["train", "--task", "pong"],
        ["train", "--task", "cartpole", "--method", "sgd"],
        ["train", "--task", "cartpole", "--set", "gamma=1.5"],
        ["train", "--task", "cartpole", "--set", "outer_momentum=1"],
        ["train", "--task", "cartpole", "--set", "num_envs=0"],
        ["train", "--task", "cartpole", "--set", "bogus=1"],
        ["train", "--task", "cartpole", "--set", "backend=spring"],
        ["train", "--task", "cartpole", "--method", "baseline", "--set", "bias_lr=0.5"],
        ["train", "--task", "cartpole", "--seeds", "0"],
        ["train", "--task", "cartpole", "--preset", "huge"],
        ["train", "--task", "cartpole", "--hparams", "paper"],
    ):
        code, msg = cli(*args, "--storage", url)
        assert code == 2, (args, msg)
        assert len(msg.strip().splitlines()) == 1, msg
    assert not (tmp_path / "never.db").exists()


@pytest.mark.integration
def test_entry_point_prints_one_line_and_exits_2(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "sweeper.commands.app", "train", "--task", "nope"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error: unknown task 'nope'; allowed: cartpole")
    assert "Traceback" not in proc.stderr
