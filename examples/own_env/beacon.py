"""Beacon: a gymnax-style environment of one's own, as a researcher writes it.

A walker on a line of ``CELLS`` cells must reach a beacon placed at random; it sees both positions
(one-hot) and moves left, stays or moves right. Reaching the beacon pays 1 and ends the episode;
every step costs 0.02, so the shortest path scores best. The platform wraps any such env through
gymnax's interface (``reset``, ``step``, ``default_params``, the spaces); see ``tasks.py``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

CELLS = 8


@struct.dataclass
class State(environment.EnvState):
    walker: jax.Array
    beacon: jax.Array


@struct.dataclass
class Params(environment.EnvParams):
    max_steps_in_episode: int = 50  # the platform sets it to the task's time limit


class Beacon(environment.Environment):
    """Actions: 0 left, 1 stay, 2 right."""

    @property
    def default_params(self) -> Params:
        return Params()

    def step_env(self, key, state, action, params):
        walker = jnp.clip(state.walker + jnp.asarray(action, jnp.int32) - 1, 0, CELLS - 1)
        reached = walker == state.beacon
        state = state.replace(time=state.time + 1, walker=walker)
        reward = jnp.where(reached, 1.0, -0.02).astype(jnp.float32)
        return self.get_obs(state), state, reward, reached, {}

    def reset_env(self, key, params):
        walker_key, beacon_key = jax.random.split(key)
        walker = jax.random.randint(walker_key, (), 0, CELLS)
        # anywhere but the walker's cell
        beacon = (walker + jax.random.randint(beacon_key, (), 1, CELLS)) % CELLS
        state = State(time=0, walker=walker, beacon=beacon)
        return self.get_obs(state), state

    def get_obs(self, state, params=None, key=None):
        return jnp.concatenate(
            [jax.nn.one_hot(state.walker, CELLS), jax.nn.one_hot(state.beacon, CELLS)]
        )

    @property
    def num_actions(self) -> int:
        return 3

    def action_space(self, params):
        return spaces.Discrete(3)

    def observation_space(self, params):
        return spaces.Box(0.0, 1.0, (2 * CELLS,), jnp.float32)


def make() -> Beacon:
    """The factory the task names: no arguments, a new env."""
    return Beacon()
