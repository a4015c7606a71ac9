"""CLI conventions: ``--version`` and typer's shell completion."""

import subprocess
import sys
from importlib import metadata

from tests.sweeper.conftest import invoke


def test_version_names_the_package_and_its_engines():
    code, out = invoke("--version")
    assert code == 0
    assert out.startswith(f"sweeper {metadata.version('outer-ppo-sweeper')} (jax {metadata.version('jax')}, "
                          f"optuna {metadata.version('optuna')}")


def test_shell_completion_script_is_offered():
    import os

    # typer detects the shell from the parent process (sh under CI, which it refuses): name bash
    env = {**os.environ, "SHELL": "/bin/bash", "_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION": "1"}
    done = subprocess.run([sys.executable, "-m", "sweeper.commands.app", "--show-completion", "bash"],
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0 and "complete" in done.stdout and "_completion" in done.stdout, done.stderr


def test_status_by_task_and_as_json_on_stdout(tmp_path):
    import json

    from tests.sweeper.conftest import with_sets

    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(*with_sets("baseline", "--task", "cartpole", "--trials", "2", "--preset", "smoke",
                                  "--storage", url, "--quiet"))
    assert code == 0, out
    done = subprocess.run([sys.executable, "-m", "sweeper.commands.app", "status", "--storage", url, "--task",
                           "cartpole", "--json"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)  # data on stdout, one document
    assert [(r["study"], r["complete"], r["target"]) for r in rows] == [("cartpole/baseline", 2, 2)]
    done = subprocess.run([sys.executable, "-m", "sweeper.commands.app", "status", "--storage", url, "--task",
                           "hopper", "--json"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and json.loads(done.stdout) == []
    code, out = invoke("status", "--storage", url, "--task", "nope")
    assert code == 2 and "unknown task 'nope'" in out
