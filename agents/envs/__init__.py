"""Environment adapters: ``make_env(task, options)`` builds a runnable :class:`Env`."""

from __future__ import annotations

from agents.envs.types import Box, Discrete, Env, EnvStep
from studies.tasks import TaskSpec


def make_env(task: TaskSpec, options: dict | None = None) -> Env:
    """Build the environment of ``task``. ``options`` holds env settings (backend, action_masks)."""
    options = dict(options or {})
    if task.source == "gymnax":
        from agents.envs import gymnax_env

        return gymnax_env.make(task, options)
    if task.source == "brax":
        from agents.envs import brax_env

        return brax_env.make(task, options)
    if task.source == "jumanji":
        from agents.envs import jumanji_env

        return jumanji_env.make(task, options)
    raise ValueError(f"unknown environment source {task.source!r}")


__all__ = ["Box", "Discrete", "Env", "EnvStep", "make_env"]
