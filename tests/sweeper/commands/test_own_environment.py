"""A task of one's own environment through the command line: ``--tasks-from`` loads the module that
registers it (``tests/studies/own_env.py``, a tiny gymnax-style corridor), every command takes it
like a built-in task, worker processes know it, and a broken module or an unknown task is exit 2
with one line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from studies import custom_tasks as C
from studies import tasks as T
from tests.studies.registry import built_in_only
from tests.sweeper.conftest import TINY_SETS

ROOT = Path(__file__).resolve().parents[3]
MODULE = "tests.studies.own_env"
TASK = "tests_corridor"


@pytest.fixture(autouse=True)
def registry():
    """The built-in registry before and after each test (the module registers again when loaded)."""
    sys.modules.pop(MODULE, None)
    with built_in_only():
        yield
    sys.modules.pop(MODULE, None)


def test_a_broken_task_module_or_an_unknown_task_is_exit_2_with_one_line(cli):
    code, out = cli("--tasks-from", "nope_module_x", "tasks")
    assert code == 2 and out == (
        "--tasks-from: task module 'nope_module_x' cannot be loaded (ModuleNotFoundError: No "
        "module named 'nope_module_x')"
    )
    code, out = cli("--tasks-from", MODULE, "train", "--task", "corridor", "--no-record")
    assert code == 2 and out.startswith("unknown task 'corridor'; allowed: cartpole, ")
    assert out.endswith(f", maze, {TASK}")


def test_a_module_whose_factory_is_broken_is_exit_2_naming_it(cli, tmp_path, monkeypatch):
    (tmp_path / "lab_bad_x.py").write_text(
        "from sweeper.api import register_task\n"
        "register_task('lab_x', 'lab_bad_x:nope', 'gymnax', 10)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    code, out = cli("--tasks-from", "lab_bad_x", "tasks")
    sys.modules.pop("lab_bad_x", None)
    assert code == 2 and "\n" not in out
    assert out.startswith(
        "--tasks-from: task module 'lab_bad_x': factory 'lab_bad_x:nope': module 'lab_bad_x' has "
        "no attribute 'nope'"
    )
    assert "lab_x" not in T.TASKS


def test_the_task_list_reads_a_registered_task_s_shapes_from_its_env(cli):
    code, out = cli("--tasks-from", MODULE, "tasks", "--json")
    assert code == 0, out
    row = next(r for r in json.loads(out) if r["task"] == TASK)
    assert {k: row[k] for k in ("suite", "env_id", "obs_shape", "action", "time_limit")} == {
        "suite": "tests",
        "env_id": f"{MODULE}:make",
        "obs_shape": [4],
        "action": "discrete(2)",
        "time_limit": 8,
    }
    assert os.environ[C.ENV_VAR] == MODULE  # for the processes a sweep starts


def _sweeper(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sweeper.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "SWEEPER_STORAGE": "", **(env or {})},
    )


@pytest.mark.integration
def test_a_pipeline_on_one_s_own_environment_trains_in_workers_and_is_reported(tmp_path):
    """The real trainer, two worker processes (which load the task module themselves), the
    smallest pipeline the CLI allows, then the report, which normalises by the observed bounds.
    At XLA's low compile level (SWEEPER_COMPILE_LEVEL), where these tiny programs compile faster."""
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    sets = [a for s in TINY_SETS for a in ("--set", s)]  # one static config: few compiles
    run = _sweeper(
        "--tasks-from",
        MODULE,
        "pipeline",
        "--task",
        TASK,
        "--preset",
        "smoke",
        "--trials",
        "2",
        "--freeze-at",
        "1",
        "--seeds",
        "2",
        "--workers",
        "2",
        *sets,
        "--storage",
        url,
        "--quiet",
        "--json",
        env={"SWEEPER_COMPILE_LEVEL": "low"},
    )
    assert run.returncode == 0, run.stderr[-3000:]
    doc = json.loads(run.stdout[run.stdout.index("{") :])
    assert doc["task"] == TASK and doc.get("stopped") is None, doc
    counts = {name: stage.get("complete") for name, stage in doc["stages"].items()}
    assert counts == {
        "baseline": 2,
        "outer-lr": 40,
        "outer-nesterov": 90,
        "biased-init": 100,
        "finals": None,
    }
    finals = doc["stages"]["finals"]["methods"]
    assert set(finals) == {"baseline", "outer-lr", "outer-nesterov", "biased-init"}
    assert all(f["stored"] == 2 and 0 <= f["mean_final_return"] <= 0.7 for f in finals.values())
    out = tmp_path / "report"
    report = _sweeper(
        "report", "--storage", url, "--out", str(out), "--reps", "20", env={C.ENV_VAR: MODULE}
    )
    assert report.returncode == 0, report.stderr[-3000:]
    bounds = (out / "bounds.csv").read_text()
    assert f"{TASK},tests," in bounds and "observed" in bounds
    html = (out / "index.html").read_text()
    assert TASK in html and "The tests&#x27; own environments" in html


def test_a_task_registered_from_python_trains_like_a_built_in_one(fake):
    import sweeper.api as sw

    with pytest.raises(sw.ArgumentError, match="task 'cartpole' is a built-in task; allowed: "):
        sw.register_task("cartpole", f"{MODULE}:make", "gymnax", 8)
    with pytest.raises(sw.ArgumentError, match="module 'nope_module_x' cannot be imported"):
        sw.register_task("lab_gone", "nope_module_x:make", "gymnax", 8)
    sw.register_task("lab_corridor", f"{MODULE}:make", "gymnax", 8, suite="tests", hidden_size=8)
    result = sw.train("lab_corridor", preset="smoke", seeds=2)
    assert result.task == "lab_corridor" and len(result.final_returns) == 2
    assert result.hyperparameters["hidden_size"] == 8
