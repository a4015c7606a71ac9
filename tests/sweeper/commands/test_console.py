"""Batch-job logs: off a terminal a sweep prints one whole line per finished unit as it goes, and
``--log-format json`` the same events as JSON objects (sweeper/show/console.py, UnitLog)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sweeper.errors import UsageError
from sweeper.show.console import UnitLog, View, clock
from tests.sweeper.conftest import with_sets

ROOT = Path(__file__).resolve().parents[3]
FIELDS = {"study", "kind", "done", "total", "value", "elapsed_s", "eta_s"}


def _sweep(tmp_path: Path, *args: str, env: dict | None = None) -> tuple[subprocess.Popen, Path]:
    """A sweep command with the instant trainer, its stderr to a file (as under Slurm or nohup)."""
    log = tmp_path / "job.err"
    cmd = [
        sys.executable,
        "-m",
        "tests.sweeper.fake_trainer",
        *with_sets(*args),
        "--storage",
        f"sqlite:///{tmp_path / 'logs.db'}",
    ]
    with open(log, "w") as err:
        proc = subprocess.Popen(
            cmd,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=err,
            env={**os.environ, "SWEEPER_STORAGE": "", **(env or {})},
        )
    return proc, log


@pytest.mark.integration
def test_a_redirected_baseline_logs_every_trial_while_it_runs(tmp_path):
    # each batch takes 1.5 s, so a line written per trial shows before the command ends
    proc, log = _sweep(
        tmp_path,
        "baseline",
        "--task",
        "cartpole",
        "--trials",
        "4",
        "--preset",
        "smoke",
        env={"FAKE_TRAIN_SECONDS": "1.5"},
    )
    deadline = time.monotonic() + 120
    while "cartpole/baseline trials 1/4" not in log.read_text() and time.monotonic() < deadline:
        assert proc.poll() is None or "trials 1/4" in log.read_text(), log.read_text()
        time.sleep(0.1)
    assert proc.poll() is None, "the first trial's line came only when the command ended"
    assert proc.wait(timeout=120) == 0, log.read_text()
    lines = [line for line in log.read_text().splitlines() if "cartpole/baseline trials" in line]
    assert [line.split(":")[0] for line in lines] == [
        f"cartpole/baseline trials {k}/4" for k in range(1, 5)
    ]
    for line in lines:
        assert " value " in line and " elapsed " in line and " eta " in line, line
        assert "…" not in line  # never cut
    assert lines[-1].endswith("eta 0:00:00")
    assert "\x1b[" not in log.read_text()  # no terminal codes in a log file


@pytest.mark.integration
def test_json_lines_parse_with_the_documented_fields_for_every_stage(tmp_path):
    proc, log = _sweep(
        tmp_path,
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
        "4",
        "--log-format",
        "json",
    )
    assert proc.wait(timeout=300) == 0, log.read_text()
    events = [json.loads(line) for line in log.read_text().splitlines()]  # JSON lines only
    by_kind: dict[str, list[dict]] = {}
    for e in events:
        if e["kind"] in ("line", "diagnostic"):  # the storage line, the stages' notes, warnings
            assert set(e) == {"kind", "text"} and e["text"], e
        else:
            assert FIELDS <= set(e), e
        by_kind.setdefault(e["kind"], []).append(e)
    assert by_kind["line"][0]["text"].startswith("storage: "), by_kind["line"]
    assert [e["done"] for e in by_kind["trial"]] == [1, 2, 3] and {
        e["total"] for e in by_kind["trial"]
    } == {3}
    grids = {}
    for e in by_kind["point"]:
        grids.setdefault(e["study"], []).append(e["done"])
    # every point of every grid, counted up to the grid's size
    assert {s: (min(d), max(d), len(d)) for s, d in grids.items()} == {
        "cartpole/outer-lr": (1, 40, 40),
        "cartpole/outer-nesterov": (1, 90, 90),
        "cartpole/biased-init": (1, 100, 100),
    }
    finals = by_kind["final"]
    assert finals[-1]["done"] == finals[-1]["total"] == 16 and {e["study"] for e in finals} == {
        "cartpole/baseline",
        "cartpole/outer-lr",
        "cartpole/outer-nesterov",
        "cartpole/biased-init",
    }
    units = [e for e in events if e["kind"] not in ("training", "line", "diagnostic")]
    assert all(isinstance(e["value"], float) for e in units)


def test_unit_log_counts_chunks_and_beats_while_a_unit_trains():
    now = [0.0]
    out = io.StringIO()
    log = UnitLog("cartpole finals", "text", out=out, heartbeat_s=60, now=lambda: now[0])
    now[0] = 10.0
    log.training(
        {"label": "cartpole finals (baseline): 8 seeds", "step": 4096, "returns": (1.0, None, 3.0)},
        0,
        16,
    )
    assert out.getvalue() == ""  # quiet for less than a minute
    now[0] = 70.0
    log.training(
        {"label": "cartpole finals (baseline): 8 seeds", "step": 8192, "returns": (1.0, None, 3.0)},
        0,
        16,
    )
    beat = out.getvalue().splitlines()[-1]
    assert (
        "training" in beat
        and "step 8,192" in beat
        and "best eval 3" in beat
        and "eta -:--:--" in beat
    )
    now[0] = 80.0
    log.finished(
        {
            "units": [
                {"study": "cartpole/baseline", "kind": "final", "value": 12.5, "weight": 8},
                {"study": "cartpole/outer-lr", "kind": "final", "value": None, "weight": 4},
            ],
            "done": 12,
            "total": 16,
        }
    )
    first, second = out.getvalue().splitlines()[-2:]
    assert first == "cartpole/baseline final agents 8/16: value 12.5 elapsed 0:01:20 eta 0:01:20"
    assert second == "cartpole/outer-lr final agents 12/16: elapsed 0:01:20 eta 0:00:27"


def test_log_format_is_checked_and_bars_only_on_a_terminal():
    with pytest.raises(UsageError, match="allowed: text | json"):
        View(log_format="xml")
    assert View(quiet=True).lines is False and View(log_format="json").bars is False
    assert clock(3725) == "1:02:05" and clock(None) == "-:--:--"
