"""The task registry: the paper's 14 tasks plus the ``cartpole`` sanity task.

Declarative only (no JAX): which environment backs each task, its suite, its default network and
its time limit, and the suites themselves (their labels, which are aggregated). ``agents.envs``
turns a TaskSpec into a runnable environment. A new task of an existing source is an entry here
(and in ``SHAPES``); a task of the researcher's own environment is registered from outside the
repository (``studies.custom_tasks``) into ``TASKS``. docs/DESIGN.md, "Adding a task".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

Suite = Literal["brax", "jumanji", "minatar", "sanity"]


@dataclass(frozen=True)
class SuiteSpec:
    """One suite of tasks: its name everywhere, its label in figures and tables, and whether the
    report aggregates it with rliable (the paper's three are; the sanity task is per-task only)."""

    name: str
    label: str
    aggregated: bool = True


# in the order the report shows them
SUITE_REGISTRY: tuple[SuiteSpec, ...] = (
    SuiteSpec("brax", "Brax"),
    SuiteSpec("jumanji", "Jumanji"),
    SuiteSpec("minatar", "MinAtar"),
    SuiteSpec("sanity", "Sanity check (CartPole)", aggregated=False),
)
SUITE_BY_NAME: dict[str, SuiteSpec] = {s.name: s for s in SUITE_REGISTRY}
SUITES: tuple[str, ...] = tuple(
    s.name for s in SUITE_REGISTRY if s.aggregated
)  # the paper's suites
SUITE_ORDER: tuple[str, ...] = tuple(s.name for s in SUITE_REGISTRY)


@dataclass(frozen=True)
class TaskSpec:
    """One task.

    name: the task name used everywhere (CLI, database, reports).
    suite: 'brax' | 'jumanji' | 'minatar', 'sanity' for cartpole (outside the suites), or a
      registered task's own suite (``studies.custom_tasks``).
    source: which adapter builds it: 'gymnax' | 'brax' | 'jumanji' (a factory's env: its style).
    env_id: the id in that library (a registered task: its factory).
    time_limit: episode length in steps at which episodes are truncated (not terminated).
    num_layers, hidden_size: default MLP for actor and critic (ReLU; ``activation`` in studies.hparams).
    defaults: task-specific overrides of the library hyperparameter defaults.
    factory: '' (the library's env of ``env_id``), or 'module:attr', a callable of no arguments
      returning an env object of ``source``'s style (a registered task).
    """

    name: str
    suite: Suite | str
    source: Literal["gymnax", "brax", "jumanji"]
    env_id: str
    time_limit: int
    num_layers: int
    hidden_size: int
    defaults: dict[str, Any] = field(default_factory=dict)
    note: str = ""
    factory: str = ""

    @property
    def continuous(self) -> bool:
        return self.source == "brax"


def _minatar(name: str, env_id: str, time_limit: int = 1000) -> TaskSpec:
    return TaskSpec(name, "minatar", "gymnax", env_id, time_limit, 2, 256)


def _brax(name: str) -> TaskSpec:
    # Stoix's Brax wrapper gives a time limit discount 1 (a truncation), and its 2024 ff_ppo masks
    # the truncated step out of GAE: truncation 'drop' (agents/envs/types.py).
    return TaskSpec(name, "brax", "brax", name, 1000, 4, 256, defaults={"truncation": "drop"})


def _jumanji(name: str, env_id: str, time_limit: int) -> TaskSpec:
    return TaskSpec(name, "jumanji", "jumanji", env_id, time_limit, 2, 256)


TASKS: dict[str, TaskSpec] = {
    t.name: t
    for t in (
        TaskSpec(
            "cartpole",
            "sanity",
            "gymnax",
            "CartPole-v1",
            500,
            2,
            64,
            defaults={
                "num_envs": 16,
                "rollout_length": 64,
                "num_minibatches": 4,
                "num_epochs": 4,
                "actor_lr": 1e-3,
                "critic_lr": 1e-3,
                "max_grad_norm": 0.5,
                "ent_coef": 0.01,
            },
            note="sanity task, outside the suites",
        ),
        _minatar("asterix", "Asterix-MinAtar"),
        _minatar("breakout", "Breakout-MinAtar"),
        _minatar("freeway", "Freeway-MinAtar", 2500),
        _minatar("space_invaders", "SpaceInvaders-MinAtar"),
        _brax("ant"),
        _brax("halfcheetah"),
        _brax("hopper"),
        _brax("humanoid"),
        _brax("humanoidstandup"),
        _brax("walker2d"),
        _jumanji("game_2048", "Game2048-v1", 4000),
        _jumanji("snake", "Snake-v1", 4000),
        _jumanji("rubiks_cube", "RubiksCube-v0", 200),
        _jumanji("maze", "Maze-v0", 100),
    )
}


BUILT_IN: frozenset[str] = frozenset(TASKS)  # the names a registered task may not take


def get(name: str) -> TaskSpec:
    """The task called ``name``; raises KeyError naming the allowed tasks. An unknown name first
    loads the task modules this process's environment names (``studies.task_modules``), so that
    a worker process knows the tasks its coordinator was given."""
    if name not in TASKS:
        from studies import task_modules

        try:
            task_modules.load_environment()
        except task_modules.TaskError as e:
            raise KeyError(str(e)) from None
    try:
        return TASKS[name]
    except KeyError:
        raise KeyError(f"unknown task {name!r}; allowed: {', '.join(TASKS)}") from None


def in_suite(suite: str) -> tuple[TaskSpec, ...]:
    return tuple(t for t in TASKS.values() if t.suite == suite)


@dataclass(frozen=True)
class EnvShape:
    """What a task's environment looks like with the default options (no environment is built).

    obs_shape: the encoded observation the network sees, e.g. (400,) for MinAtar's 10x10x4 grid.
    action: 'discrete(N)' or 'box(D, [low, high])'.
    encoder: how the adapter turns the raw observation into ``obs_shape``.
    ``tests/studies/test_tasks.py`` builds every environment and keeps this table true.
    """

    obs_shape: tuple[int, ...]
    action: str
    encoder: str


SHAPES: dict[str, EnvShape] = {
    "cartpole": EnvShape((4,), "discrete(2)", "flatten"),
    "asterix": EnvShape((400,), "discrete(5)", "flatten"),
    "breakout": EnvShape((400,), "discrete(3)", "flatten"),
    "freeway": EnvShape((700,), "discrete(3)", "flatten"),
    "space_invaders": EnvShape((600,), "discrete(4)", "flatten"),
    "ant": EnvShape((27,), "box(8, [-1, 1])", "flatten"),
    "halfcheetah": EnvShape((17,), "box(6, [-1, 1])", "flatten"),
    "hopper": EnvShape((11,), "box(3, [-1, 1])", "flatten"),
    "humanoid": EnvShape((244,), "box(17, [-1, 1])", "flatten"),
    "humanoidstandup": EnvShape((244,), "box(17, [-1, 1])", "flatten"),
    "walker2d": EnvShape((17,), "box(6, [-1, 1])", "flatten"),
    "game_2048": EnvShape((288,), "discrete(4)", "board_one_hot"),
    "snake": EnvShape((720,), "discrete(4)", "grid_flatten"),
    "rubiks_cube": EnvShape((324,), "discrete(18)", "sticker_one_hot"),
    "maze": EnvShape((300,), "discrete(4)", "maze_channels"),
}
