"""The task registry's shape table is what the adapters build, and `sweeper tasks` reads only it."""

from __future__ import annotations

import subprocess
import sys

import pytest

from studies.tasks import SHAPES, TASKS


@pytest.mark.integration
@pytest.mark.parametrize("name", list(TASKS))
def test_shape_table_matches_the_built_environment(name):
    from sweeper.execution import runner

    info = runner.describe_env(name)
    shape = SHAPES[name]
    assert (tuple(info["obs_shape"]), info["action"], info["encoder"]) == (
        shape.obs_shape,
        shape.action,
        shape.encoder,
    )
    assert (info["env_id"], info["time_limit"]) == (TASKS[name].env_id, TASKS[name].time_limit)


def test_every_task_has_a_shape_row():
    assert set(SHAPES) == set(TASKS)


@pytest.mark.integration
def test_tasks_command_builds_nothing_and_fits_80_columns():
    code = (
        "import sys\n"
        "from typer.testing import CliRunner\n"
        "from sweeper.commands.app import app\n"
        "r = CliRunner().invoke(app, ['tasks'], env={'COLUMNS': '80'})\n"
        "assert r.exit_code == 0, r.output\n"
        "sys.stdout.write(r.output)\n"
        "sys.exit(3 if 'jax' in sys.modules else 0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr + out.stdout  # 3: JAX was imported
    lines = out.stdout.splitlines()
    assert max(len(line) for line in lines) <= 80
    table_rows = [line.split()[0] for line in lines if line.strip() and line.split()[0] in TASKS]
    assert table_rows == list(TASKS)
    assert any("breakout: paper biased-init optimum is degenerate" in line for line in lines)
