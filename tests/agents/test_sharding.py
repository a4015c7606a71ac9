"""Agents sharded over devices: the same results on 2 (forced host) devices as on one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands

REPO = Path(__file__).resolve().parents[2]
SCRIPT = """
import json, sys
import jax
from agents.config import StaticConfig
from agents.run import agent_sharding, train_batch
from studies.hparams import BASELINE_OUTER
static = StaticConfig(num_envs=4, rollout_length=8, num_epochs=2, num_minibatches=2, total_timesteps=4 * 8 * 6,
                      num_evals=3, eval_episodes=4, final_eval_episodes=8, num_layers=1, hidden_size=8)
base = dict(actor_lr=1e-3, critic_lr=1e-3, gamma=0.99, gae_lambda=0.95, clip_eps=0.2, max_grad_norm=0.5, reward_scale=1.0,
            ent_coef=0.001, vf_coef=1.0, **BASELINE_OUTER)
rows = [dict(base), dict(base, outer_lr=1.5), dict(base, actor_lr=3e-3)]  # 3 agents: padded to 4 on 2 devices
result = train_batch("cartpole", static, rows, [1, 2, 3])
sharding = agent_sharding()
print(json.dumps({"devices": jax.local_device_count(), "sharded": sharding is not None,
                  "finals": [a.final_return for a in result.agents], "evals": [a.eval_returns for a in result.agents]}))
"""


def _run(devices: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
    ).strip()
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_two_devices_give_the_results_of_one():
    one, two = _run(1), _run(2)
    assert (one["devices"], one["sharded"]) == (1, False) and (two["devices"], two["sharded"]) == (
        2,
        True,
    )
    assert len(two["finals"]) == 3
    np.testing.assert_allclose(two["finals"], one["finals"], rtol=1e-5)
    np.testing.assert_allclose(
        np.array(two["evals"], float), np.array(one["evals"], float), rtol=1e-5
    )
