import pytest
from typer.testing import CliRunner

from sweeper.commands.app import app

# Tiny shapes and network: these tests are about plumbing, not learning.
TINY_SETS = [
    "num_envs=4",
    "rollout_length=8",
    "num_epochs=1",
    "num_minibatches=2",
    "num_layers=1",
    "hidden_size=8",
]


def invoke(*args):
    """Run the CLI in this process: (exit code, output), a UsageError as 2 and a SweepError as 1,
    as ``main`` turns them into exit codes."""
    from sweeper.errors import SweepError, UsageError

    result = CliRunner().invoke(app, list(args), catch_exceptions=True)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        if isinstance(result.exception, UsageError):
            return 2, str(result.exception)
        if isinstance(result.exception, SweepError):
            return 1, str(result.exception)
        raise result.exception
    return result.exit_code, result.output


@pytest.fixture
def fake(monkeypatch):
    """The instant stand-in trainer (``tests/sweeper/fake_trainer.py``) in this process."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)


@pytest.fixture
def cli():
    return invoke


def with_sets(*args):
    out = list(args)
    for s in TINY_SETS:
        out += ["--set", s]
    return out
