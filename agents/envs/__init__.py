"""Environment adapters: ``make_env(task, options)`` builds a runnable :class:`Env`."""

from __future__ import annotations

import dataclasses

from agents.envs.types import Box, Discrete, Env, EnvStep
from studies.hparams import TRUNCATION_MODES
from studies.tasks import TaskSpec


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
    if task.source == "gymnax":
        from agents.envs import gymnax_env

        env = gymnax_env.make(task, options)
    elif task.source == "brax":
        from agents.envs import brax_env

        env = brax_env.make(task, options)
    elif task.source == "jumanji":
        from agents.envs import jumanji_env

        env = jumanji_env.make(task, options)
    else:
        raise ValueError(f"unknown environment source {task.source!r}")
    return dataclasses.replace(env, truncation=truncation)


def import_library(task: TaskSpec) -> None:
    """Import the environment classes of ``task`` without building it: what a stored program
    (``agents.program_store``) needs to unpickle its state's types. For gymnax, only the task's
    class's module (``gymnax_env.environment_class``): a plain import would run gymnax's package
    ``__init__`` (seconds of CPU); Brax's and Jumanji's modules import as usual."""
    if task.source == "gymnax":
        from agents.envs import gymnax_env

        gymnax_env.environment_class(task.env_id)


__all__ = ["Box", "Discrete", "Env", "EnvStep", "import_library", "make_env"]
