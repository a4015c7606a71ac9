"""The adapters on environments of one's own (a registered task's factory): a Brax-style and a
Jumanji-style env written here, and the README's gymnax-style example, each wrapped with its
shapes read from the env, stepped eagerly (no compile), truncated at the task's time limit."""

from __future__ import annotations

import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.envs import Box, Discrete, make_env, source_identity
from studies import tasks as T
from tests.studies.registry import built_in_only


class SlideState(NamedTuple):
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    position: jax.Array


class Slide:
    """Brax-style: push a point on a line to 0; ends within 0.05 of it."""

    observation_size = 2
    action_size = 1

    def _at(self, position, reward):
        done = (jnp.abs(position) < 0.05).astype(jnp.float32)
        return SlideState(jnp.stack([position, position**2]), reward, done, position)

    def reset(self, key):
        return self._at(jax.random.uniform(key, (), minval=0.5, maxval=1.0), jnp.zeros(()))

    def step(self, state, action):
        position = state.position + 0.1 * action[0]
        return self._at(position, -jnp.abs(position))


class GridObs(NamedTuple):
    cells: jax.Array
    action_mask: jax.Array


class Step(NamedTuple):
    observation: GridObs
    reward: jax.Array
    ended: jax.Array

    def last(self):
        return self.ended


class ActionSpec:
    num_values = np.asarray(3, np.int32)


class Pick:
    """Jumanji-style: pick the marked one of 3 cells (action 2 is masked out); ends when picked."""

    observation_spec = None
    action_spec = ActionSpec()

    def _obs(self, mark):
        return GridObs(jax.nn.one_hot(mark, 3).reshape(3, 1), jnp.array([True, True, False]))

    def reset(self, key):
        mark = jax.random.randint(key, (), 0, 2)
        return mark, Step(self._obs(mark), jnp.zeros(()), jnp.zeros((), bool))

    def step(self, mark, action):
        hit = action == mark
        return mark, Step(self._obs(mark), hit.astype(jnp.float32), hit)


def slide():
    return Slide()


def pick():
    return Pick()


def _spec(name: str, style: str, factory: str, limit: int) -> T.TaskSpec:
    return T.TaskSpec(name, "lab", style, factory, limit, 1, 8, factory=factory)  # type: ignore[arg-type]


def _steps(env, actions):
    s = env.reset(jax.random.key(0))
    out = [s]
    for i, a in enumerate(actions):
        s = env.step(jax.random.key(i + 1), s.state, a)
        out.append(s)
    return out


def test_a_brax_style_env_is_continuous_and_truncated_at_the_task_s_limit():
    env = make_env(_spec("lab_slide", "brax", f"{__name__}:slide", 3))
    assert (env.obs_shape, env.action_space, env.encoder) == ((2,), Box(1, -1.0, 1.0), "flatten")
    steps = _steps(env, [jnp.ones((1,), jnp.float32) * 0.0] * 3)
    assert [bool(s.truncated) for s in steps] == [False, False, False, True]
    assert not any(bool(s.terminated) for s in steps)
    assert steps[1].obs.shape == (2,) and steps[1].obs.dtype == jnp.float32


def test_a_jumanji_style_env_is_flattened_with_its_mask_and_ends_when_it_says():
    spec = _spec("lab_pick", "jumanji", f"{__name__}:pick", 10)
    env = make_env(spec, {"action_masks": True})
    assert (env.obs_shape, env.action_space) == ((3,), Discrete(3))
    first = env.reset(jax.random.key(0))
    assert first.action_mask.tolist() == [True, True, False]
    mark = int(jnp.argmax(first.obs))
    hit = env.step(jax.random.key(1), first.state, jnp.int32(mark))
    assert bool(hit.terminated) and float(hit.reward) == 1.0 and not bool(hit.truncated)
    assert make_env(spec).reset(jax.random.key(0)).action_mask.tolist() == [True] * 3  # masks off


def test_a_factory_that_fails_or_builds_another_style_is_one_line():
    with pytest.raises(ValueError, match="is not gymnax-style \\(no default_params, "):
        make_env(_spec("lab_wrong", "gymnax", f"{__name__}:slide", 3))
    with pytest.raises(ValueError, match="module 'nope_module_x' cannot be imported"):
        make_env(_spec("lab_gone", "gymnax", "nope_module_x:make", 3))


def test_a_registered_task_s_programs_are_keyed_by_its_module_s_source():
    assert source_identity(T.get("cartpole")) == ()
    factory, digest = source_identity(_spec("lab_slide", "brax", f"{__name__}:slide", 3))
    assert factory == f"{__name__}:slide" and len(digest) == 64


def test_the_readme_s_example_registers_a_gymnax_style_task():
    with built_in_only():
        sys.modules.pop("examples.own_env.tasks", None)
        import examples.own_env.tasks  # noqa: F401  (registers "beacon")

        spec = T.get("beacon")
    env = make_env(spec)
    assert (env.obs_shape, env.action_space, env.time_limit) == ((16,), Discrete(3), 50)
    steps = _steps(env, [jnp.int32(1)] * 50)  # staying put never reaches the beacon
    assert [bool(s.truncated) for s in steps].index(True) == 50
    assert float(steps[1].reward) == pytest.approx(-0.02)
