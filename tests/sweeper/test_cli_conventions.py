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
    done = subprocess.run([sys.executable, "-m", "sweeper.commands.app", "--show-completion", "bash"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "complete" in done.stdout and "_completion" in done.stdout, done.stderr
