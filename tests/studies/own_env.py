"""A tiny gymnax-style environment of the tests' own, and its task: ``tests_corridor``.

The agent starts at the left end of a corridor of ``LENGTH`` cells and sees its cell one-hot;
reaching the far end ends the episode and pays 1 less 0.1 per step taken, within a time limit of 8
steps: always going right (0.7) is learnt in a few thousand steps, and every program is small. Imported
by ``--tasks-from tests.studies.own_env`` (or ``SWEEPER_TASK_MODULES``), it registers the task.
gymnax's base class is imported without gymnax's package ``__init__`` (seconds of CPU per process).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from agents.envs.bare_packages import import_module
from sweeper.api import register_task

_BARE = ("gymnax", "gymnax.environments")
environment = import_module("gymnax.environments.environment", _BARE)
spaces = import_module("gymnax.environments.spaces", _BARE)

LENGTH = 4
TIME_LIMIT = 8


@struct.dataclass
class State(environment.EnvState):
    position: jax.Array


@struct.dataclass
class Params(environment.EnvParams):
    max_steps_in_episode: int = TIME_LIMIT


class Corridor(environment.Environment):
    """Action 0 goes left, 1 goes right; reaching cell ``LENGTH - 1`` terminates."""

    @property
    def default_params(self) -> Params:
        return Params()

    def step_env(self, key, state, action, params):
        position = jnp.clip(state.position + 2 * jnp.asarray(action, jnp.int32) - 1, 0, LENGTH - 1)
        done = position == LENGTH - 1
        state = State(time=state.time + 1, position=position)
        reward = jnp.where(done, 1.0 - 0.1 * state.time, 0.0).astype(jnp.float32)
        return self.get_obs(state), state, reward, done, {}

    def reset_env(self, key, params):
        state = State(time=0, position=jnp.zeros((), jnp.int32))
        return self.get_obs(state), state

    def get_obs(self, state, params=None, key=None):
        return jax.nn.one_hot(state.position, LENGTH)

    @property
    def num_actions(self) -> int:
        return 2

    def action_space(self, params):
        return spaces.Discrete(2)

    def observation_space(self, params):
        return spaces.Box(0.0, 1.0, (LENGTH,), jnp.float32)


def make() -> Corridor:
    return Corridor()


register_task(
    "tests_corridor",
    make,
    "gymnax",
    TIME_LIMIT,
    suite="tests",
    suite_label="The tests' own environments",
    num_layers=1,
    hidden_size=8,
    defaults={"num_envs": 4, "rollout_length": 8, "num_minibatches": 2, "num_epochs": 1},
    note="the tests' own environment (tests/studies/own_env.py)",
)
