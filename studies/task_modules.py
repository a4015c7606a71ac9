"""Loading the modules that register tasks of one's own environments (``studies.custom_tasks``).

A module named by ``sweeper --tasks-from`` or ``SWEEPER_TASK_MODULES``, or a ``sweeper.tasks``
entry point, registers its tasks as it is imported. This module loads them once per process and
names them in the environment for the processes started next; it imports nothing of the task
registry, so ``studies.tasks`` can load them the first time it meets a task it does not know.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

ENV_VAR = "SWEEPER_TASK_MODULES"  # modules that register tasks, comma-separated
ENTRY_POINTS = "sweeper.tasks"  # entry points: a module, or a callable of no arguments, to load
_MODULE_PATH = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*$")
_loaded: set[str] = set()  # modules and entry points this process has loaded
_registrations = 0  # tasks registered in this process (``note_registration``)


class TaskError(ValueError):
    """A task that cannot be registered or loaded: one line naming what is wrong and what is allowed."""


def note_registration() -> None:
    """Called by ``custom_tasks.register_task`` for each task it adds."""
    global _registrations
    _registrations += 1


def why(e: BaseException) -> str:
    """An exception as one line: its type and the first line of its message."""
    return f"{type(e).__name__}: {e}".splitlines()[0]


def _load(what: str, load: Callable[[], Any]) -> None:
    """Run ``load`` once per process (an import, whose registrations happen as it runs; an entry
    point that names a callable is called); a failure is one TaskError line naming ``what``."""
    if what in _loaded:
        return
    try:
        loaded = load()
        if callable(loaded) and not isinstance(loaded, type(sys)):
            loaded()
    except TaskError as e:
        raise TaskError(f"{what}: {e}") from None
    except Exception as e:
        raise TaskError(f"{what} cannot be loaded ({why(e)})") from None
    _loaded.add(what)


def load_modules(modules: Iterable[str]) -> None:
    """Import each module (each registers its tasks as it is imported)."""
    for module in modules:
        if not _MODULE_PATH.match(module):
            raise TaskError(f"task module {module!r} is not a module path (e.g. mypkg.tasks)")
        fresh, before = module not in sys.modules, _registrations
        _load(f"task module {module!r}", functools.partial(importlib.import_module, module))
        if fresh and _registrations == before:
            raise TaskError(f"task module {module!r} registered no task (call register_task in it)")


def environment_modules(environ: Mapping[str, str] | None = None) -> list[str]:
    """The modules ``SWEEPER_TASK_MODULES`` names."""
    text = (os.environ if environ is None else environ).get(ENV_VAR, "")
    return [m.strip() for m in text.split(",") if m.strip()]


def load_environment() -> None:
    """Load the modules of ``SWEEPER_TASK_MODULES`` and the ``sweeper.tasks`` entry points."""
    load_modules(environment_modules())
    for ep in importlib.metadata.entry_points(group=ENTRY_POINTS):
        _load(f"entry point {ep.name!r} ({ep.value})", ep.load)


def use_modules(modules: Iterable[str]) -> None:
    """Load ``modules`` and name them in ``SWEEPER_TASK_MODULES``, for the processes started next."""
    modules = list(modules)
    load_modules(modules)
    named = environment_modules()
    os.environ[ENV_VAR] = ",".join(named + [m for m in modules if m not in named])
