"""Jobs checkpointed under ``SWEEPER_JOB_CHECKPOINTS`` (``sweeper.execution.runner.job_checkpoint``):
a job stopped after an evaluation resumes there and ends as the uninterrupted job does."""

import os

import pytest

from sweeper.config import resolve
from sweeper.execution import runner
from tests.sweeper.conftest import TINY_SETS

SETS = TINY_SETS + ["num_envs=2"]


class Stop(Exception):
    pass


def configs(n=2, method="baseline", sets=()):
    return [resolve("cartpole", method, "smoke", list(SETS) + list(sets)) for _ in range(n)]


def test_off_by_default_and_named_by_the_agents(tmp_path, monkeypatch):
    monkeypatch.delenv("SWEEPER_JOB_CHECKPOINTS", raising=False)
    assert runner.job_checkpoint_dir() is None
    monkeypatch.setenv("SWEEPER_JOB_CHECKPOINTS", str(tmp_path / "ckpt"))
    a = runner.job_checkpoint(configs(), [1, 2])
    assert os.path.dirname(a) == str(tmp_path / "ckpt") and a == runner.job_checkpoint(
        configs(), [1, 2]
    )
    # another seed, order, configuration or method is another job
    others = {
        runner.job_checkpoint(configs(), [1, 3]),
        runner.job_checkpoint(configs(), [2, 1]),
        runner.job_checkpoint(configs(sets=["gamma=0.9"]), [1, 2]),
        runner.job_checkpoint(configs(method="outer-lr"), [1, 2]),
    }
    assert a not in others and len(others) == 4


@pytest.mark.integration
def test_a_stopped_job_resumes_from_its_last_evaluation_and_ends_as_if_never_stopped(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("SWEEPER_JOB_CHECKPOINTS", str(tmp_path))
    cfgs, seeds = configs(), [5, 6]
    assert runner.static_of(cfgs[0]).evals == 2

    def stop_after_first(p):
        if p.segment == 1:
            raise Stop

    with pytest.raises(Stop):
        runner.train(cfgs, seeds, on_segment=stop_after_first)
    path = runner.job_checkpoint(cfgs, seeds)
    assert os.path.exists(path)  # kept: the job did not finish
    seen = []
    resumed = runner.train(cfgs, seeds, on_segment=lambda p: seen.append(p.segment))
    assert seen == [2]  # the first evaluation was not trained again
    assert not os.path.exists(path)  # a finished job leaves no checkpoint behind
    monkeypatch.delenv("SWEEPER_JOB_CHECKPOINTS")
    whole = runner.train(cfgs, seeds)
    assert [a.final_return for a in resumed.agents] == [a.final_return for a in whole.agents]
    assert [a.eval_returns for a in resumed.agents] == [a.eval_returns for a in whole.agents]
