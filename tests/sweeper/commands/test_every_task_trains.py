"""Every task but five Brax ones (see PHYSICS_ONLY) trains through the CLI path: 2 seeds, a few
thousand steps, tiny network."""

import json
import math

import pytest

from studies.tasks import TASKS
from tests.sweeper.conftest import TINY_SETS

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

# Five Brax tasks differ from hopper only in their physics, which tests/agents/envs/test_brax_env.py
# steps; training each through the CLI cost 2-4 minutes of compilation on 2 cores (40% of the
# suite's CPU time) for the same trainer path.
PHYSICS_ONLY = ("ant", "halfcheetah", "humanoid", "humanoidstandup", "walker2d")


@pytest.mark.parametrize("task", sorted(set(TASKS) - set(PHYSICS_ONLY)))
def test_task_trains_through_cli(cli, tmp_path, task):
    out = tmp_path / f"{task}.json"
    args = [
        "train",
        "--task",
        task,
        "--preset",
        "smoke",
        "--timesteps",
        "2048",
        "--seeds",
        "2",
        "--quiet",
        "--no-record",
        "--out",
        str(out),
    ]
    for s in TINY_SETS:
        args += ["--set", s]
    code, msg = cli(*args)
    assert code == 0, msg
    d = json.loads(out.read_text())
    assert d["task"] == task and d["status"] == ["ok", "ok"]
    assert all(r is not None and math.isfinite(r) for r in d["final_returns"])
    assert len(d["eval_steps"]) == 2 and d["eval_steps"][-1] == d["total_timesteps"] == 2048
    assert all(len(r) == 2 and all(math.isfinite(x) for x in r) for r in d["eval_returns"])
    # the paper library's defaults, recorded with every run
    if TASKS[task].suite == "brax":
        assert d["hyperparameters"]["backend"] == "spring"
    if TASKS[task].suite == "jumanji":
        assert d["hyperparameters"]["action_masks"] is False
    assert d["hyperparameters"]["truncation"] == (
        "drop" if TASKS[task].suite == "brax" else "terminate"
    )
