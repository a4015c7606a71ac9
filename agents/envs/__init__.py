"""Environment adapters: ``make_env(task, options)`` builds a runnable :class:`Env`: the library's
environment of the task's id, or what a registered task's factory returns (``studies.custom_tasks``),
wrapped by the adapter of its style."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
from typing import Any

from agents.envs.types import Box, Discrete, Env, EnvStep
from studies import custom_tasks
from studies.hparams import TRUNCATION_MODES
from studies.tasks import TaskSpec


def built(task: TaskSpec) -> Any | None:
    """The env object of a registered task (``task.factory()``), None for a built-in task.
    ValueError: the factory cannot be imported, or fails."""
    if not task.factory:
        return None
    try:
        factory = custom_tasks.resolve(task.factory)
    except custom_tasks.TaskError as e:
        raise ValueError(f"task {task.name}: {e}") from None
    try:
        return factory()
    except Exception as e:
        raise ValueError(
            f"task {task.name}: its factory {task.factory} failed ({type(e).__name__}: {e})"
        ) from e


def source_identity(task: TaskSpec) -> tuple[str, ...]:
    """What else decides a registered task's programs: its factory and its module's source (a
    built-in task's code is in the store's fingerprint already: nothing)."""
    if not task.factory:
        return ()
    module = importlib.import_module(task.factory.partition(":")[0])
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        source = ""
    return (task.factory, hashlib.sha256(source.encode()).hexdigest())


def make_env(task: TaskSpec, options: dict | None = None) -> Env:
    """Build the environment of ``task``.

    ``options`` holds env settings: backend (Brax), action_masks (Jumanji) and truncation (every
    task; default the task's own, else 'terminate'; see ``agents.envs.types``).
    """
    options = dict(options or {})
    truncation = options.setdefault("truncation", task.defaults.get("truncation", "terminate"))
    if truncation not in TRUNCATION_MODES:
        raise ValueError(
            f"unknown truncation {truncation!r}; allowed: {', '.join(TRUNCATION_MODES)}"
        )
    own = built(task)
    if task.source == "gymnax":
        from agents.envs import gymnax_env

        env = gymnax_env.make(task, options, own)
    elif task.source == "brax":
        from agents.envs import brax_env

        env = brax_env.make(task, options, own)
    elif task.source == "jumanji":
        from agents.envs import jumanji_env

        env = jumanji_env.make(task, options, own)
    else:
        raise ValueError(f"unknown environment source {task.source!r}")
    return dataclasses.replace(env, truncation=truncation)


def import_library(task: TaskSpec) -> None:
    """Import the environment classes of ``task`` without building it: what a stored program
    (``agents.program_store``) needs to unpickle its state's types. For gymnax, only the task's
    class's module (``gymnax_env.environment_class``): a plain import would run gymnax's package
    ``__init__`` (seconds of CPU); Brax's and Jumanji's modules import as usual; a registered
    task's factory module."""
    if task.factory:
        importlib.import_module(task.factory.partition(":")[0])
    elif task.source == "gymnax":
        from agents.envs import gymnax_env

        gymnax_env.environment_class(task.env_id)


__all__ = [
    "Box",
    "Discrete",
    "Env",
    "EnvStep",
    "built",
    "import_library",
    "make_env",
    "source_identity",
]
