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


@pytest.fixture(scope="session", autouse=True)
def _priced_as_it_trains():
    """Where a test has put a stand-in for the trainer (the fake, or one that counts or fails), the
    sweep commands' pricing (``sweeper.commands.budget``, the API's ``sweeper.cost.budget``) measures no calibration either: the
    stand-in's instant one prices the run (``fake_trainer.fake_calibration_for``).
    Session-wide, so that module-scoped fixtures that run sweeps are priced so too."""
    from sweeper.commands import budget
    from sweeper.cost import budget as pricing
    from sweeper.cost.calibration import calibration_for as real
    from tests.sweeper.fake_trainer import fake_calibration_for

    def calibration_for(task, sets, *args, **kwargs):
        from sweeper.execution import runner

        if getattr(runner.train, "__module__", "") == "sweeper.execution.runner":
            return real(task, sets, *args, **kwargs)
        return fake_calibration_for(task, sets, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(budget, "calibration_for", calibration_for)  # the command line's pricing
        mp.setattr(pricing, "calibration_for", calibration_for)  # the Python API's
        yield


@pytest.fixture
def cli():
    return invoke


def with_sets(*args):
    out = list(args)
    for s in TINY_SETS:
        out += ["--set", s]
    return out
