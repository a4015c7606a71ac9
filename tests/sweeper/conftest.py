import pytest
from typer.testing import CliRunner

from sweeper.cli import app

# Tiny shapes and network: these tests are about plumbing, not learning.
TINY_SETS = ["num_envs=4", "rollout_length=8", "num_epochs=1", "num_minibatches=2", "num_layers=1", "hidden_size=8"]


@pytest.fixture
def cli():
    runner = CliRunner()

    def invoke(*args):
        from sweeper.cli import main

        result = runner.invoke(app, list(args), catch_exceptions=True)
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            from sweeper.errors import SweepError, UsageError

            if isinstance(result.exception, UsageError):  # as main() turns them into exit codes
                return 2, str(result.exception)
            if isinstance(result.exception, SweepError):
                return 1, str(result.exception)
            raise result.exception
        return result.exit_code, result.output

    return invoke


def with_sets(*args):
    out = list(args)
    for s in TINY_SETS:
        out += ["--set", s]
    return out
