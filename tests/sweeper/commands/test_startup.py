"""What a command's process imports before it works: a sweep's coordinator (and a `--workers`
process before its first job) loads neither JAX nor pandas, which only training and the report need."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.sweeper.workers import REPO

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands


def test_the_sweep_commands_import_neither_jax_nor_pandas():
    code = (
        "import sys\n"
        "import db, sweeper.commands.app, sweeper.stages.protocol, sweeper.execution.pool, sweeper.stages.baseline, sweeper.stages.grids, sweeper.stages.finals\n"
        "print(' '.join(m for m in ('jax', 'pandas', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"imported: {out.stdout.strip()}"
