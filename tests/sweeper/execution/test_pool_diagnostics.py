"""``--workers K``: what a training process has to say (``sweeper.diagnostics``) reaches the
coordinator's sink, so ``sweeper.api`` with workers > 1 returns it among its warnings and the
command line prints it on its own stderr, as with one worker."""

from __future__ import annotations

import pytest

import sweeper.api as sw
from tests.sweeper.conftest import TINY_SETS

SAID = "a worker's diagnostic line"


def noisy_train(
    configs, seeds, on_segment=None, checkpoint_path=None, level=None, program_steps=None
):
    """The instant fake trainer, saying one diagnostic line per batch (in the worker process)."""
    from sweeper import diagnostics
    from tests.sweeper.fake_trainer import fake_train

    diagnostics.warn(SAID)
    return fake_train(configs, seeds, on_segment, program_steps=program_steps)


@pytest.mark.integration
def test_a_workers_diagnostics_come_back_as_the_apis_warnings(monkeypatch, tmp_path):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity

    monkeypatch.setattr(runner, "train", noisy_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    sets = dict(s.split("=") for s in TINY_SETS)
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    result = sw.baseline(
        "cartpole", trials=2, preset="smoke", storage=url, overrides=sets, workers=2
    )
    assert result["complete"] == 2
    assert result.warnings.count(f"warning: {SAID}") >= 2  # one per trial, from the workers
