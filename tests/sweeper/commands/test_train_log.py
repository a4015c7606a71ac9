"""``train`` in a batch job's log: a line per evaluation while it runs (read from its stderr while the
process is still alive), and with ``--log-format json`` nothing but JSON objects on stderr, the
exit line of a refused command included."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.sweeper.conftest import TINY_SETS

pytestmark = pytest.mark.integration  # starts processes

ROOT = Path(__file__).resolve().parents[3]


def _train(*extra: str, seconds: str = "6") -> subprocess.Popen:
    args = [sys.executable, "-m", "tests.sweeper.fake_trainer", "train", "--task", "cartpole"]
    args += ["--preset", "quick", "--seeds", "2", "--no-record", *extra]
    for s in TINY_SETS:
        args += ["--set", s]
    env = dict(os.environ, PYTHONPATH=str(ROOT), FAKE_TRAIN_SECONDS=seconds)
    return subprocess.Popen(
        args, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_off_a_terminal_a_line_per_evaluation_arrives_while_it_trains():
    proc = _train()
    assert proc.stderr is not None
    seen: list[str] = []
    alive_at_first = None
    for line in proc.stderr:
        seen.append(line)
        if " train: evaluation " in line and alive_at_first is None:
            alive_at_first = proc.poll() is None
    proc.wait(timeout=60)
    assert proc.returncode == 0, seen
    evaluations = [x for x in seen if " train: evaluation " in x]
    assert alive_at_first is True, seen  # read while the command still trained
    total = int(evaluations[0].split("evaluation ")[1].split("/")[1].split()[0])
    assert len(evaluations) == total > 1, seen
    assert evaluations[0].startswith("cartpole/baseline train: evaluation 1/"), evaluations[0]
    assert "step " in evaluations[-1] and " eta " in evaluations[-1], evaluations[-1]


def test_json_log_is_json_lines_only_with_an_event_per_evaluation():
    proc = _train("--log-format", "json", seconds="1")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    events = [json.loads(x) for x in err.splitlines()]  # every line a JSON object
    kinds = [e["kind"] for e in events]
    evaluations = [e for e in events if e["kind"] == "evaluation"]
    assert kinds[0] == "line" and events[0]["text"].startswith("training 2 agent(s) on cartpole")
    assert [e["done"] for e in evaluations] == list(range(1, evaluations[0]["total"] + 1))
    assert all(len(e["returns"]) == 2 and e["task"] == "cartpole" for e in evaluations)
    assert "final absolute returns" in out  # the results stay on stdout


def test_a_refused_command_ends_with_a_json_exit_line():
    proc = _train("--log-format", "json", "--seeds", "0", seconds="0")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    (event,) = [json.loads(x) for x in err.splitlines()]
    assert event["kind"] == "exit" and event["text"].startswith("error: --seeds"), event
