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
        raise ValueError(f"unknown truncation {truncation!r}; allowed: {', '.join(TRUNCATION_MODES)}")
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


__all__ = ["Box", "Discrete", "Env", "EnvStep", "make_env"]
