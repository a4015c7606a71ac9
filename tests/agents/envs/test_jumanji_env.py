"""Jumanji adapter: shapes, encoders, auto-reset and truncation, action masks, fast generators."""

from __future__ import annotations

import dataclasses
import itertools
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jumanji.environments.commons.maze_utils import maze_generation
from jumanji.environments.logic.rubiks_cube.generator import ScramblingGenerator
from jumanji.environments.logic.rubiks_cube.utils import flatten_action, rotate_cube
from jumanji.environments.routing.maze.generator import RandomGenerator

from agents.distributions import CategoricalHead
from agents.envs import Discrete, make_env
from agents.envs import jumanji_env as je
from studies.tasks import TASKS
from tests.agents.envs.rollout import check_step_arrays, check_time_limit, env_for, random_rollout

# on one xdist worker (--dist loadgroup), where the rollouts cached below are compiled once
pytestmark = pytest.mark.xdist_group("jumanji-rollouts")

JUMANJI = ("game_2048", "snake", "rubiks_cube", "maze")
MASKED = ("game_2048", "snake", "maze")
EXPECTED = {  # obs size (with the step-count feature of truncation 'bootstrap'), encoder, actions, time limit
    "game_2048": (288, "board_one_hot", 4, 4000),
    "snake": (721, "grid_flatten", 4, 4000),
    "rubiks_cube": (325, "sticker_one_hot", 18, 200),
    "maze": (301, "maze_channels", 4, 100),
}


@cache
def _env(
    name: str, time_limit: int | None = None, masks: bool = True, truncation: str = "bootstrap"
):
    """Most tests use truncation 'bootstrap', whose observations carry the step-count feature."""
    return env_for(name, time_limit, {"action_masks": masks, "truncation": truncation})


@cache
def _rollout(
    name: str,
    num_envs: int,
    steps: int,
    time_limit: int | None = None,
    masks: bool = True,
    seed: int = 0,
):
    """Random masked-categorical rollout (as the trainer samples).

    Returns (env, first EnvStep, traj) with traj fields stacked [steps, num_envs, ...]: the
    observation and mask acted on, the action, and the EnvStep the step returned.
    """
    env = _env(name, time_limit, masks)
    head = CategoricalHead(env.num_actions)

    def policy(key, es):
        k_logits, k_act = jax.random.split(key)
        logits = jax.random.normal(k_logits, (num_envs, env.num_actions))
        action, _ = jax.vmap(head.sample)(jax.random.split(k_act, num_envs), logits, es.action_mask)
        return action

    first, traj = random_rollout(
        env,
        num_envs,
        steps,
        policy,
        record=lambda es, a, keys, nxt: {
            "obs": es.obs,
            "mask": es.action_mask,
            "action": a,
            "inner_before": es.state.inner,
            "nxt": nxt,
        },
        seed=seed,
    )
    return env, first, traj


# The rollout the shape and encoder tests read: the one another test of the task needs anyway
# (masked actions; rubiks_cube's own time limit), so each compiles once.
SHAPE_ROLLOUT = {
    "game_2048": (8, 300),
    "snake": (8, 300),
    "rubiks_cube": (4, 201),
    "maze": (8, 300),
}

# --------------------------------------------------------------------------- shapes, encoders


@pytest.mark.slow
@pytest.mark.parametrize("name", JUMANJI)
def test_spaces_shapes_and_dtypes(name):
    obs_size, encoder, n, limit = EXPECTED[name]
    num_envs, steps = SHAPE_ROLLOUT[name]
    env, first, traj = _rollout(name, num_envs, steps)
    assert env.obs_shape == (obs_size,)
    assert env.encoder == encoder
    assert env.action_space == Discrete(n)
    assert env.time_limit == limit
    nxt = traj["nxt"]
    check_step_arrays(first, nxt, steps, num_envs, obs_size, n)
    assert np.isfinite(nxt.reward).all()
    assert nxt.action_mask.dtype == np.bool_


@pytest.mark.slow
@pytest.mark.parametrize("name", JUMANJI)
def test_encoder_matches_state(name):
    env, _, traj = _rollout(name, *SHAPE_ROLLOUT[name])
    inner, obs = traj["nxt"].state.inner, traj["nxt"].obs
    lead = obs.shape[:2]  # steps, envs
    limit = env.time_limit
    if name == "game_2048":
        onehot = obs.reshape(*lead, 4, 4, 18)
        np.testing.assert_array_equal(onehot.sum(-1), 1.0)
        np.testing.assert_array_equal(onehot.argmax(-1), inner.board)
        return
    np.testing.assert_allclose(obs[..., -1], inner.step_count / limit, rtol=1e-6)
    np.testing.assert_allclose(obs[..., -1] * limit, traj["nxt"].state.t, rtol=1e-6)
    if name == "snake":
        grid = obs[..., :-1].reshape(*lead, 12, 12, 5)
        np.testing.assert_array_equal(grid[..., 0], inner.body)
        np.testing.assert_array_equal(
            grid[..., 1].reshape(*lead, -1).argmax(-1),
            inner.head_position.row * 12 + inner.head_position.col,
        )
    elif name == "rubiks_cube":
        onehot = obs[..., :-1].reshape(*lead, 6, 3, 3, 6)
        np.testing.assert_array_equal(onehot.sum(-1), 1.0)
        np.testing.assert_array_equal(onehot.argmax(-1), inner.cube)
    else:
        ch = obs[..., :-1].reshape(*lead, 10, 10, 3)
        np.testing.assert_array_equal(ch[..., 0], inner.walls)
        for c, pos in ((1, inner.agent_position), (2, inner.target_position)):
            np.testing.assert_array_equal(ch[..., c].sum((-1, -2)), 1.0)
            np.testing.assert_array_equal(
                ch[..., c].reshape(*lead, -1).argmax(-1), pos.row * 10 + pos.col
            )


@pytest.mark.slow
@pytest.mark.parametrize("name", JUMANJI)
def test_terminate_mode_has_no_step_count_feature(name):
    # The default, as the paper's library: the network sees the board / grid only.
    default = make_env(TASKS[name])
    assert default.truncation == "terminate"
    with_count = _env(name)
    has_count = name != "game_2048"
    assert default.obs_shape == (EXPECTED[name][0] - has_count,)
    key = jax.random.PRNGKey(3)
    a, b = jax.jit(default.reset)(key), jax.jit(with_count.reset)(key)
    np.testing.assert_array_equal(a.obs, b.obs[: default.obs_shape[0]])


@pytest.mark.slow
def test_masks_are_off_by_default():
    keys = jax.random.split(jax.random.PRNGKey(0), 16)
    default = jax.jit(jax.vmap(make_env(TASKS["maze"]).reset))(keys).action_mask
    masked = jax.jit(jax.vmap(make_env(TASKS["maze"], {"action_masks": True}).reset))(
        keys
    ).action_mask
    assert bool(default.all()) and not bool(masked.all())


# --------------------------------------------------------------------------- auto-reset


@pytest.mark.slow
@pytest.mark.parametrize("name", JUMANJI)
def test_truncation_at_time_limit_and_auto_reset(name):
    limit = 7
    env, _, traj = _rollout(name, 8, 3 * limit + 2, time_limit=limit)
    nxt = traj["nxt"]
    term, trunc = nxt.terminated, nxt.truncated
    lengths = check_time_limit(term, trunc, limit)
    assert trunc.sum() >= 8  # every env truncated at least once (random play rarely ends a game)
    done = term | trunc
    # After an episode end the state is a fresh episode: counters at 0, obs re-encoded.
    np.testing.assert_array_equal(nxt.state.t, np.where(done, 0, lengths))
    np.testing.assert_array_equal(nxt.state.inner.step_count, np.where(done, 0, lengths))
    np.testing.assert_array_equal(nxt.obs[~done], nxt.next_obs[~done])
    assert (nxt.obs[done] != nxt.next_obs[done]).any(axis=-1).all()
    if name != "game_2048":  # the step-count feature: time limit reached, then a fresh 0
        np.testing.assert_allclose(nxt.next_obs[trunc][:, -1], 1.0)
        np.testing.assert_array_equal(nxt.obs[done][:, -1], 0.0)
    # The next step acts on the fresh observation.
    np.testing.assert_array_equal(traj["obs"][1:], nxt.obs[:-1])


@pytest.mark.slow
def test_rubiks_cube_own_time_limit_is_a_truncation():
    """Jumanji ends a RubiksCube episode at 200 steps with a termination; we truncate."""
    _, _, traj = _rollout("rubiks_cube", 4, 201)
    nxt = traj["nxt"]
    assert not nxt.terminated.any()  # random play does not solve a 100-move scramble
    assert nxt.truncated[199].all() and not nxt.truncated[:199].any()
    assert not nxt.truncated[200].any()


@pytest.mark.slow
def test_maze_truncates_at_100_and_terminates_at_target():
    _, _, traj = _rollout("maze", 16, 100)
    nxt = traj["nxt"]
    check_time_limit(nxt.terminated, nxt.truncated, 100)
    assert nxt.truncated.any() and nxt.terminated.any()
    # A termination is reaching the target: reward 1, agent on the target in next_obs.
    np.testing.assert_array_equal(nxt.reward, nxt.terminated.astype(np.float32))
    ch = nxt.next_obs[nxt.terminated][:, :-1].reshape(-1, 10, 10, 3)
    np.testing.assert_array_equal(ch[..., 1], ch[..., 2])


@pytest.mark.slow
def test_maze_termination_on_the_last_step_is_not_a_truncation():
    """Reaching the target on step time_limit is a termination, not a truncation."""
    env = _env("maze")
    es = jax.jit(env.reset)(jax.random.PRNGKey(5))
    inner = es.state.inner
    target = (int(inner.target_position.row), int(inner.target_position.col))
    walls = np.asarray(inner.walls)
    moves = [(-1, 0), (0, 1), (1, 0), (0, -1)]  # up, right, down, left
    for m, (dr, dc) in enumerate(moves):  # a free cell next to the target  # noqa: B007
        r, c = target[0] + dr, target[1] + dc
        if 0 <= r < 10 and 0 <= c < 10 and not walls[r, c]:
            break
    inner = inner.replace(
        agent_position=type(inner.agent_position)(row=jnp.int32(r), col=jnp.int32(c)),
        action_mask=jnp.ones(4, bool),
        step_count=jnp.int32(99),
    )
    state = es.state._replace(inner=inner, t=jnp.int32(99))
    out = jax.jit(env.step)(jax.random.PRNGKey(6), state, jnp.int32((m + 2) % 4))  # step back
    assert bool(out.terminated) and not bool(out.truncated)
    assert float(out.reward) == 1.0
    assert int(out.state.t) == 0 and int(out.state.inner.step_count) == 0
    np.testing.assert_allclose(out.next_obs[-1], 1.0)  # step 100 of 100


# --------------------------------------------------------------------------- action masks


@pytest.mark.slow
@pytest.mark.parametrize("name", MASKED)
def test_masked_actions_are_never_taken(name):
    env, _, traj = _rollout(name, 8, 300)
    mask, action, nxt = traj["mask"], traj["action"], traj["nxt"]
    chosen_legal = np.take_along_axis(mask, action[..., None], axis=-1)[..., 0]
    # A snake can trap itself (no legal move); otherwise the chosen action is always legal.
    assert (chosen_legal | ~mask.any(-1)).all()
    assert (~mask).any()  # some actions were illegal, so the mask mattered
    # The mask is the one jumanji checks legality against.
    np.testing.assert_array_equal(mask, traj["inner_before"].action_mask)
    going_on = ~(nxt.terminated | nxt.truncated)
    if name == "maze":  # a legal move always moves the agent (an illegal one is a no-op)
        before, after = traj["inner_before"].agent_position, nxt.state.inner.agent_position
        moved = (before.row != after.row) | (before.col != after.col)
        assert moved[going_on].all()
    if name == "game_2048":  # a legal move always changes the board
        changed = (traj["inner_before"].board != nxt.state.inner.board).any((-1, -2))
        assert changed[going_on].all()
    if name == "snake":  # dying needs an illegal move, so only a trapped snake dies
        trapped = ~mask.any(-1)
        assert (nxt.terminated <= trapped).all()


@pytest.mark.slow
@pytest.mark.parametrize("name", MASKED)
def test_action_masks_false_gives_all_true_masks(name):
    env, first, traj = _rollout(name, 8, 100, masks=False)
    assert first.action_mask.all()
    assert traj["mask"].all() and traj["nxt"].action_mask.all()
    assert (~traj["inner_before"].action_mask).any()  # jumanji's own mask was not all True


def test_rubiks_cube_has_no_mask():
    _, first, traj = _rollout("rubiks_cube", *SHAPE_ROLLOUT["rubiks_cube"])
    assert first.action_mask.shape == (4, 18) and first.action_mask.all()
    assert traj["nxt"].action_mask.all()


def test_action_masks_option_parsing():
    env = make_env(TASKS["maze"], {"action_masks": "false"})
    mask = jax.jit(env.reset)(jax.random.PRNGKey(0)).action_mask
    assert mask.all()
    with pytest.raises(ValueError, match="action_masks"):
        make_env(TASKS["maze"], {"action_masks": "sometimes"})


# --------------------------------------------------------------------------- rubiks actions


def test_rubiks_cube_action_decoding_covers_all_18_once():
    table = je.multidiscrete_table([6, 1, 3])
    assert table.shape == (18, 3)
    assert sorted(map(tuple, table.tolist())) == list(
        itertools.product(range(6), range(1), range(3))
    )
    for i, row in enumerate(table):  # our index is jumanji's flattened action
        assert int(flatten_action(jnp.asarray(row), cube_size=3)) == i
    env = _env("rubiks_cube")
    assert env.action_space == Discrete(18)


@pytest.mark.slow
def test_rubiks_cube_step_applies_the_decoded_move():
    """Stepping with index i applies jumanji's flat move i (compared on a scrambled cube)."""
    env = _env("rubiks_cube")
    es = jax.jit(env.reset)(jax.random.PRNGKey(3))
    actions = jnp.arange(18, dtype=jnp.int32)
    ours = jax.jit(jax.vmap(env.step, in_axes=(None, None, 0)))(
        jax.random.PRNGKey(0), es.state, actions
    )
    expected = jax.jit(jax.vmap(rotate_cube, in_axes=(None, 0)))(es.state.inner.cube, actions)
    np.testing.assert_array_equal(ours.state.inner.cube, expected)
    assert len({np.asarray(c).tobytes() for c in expected}) == 18  # 18 different moves


# --------------------------------------------------------------------------- fast generators


@pytest.mark.slow
def test_fast_scrambling_generator_matches_jumanji():
    keys = jax.random.split(jax.random.PRNGKey(1), 64)
    ref = jax.jit(jax.vmap(ScramblingGenerator(3, 100)))(keys)
    new = jax.jit(jax.vmap(je.FastScramblingGenerator(3, 100)))(keys)
    np.testing.assert_array_equal(ref.cube, new.cube)
    assert new.cube.dtype == ref.cube.dtype
    np.testing.assert_array_equal(ref.key, new.key)
    np.testing.assert_array_equal(ref.step_count, new.step_count)
    assert len({np.asarray(c).tobytes() for c in new.cube}) == 64  # distinct scrambles


@pytest.mark.slow
def test_fast_maze_generator_matches_jumanji():
    keys = jax.random.split(jax.random.PRNGKey(2), 256)
    ref = jax.jit(jax.vmap(RandomGenerator(10, 10)))(keys)
    new = jax.jit(jax.vmap(je.FastRandomGenerator(10, 10)))(keys)
    np.testing.assert_array_equal(ref.walls, new.walls)
    for a, b in (
        (ref.agent_position, new.agent_position),
        (ref.target_position, new.target_position),
    ):
        np.testing.assert_array_equal(a.row, b.row)
        np.testing.assert_array_equal(a.col, b.col)
    np.testing.assert_array_equal(ref.key, new.key)
    assert len({np.asarray(w).tobytes() for w in new.walls}) > 200  # mazes differ


@pytest.mark.slow
@pytest.mark.parametrize("width,height", [(10, 10), (7, 9), (12, 5), (2, 2)])
def test_fast_generate_maze_matches_jumanji_for_other_sizes(width, height):
    keys = jax.random.split(jax.random.PRNGKey(width * 100 + height), 64)
    ref = jax.jit(jax.vmap(lambda k: maze_generation.generate_maze(width, height, k)))(keys)
    new = jax.jit(jax.vmap(lambda k: je.fast_generate_maze(width, height, k)))(keys)
    np.testing.assert_array_equal(ref, new)


def test_max_maze_splits():
    assert je.max_maze_splits(10, 10) == 17
    assert je.max_maze_splits(1, 10) == 0
    assert je.max_maze_splits(2, 2) == 1
    assert je.max_maze_splits(3, 3) == 1  # one wall leaves two 1-wide chambers


def test_unknown_env_id_raises():
    task = dataclasses.replace(TASKS["maze"], env_id="Sokoban-v0")
    with pytest.raises(ValueError, match="Maze-v0"):
        make_env(task)
