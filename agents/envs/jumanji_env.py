"""Jumanji adapter: game_2048 (``Game2048-v1``), snake (``Snake-v1``), rubiks_cube
(``RubiksCube-v0``) and maze (``Maze-v0``), and registered Jumanji-style envs (``make``'s ``own``).
- Time limits: jumanji ends them as terminations, so Snake, RubiksCube and Maze are built with a
  limit never reached (``task.time_limit + 1``), and the adapter counts steps (``JumanjiState.t``)
  and reports ``truncated`` at ``task.time_limit`` (4000 imposed on Game2048 too).
- Observations: flat float32 vectors (``Env.encoder``); under truncation ``drop`` or ``bootstrap``
  the step count over the time limit is appended where jumanji has one. game_2048's board is one-hot
  exponents (288; ``board_encoding='exponents'``: the library's 16 floats).
- Actions: ``action_mask`` is applied only with ``options['action_masks']`` (off, as the paper's
  library); RubiksCube's (face, depth, amount) is flattened to 18 actions in jumanji's order.
- A registered env's observation leaves (``action_mask`` aside) are flattened and concatenated, its
  action spec flattened to one discrete action; its own time limit should lie beyond the task's.
- Auto-reset runs every step under ``vmap``, so the slow RubiksCube and Maze generators are replaced
  by exact re-implementations (same key, same instance; tested).
Encoder sizes, generator details and throughput: docs/decisions/agents.md, "agents/envs/jumanji_env.py".
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any, NamedTuple, cast

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax
import jax.numpy as jnp
import jumanji
import numpy as np
from jumanji.environments.commons.maze_utils import maze_generation
from jumanji.environments.logic.rubiks_cube import utils as cube_utils
from jumanji.environments.logic.rubiks_cube.generator import ScramblingGenerator
from jumanji.environments.routing.maze.generator import RandomGenerator
from jumanji.environments.routing.maze.types import Position
from jumanji.environments.routing.maze.types import State as MazeState

from agents.envs.types import Discrete, Env, EnvStep
from studies.tasks import TaskSpec

if TYPE_CHECKING:
    from jumanji.environments import Game2048, Maze, RubiksCube

ENV_IDS: tuple[str, ...] = ("Game2048-v1", "Snake-v1", "RubiksCube-v0", "Maze-v0")
GAME_2048_EXPONENTS = 18  # one-hot classes 0..17: 2**17 is the largest tile on a 4x4 board


class JumanjiState(NamedTuple):
    """Adapter state: jumanji's state and the step count of the current episode."""

    inner: Any
    t: jax.Array


# --------------------------------------------------------------------------- fast generators


def multidiscrete_table(num_values) -> np.ndarray:
    """[prod(num_values), len(num_values)] int32: row i is flat action i decoded row-major."""
    num_values = [int(v) for v in np.asarray(num_values).reshape(-1)]
    return np.asarray(list(itertools.product(*[range(v) for v in num_values])), np.int32).reshape(
        -1, len(num_values)
    )


@cache
def cube_move_permutations(cube_size: int) -> np.ndarray:
    """[num_moves, 6 * cube_size**2] int32: move m maps a flat cube c to ``c[perms[m]]``.

    Obtained by applying each of jumanji's moves (in its flat action order) to a cube whose
    stickers hold their own indices; every move only moves stickers, so this is exact.
    """
    n = 6 * cube_size * cube_size
    with jax.ensure_compile_time_eval():  # concrete even when first called under a trace
        labels = jnp.arange(n, dtype=jnp.int32).reshape(6, cube_size, cube_size)
        perms = np.stack(
            [
                np.asarray(move(labels)).reshape(-1)
                for move in cube_utils.generate_all_moves(cube_size)
            ]
        )
    assert all(np.array_equal(np.sort(p), np.arange(n)) for p in perms), "moves must permute"
    return perms.astype(np.int32)


class FastScramblingGenerator(ScramblingGenerator):
    """``ScramblingGenerator`` with the scramble applied as sticker permutations (same output)."""

    def __init__(self, cube_size: int, num_scrambles_on_reset: int):
        super().__init__(cube_size=cube_size, num_scrambles_on_reset=num_scrambles_on_reset)
        self.permutations = cube_move_permutations(cube_size)

    def generate_cube(self, key: jax.Array) -> jax.Array:
        actions = self.generate_actions_for_scramble(key=key)
        perms = jnp.asarray(self.permutations)
        n = perms.shape[1]

        def apply(p, a):
            return p.at[perms[a]].get(mode="promise_in_bounds"), None

        p, _ = jax.lax.scan(apply, jnp.arange(n, dtype=jnp.int32), actions)
        # A solved cube holds face f on stickers f*k .. f*k + k - 1 (k = cube_size**2).
        face = p // (self.cube_size * self.cube_size)
        return face.astype(jnp.int8).reshape(6, self.cube_size, self.cube_size)


@cache
def max_maze_splits(width: int, height: int) -> int:
    """Worst-case number of chamber splits of jumanji's recursive-division maze generator."""

    @cache
    def splits(w: int, h: int) -> int:
        if w <= 1 or h <= 1:
            return 0
        if w >= h:  # vertical wall at odd offset d, sub-chambers (d, h) and (w - d - 1, h)
            return 1 + max(splits(d, h) + splits(w - d - 1, h) for d in range(1, w, 2))
        return 1 + max(splits(w, d) + splits(w, h - d - 1) for d in range(1, h, 2))

    return splits(width, height)


def fast_generate_maze(width: int, height: int, key: jax.Array) -> jax.Array:
    """Same maze as ``maze_generation.generate_maze(width, height, key)``, faster under vmap.

    The chamber stack, key splitting and random draws follow jumanji's algorithm step for step
    (the split direction is known before drawing, so only the drawn branch's numbers are drawn,
    which are the same numbers jumanji draws from the same keys); walls are drawn with masks and
    the while loop becomes a fixed number of iterations that do nothing once the stack is empty.
    """
    iters = max_maze_splits(width, height)
    rows = jnp.arange(height)[:, None]
    cols = jnp.arange(width)[None, :]
    maze = jnp.zeros((height, width), jnp.int8)
    # Each split pops one chamber and pushes at most two: depth <= 1 + iters; one spare row
    # takes the unconditional writes of chambers that are not pushed.
    stack = (
        jnp.zeros((iters + 2, 4), jnp.int32).at[0].set(jnp.array([0, 0, width, height], jnp.int32))
    )

    def body(_, carry):
        maze, stack, size, key = carry
        active = size > 0
        top = jnp.maximum(size - 1, 0)
        x, y, w, h = stack[top]
        next_key, wall_key, passage_key = jax.random.split(key, 3)
        vertical_wall = w >= h  # jumanji's split_horizontally
        d = maze_generation.random_odd(wall_key, jnp.where(vertical_wall, w, h))
        p = maze_generation.random_even(passage_key, jnp.where(vertical_wall, h, w))
        v = (cols == x + d) & (rows >= y) & (rows < y + h) & (rows != y + p)
        hz = (rows == y + d) & (cols >= x) & (cols < x + w) & (cols != x + p)
        wall = active & jnp.where(vertical_wall, v, hz)
        maze = jnp.where(wall, jnp.int8(maze_generation.WALL), maze)
        first = jnp.where(vertical_wall, jnp.stack([x, y, d, h]), jnp.stack([x, y, w, d]))
        second = jnp.where(
            vertical_wall,
            jnp.stack([x + d + 1, y, w - d - 1, h]),
            jnp.stack([x, y + d + 1, w, h - d - 1]),
        )
        new_size = top
        for chamber in (first, second):
            stack = stack.at[new_size].set(chamber)
            new_size = new_size + ((chamber[2] > 1) & (chamber[3] > 1)).astype(jnp.int32)
        size = jnp.where(active, new_size, size)
        key = jnp.where(active, next_key, key)
        return maze, stack, size, key

    maze, *_ = jax.lax.fori_loop(0, iters, body, (maze, stack, jnp.int32(1), key))
    return maze


class FastRandomGenerator(RandomGenerator):
    """Maze ``RandomGenerator`` using :func:`fast_generate_maze` (same output for the same key)."""

    def __call__(self, key: jax.Array) -> MazeState:
        key, maze_key, agent_key = jax.random.split(key, 3)
        walls = fast_generate_maze(self.num_cols, self.num_rows, maze_key).astype(bool)
        start_and_target = jax.random.choice(
            agent_key,
            jnp.arange(self.num_rows * self.num_cols),
            (2,),
            replace=False,
            p=~walls.flatten(),
        )
        (agent_row, target_row), (agent_col, target_col) = jnp.divmod(
            start_and_target, self.num_cols
        )
        return MazeState(
            agent_position=Position(row=agent_row, col=agent_col),
            target_position=Position(row=target_row, col=target_col),
            walls=walls,
            action_mask=None,
            key=key,
            step_count=jnp.array(0, jnp.int32),
        )


# --------------------------------------------------------------------------- per-task builders


@dataclass(frozen=True)
class _Spec:
    env: Any
    encoder: str
    obs_dim: int
    num_actions: int
    encode: Callable[[Any], jax.Array]
    mask: Callable[[Any], jax.Array] | None  # legal actions of an observation, None: no mask
    env_action: Callable[[jax.Array], jax.Array]


def _identity(a: jax.Array) -> jax.Array:
    return jnp.asarray(a, jnp.int32)


def _with_step_count(features: jax.Array, obs, time_limit: int, on: bool) -> jax.Array:
    """``features`` with ``step_count / time_limit`` appended when ``on``."""
    if not on:
        return features
    return jnp.concatenate([features, jnp.asarray(obs.step_count, jnp.float32)[None] / time_limit])


def _game_2048(time_limit: int, step_count: bool, board: str = "one_hot") -> _Spec:
    env = cast(
        "Game2048", jumanji.make("Game2048-v1")
    )  # the registry types its envs as Environment
    size = env.board_size
    if board == "exponents":  # as the paper's library: the board's exponents, flattened, as floats
        return _Spec(
            env,
            "board_exponents",
            size * size,
            4,
            lambda obs: jnp.asarray(obs.board, jnp.float32).reshape(-1),
            lambda obs: obs.action_mask,
            _identity,
        )
    if board != "one_hot":
        raise ValueError(f"board_encoding {board!r} is not allowed; allowed: one_hot, exponents")

    def encode(obs) -> jax.Array:
        return jax.nn.one_hot(obs.board, GAME_2048_EXPONENTS, dtype=jnp.float32).reshape(-1)

    return _Spec(
        env,
        "board_one_hot",
        size * size * GAME_2048_EXPONENTS,
        4,
        encode,
        lambda obs: obs.action_mask,
        _identity,
    )


def _snake(time_limit: int, step_count: bool) -> _Spec:
    env = jumanji.make("Snake-v1", time_limit=time_limit + 1)
    # jumanji's Spec sets its children as attributes at run time; its types do not declare them
    grid = int(np.prod(env.observation_spec.grid.shape))  # type: ignore[attr-defined]

    def encode(obs) -> jax.Array:
        return _with_step_count(
            jnp.asarray(obs.grid, jnp.float32).reshape(-1), obs, time_limit, step_count
        )

    return _Spec(
        env, "grid_flatten", grid + step_count, 4, encode, lambda obs: obs.action_mask, _identity
    )


def _rubiks_cube(time_limit: int, step_count: bool) -> _Spec:
    default = cast("RubiksCube", jumanji.make("RubiksCube-v0"))
    scrambling = default.generator
    assert isinstance(scrambling, ScramblingGenerator)  # RubiksCube-v0's default generator
    generator = FastScramblingGenerator(scrambling.cube_size, scrambling.num_scrambles_on_reset)
    env = jumanji.make("RubiksCube-v0", generator=generator, time_limit=time_limit + 1)
    stickers = int(np.prod(env.observation_spec.cube.shape))  # type: ignore[attr-defined]
    table = jnp.asarray(multidiscrete_table(env.action_spec.num_values))

    def encode(obs) -> jax.Array:
        colours = jax.nn.one_hot(obs.cube, 6, dtype=jnp.float32).reshape(-1)
        return _with_step_count(colours, obs, time_limit, step_count)

    return _Spec(
        env,
        "sticker_one_hot",
        stickers * 6 + step_count,
        int(table.shape[0]),
        encode,
        None,
        lambda a: table[a],
    )


def _maze(time_limit: int, step_count: bool) -> _Spec:
    default = cast("Maze", jumanji.make("Maze-v0"))
    generator = FastRandomGenerator(default.num_rows, default.num_cols)
    env = cast("Maze", jumanji.make("Maze-v0", generator=generator, time_limit=time_limit + 1))
    rows, cols = env.num_rows, env.num_cols
    r = jnp.arange(rows)[:, None]
    c = jnp.arange(cols)[None, :]

    def encode(obs) -> jax.Array:
        agent = (r == obs.agent_position.row) & (c == obs.agent_position.col)
        target = (r == obs.target_position.row) & (c == obs.target_position.col)
        channels = jnp.stack([obs.walls, agent, target], axis=-1).astype(jnp.float32)
        return _with_step_count(channels.reshape(-1), obs, time_limit, step_count)

    return _Spec(
        env,
        "maze_channels",
        rows * cols * 3 + step_count,
        4,
        encode,
        lambda obs: obs.action_mask,
        _identity,
    )


def _own(env: Any, name: str) -> _Spec:
    """A registered Jumanji-style env: observations flattened (``_own_encoder``), the action spec's
    values flattened to one discrete action, the observation's ``action_mask`` where it has one."""
    missing = [
        a for a in ("reset", "step", "observation_spec", "action_spec") if not hasattr(env, a)
    ]
    if missing:
        raise ValueError(
            f"task {name}: its factory's env is not Jumanji-style (no {', '.join(missing)}); a "
            "Jumanji-style env has reset, step, observation_spec, action_spec"
        )
    num_values = getattr(env.action_spec, "num_values", None)
    if num_values is None:
        raise ValueError(
            f"task {name}: action spec {env.action_spec!r} is not supported; allowed: a discrete "
            "or multi-discrete spec (num_values)"
        )
    table = jnp.asarray(multidiscrete_table(num_values))
    discrete = np.asarray(num_values).ndim == 0
    _, timestep = jax.eval_shape(env.reset, jax.random.key(0))
    size = sum(int(np.prod(leaf.shape)) for leaf in _features(timestep.observation))
    has_mask = getattr(timestep.observation, "action_mask", None) is not None

    def encode(obs) -> jax.Array:
        flat = [jnp.asarray(x, jnp.float32).reshape(-1) for x in _features(obs)]
        return jnp.concatenate(flat)

    return _Spec(
        env,
        "flatten",
        size,
        int(table.shape[0]),
        encode,
        (lambda obs: jnp.asarray(obs.action_mask).reshape(-1)) if has_mask else None,
        _identity if discrete else (lambda a: table[a]),
    )


def _features(obs) -> list:
    """The leaves of an observation that the network sees: all but its ``action_mask``."""
    if hasattr(obs, "_replace") and hasattr(obs, "action_mask"):
        obs = obs._replace(action_mask=None)
    return jax.tree.leaves(obs)


_BUILDERS: dict[str, Callable[[int, bool], _Spec]] = {
    "Game2048-v1": _game_2048,
    "Snake-v1": _snake,
    "RubiksCube-v0": _rubiks_cube,
    "Maze-v0": _maze,
}


def _as_bool(value: Any, name: str) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
        return value.strip().lower() in ("true", "1")
    raise ValueError(f"option {name} must be a boolean, got {value!r}")


def _select(done: jax.Array, fresh, old):
    """``fresh`` where ``done`` else ``old``, leaf by leaf, keeping ``fresh``'s dtypes."""
    return jax.tree.map(lambda f, o: jnp.where(done, f, o).astype(f.dtype), fresh, old)


def make(task: TaskSpec, options: dict, own: object | None = None) -> Env:
    """The jumanji env of ``task.env_id``, or ``own`` (a registered task's env object)."""
    if own is None and task.env_id not in _BUILDERS:
        raise ValueError(f"unsupported jumanji env {task.env_id!r}; allowed: {', '.join(ENV_IDS)}")
    time_limit = int(task.time_limit)
    if time_limit < 1:
        raise ValueError(f"time_limit must be positive, got {time_limit}")
    step_count = options.get("truncation", "terminate") != "terminate"
    if own is not None:
        spec = _own(own, task.name)
    elif task.env_id == "Game2048-v1":
        spec = _game_2048(time_limit, step_count, options.get("board_encoding", "one_hot"))
    else:
        spec = _BUILDERS[task.env_id](time_limit, step_count)
    env = spec.env
    use_masks = _as_bool(options.get("action_masks", False), "action_masks")
    all_legal = jnp.ones((spec.num_actions,), dtype=bool)
    false = jnp.zeros((), bool)

    def mask_of(obs) -> jax.Array:
        if spec.mask is None or not use_masks:
            return all_legal
        return jnp.asarray(spec.mask(obs), bool).reshape((spec.num_actions,))

    def reset(key: jax.Array) -> EnvStep:
        inner, timestep = env.reset(key)
        o = spec.encode(timestep.observation)
        state = JumanjiState(inner, jnp.zeros((), jnp.int32))
        return EnvStep(
            state, o, jnp.zeros((), jnp.float32), false, false, o, mask_of(timestep.observation)
        )

    def transition(state: JumanjiState, action: jax.Array):
        inner, timestep = env.step(state.inner, spec.env_action(action))
        t = state.t + 1
        terminated = jnp.asarray(timestep.last(), bool)
        truncated = (t >= time_limit) & ~terminated
        return inner, timestep, t, terminated, truncated

    def episode_step(key: jax.Array, state: JumanjiState, action: jax.Array) -> EnvStep:
        inner, timestep, t, terminated, truncated = transition(state, action)
        next_obs = spec.encode(timestep.observation)
        return EnvStep(
            JumanjiState(inner, jnp.where(terminated | truncated, 0, t).astype(jnp.int32)),
            next_obs,
            jnp.asarray(timestep.reward, jnp.float32),
            terminated,
            truncated,
            next_obs,
            mask_of(timestep.observation),
        )

    def step(key: jax.Array, state: JumanjiState, action: jax.Array) -> EnvStep:
        inner, timestep, t, terminated, truncated = transition(state, action)
        done = terminated | truncated
        next_obs = spec.encode(timestep.observation)
        fresh_inner, fresh_timestep = env.reset(key)
        return EnvStep(
            JumanjiState(
                _select(done, fresh_inner, inner), jnp.where(done, 0, t).astype(jnp.int32)
            ),
            jnp.where(done, spec.encode(fresh_timestep.observation), next_obs),
            jnp.asarray(timestep.reward, jnp.float32),
            terminated,
            truncated,
            next_obs,
            jnp.where(done, mask_of(fresh_timestep.observation), mask_of(timestep.observation)),
        )

    return Env(
        task.name,
        task.env_id,
        (spec.obs_dim,),
        Discrete(spec.num_actions),
        time_limit,
        reset,
        step,
        spec.encoder,
        episode_step=episode_step,
    )
