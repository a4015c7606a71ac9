"""``agents.run``: an agent's bytes from the compiled programs, and the two compile levels."""

from __future__ import annotations

import numpy as np
import pytest

from agents import run as R
from agents.config import StaticConfig
from studies.hparams import BASELINE_OUTER

# one xdist worker: the low-level test's default program is the agent_bytes test's (compiled once)
pytestmark = pytest.mark.xdist_group("agents-run")

BASE = dict(
    actor_lr=1e-3,
    critic_lr=1e-3,
    gamma=0.99,
    gae_lambda=0.95,
    clip_eps=0.2,
    max_grad_norm=0.5,
    reward_scale=1.0,
    ent_coef=0.001,
    vf_coef=1.0,
    **BASELINE_OUTER,
)


def static(hidden: int = 8) -> StaticConfig:
    return StaticConfig(
        num_envs=4,
        rollout_length=8,
        num_epochs=1,
        num_minibatches=2,
        total_timesteps=64,
        num_evals=2,
        eval_episodes=2,
        final_eval_episodes=2,
        num_layers=1,
        hidden_size=hidden,
    )


@pytest.mark.slow
def test_an_agent_takes_the_same_bytes_in_any_batch_and_more_with_a_wider_network():
    two, four = R.agent_bytes("cartpole", static(), 2), R.agent_bytes("cartpole", static(), 4)
    assert abs(four - two) <= 0.1 * two  # linear in the agents: no fixed part to speak of
    wide = R.agent_bytes("cartpole", static(256), 2)
    # 2 networks of 248 more hidden units (4 observations in), params + Adam's 2 moments, float32
    assert wide - two >= 3 * 4 * 2 * (4 * 248 + 248)


@pytest.mark.slow
def test_the_low_compile_level_is_its_own_program_with_the_same_results():
    rows, seeds = [dict(BASE), dict(BASE, outer_lr=1.5)], [3, 4]
    default = R.train_batch("cartpole", static(), rows, seeds)
    low = R.train_batch("cartpole", static(), rows, seeds, compile_level="low")
    assert R._programs("cartpole", (), static(), 2, "low") is not R._programs(
        "cartpole", (), static(), 2
    )
    np.testing.assert_allclose(
        [a.final_return for a in low.agents], [a.final_return for a in default.agents], rtol=1e-4
    )
    with pytest.raises(ValueError, match="allowed: default, low"):
        R.train_batch("cartpole", static(), rows, seeds, compile_level="fast")
