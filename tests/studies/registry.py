"""The task registry as built in, for the duration of a test that registers tasks of its own.

``studies.tasks.TASKS`` and ``SUITE_BY_NAME`` are emptied of registered entries and restored in
place (modules that imported them by name hold the same objects), with the modules loaded and
``SWEEPER_TASK_MODULES`` as they were.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from studies import task_modules
from studies import tasks as T


@contextlib.contextmanager
def built_in_only() -> Iterator[None]:
    saved = (
        dict(T.TASKS),
        dict(T.SUITE_BY_NAME),
        set(task_modules._loaded),
        os.environ.get(task_modules.ENV_VAR),
    )
    for name in [n for n in T.TASKS if n not in T.BUILT_IN]:
        del T.TASKS[name]
    for name in [n for n in T.SUITE_BY_NAME if n not in T.SUITE_ORDER]:
        del T.SUITE_BY_NAME[name]
    task_modules._loaded.clear()
    os.environ.pop(task_modules.ENV_VAR, None)
    try:
        yield
    finally:
        tasks, suites, loaded, modules = saved
        T.TASKS.clear()
        T.TASKS.update(tasks)
        T.SUITE_BY_NAME.clear()
        T.SUITE_BY_NAME.update(suites)
        task_modules._loaded.clear()
        task_modules._loaded.update(loaded)
        if modules is None:
            os.environ.pop(task_modules.ENV_VAR, None)
        else:
            os.environ[task_modules.ENV_VAR] = modules
