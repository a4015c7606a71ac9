"""Tasks of the researcher's own environments, registered from outside the repository.

:func:`register_task` adds a task to ``studies.tasks.TASKS`` beside the built-in ones (whose names
it may not take): a factory ``"module:attr"`` (a callable of no arguments returning a gymnax-,
Brax- or Jumanji-style env object, which ``agents.envs`` wraps; its shapes are read from the env),
its style, time limit, suite, default network and default hyperparameters, all checked here.

A module that registers tasks when imported is loaded by :func:`use_modules` (``sweeper
--tasks-from MODULE``), which also names it in ``SWEEPER_TASK_MODULES``: worker processes inherit
that variable, and every process loads its modules and the ``sweeper.tasks`` entry points
(:func:`load_environment`) the first time it looks up a task it does not know. A job also carries
its task's spec, which a worker adopts (:func:`adopt`). Pure Python: no environment is built here.
docs/DESIGN.md, "Adding a task".
"""

from __future__ import annotations

import importlib
import importlib.metadata
import re
from collections.abc import Callable, Mapping
from typing import Any, cast

from studies import hparams as H
from studies import task_modules
from studies import tasks as T

STYLES: tuple[str, ...] = ("gymnax", "brax", "jumanji")
NAME = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")
_NAME_RULE = "lowercase letters, digits, '_', '.', '-' (at most 64, no '/')"

TaskError = task_modules.TaskError


def factory_path(factory: str | Callable[[], Any]) -> str:
    """``factory`` as ``"module:attr"``: a callable must be importable by that name (a module-level
    function or class of a module other than ``__main__``), so that every process can import it."""
    if isinstance(factory, str):
        return factory
    module, qualname = getattr(factory, "__module__", None), getattr(factory, "__qualname__", "")
    if not callable(factory) or not module or module == "__main__" or "<" in qualname:
        raise TaskError(
            f"factory {factory!r} cannot be imported by name; allowed: 'module:attr', or a "
            "module-level function or class of an importable module (not __main__, a lambda or a "
            "nested function)"
        )
    return f"{module}:{qualname}"


def resolve(path: str) -> Callable[[], Any]:
    """The callable that ``"module:attr"`` names (its module imported); TaskError says why not."""
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise TaskError(f"factory {path!r} is not 'module:attr' (e.g. 'mypkg.envs:make')")
    try:
        target: Any = importlib.import_module(module)
    except Exception as e:
        raise TaskError(
            f"factory {path!r}: module {module!r} cannot be imported ({_why(e)})"
        ) from None
    for part in attr.split("."):
        if not hasattr(target, part):
            raise TaskError(
                f"factory {path!r}: module {module!r} has no attribute {attr!r} (define it before "
                "register_task when the module registers its own factory)"
            )
        target = getattr(target, part)
    if not callable(target):
        raise TaskError(f"factory {path!r} is not callable; allowed: a callable of no arguments")
    return target


_why = task_modules.why


def _suite(suite: str, label: str | None) -> T.SuiteSpec:
    """A registered task's suite, checked: a new one is per task in the report (not aggregated)."""
    if not NAME.match(suite):
        raise TaskError(f"suite {suite!r} is not allowed; allowed: {_NAME_RULE}")
    known = T.SUITE_BY_NAME.get(suite)
    if known is not None and any(s.name == suite for s in T.SUITE_REGISTRY):
        raise TaskError(
            f"suite {suite!r} is a built-in suite (its aggregates are the paper's); allowed: a "
            f"suite of your own, not {', '.join(T.SUITE_ORDER)}"
        )
    if known is not None and label is not None and known.label != label:
        raise TaskError(f"suite {suite!r} is registered with label {known.label!r}, not {label!r}")
    return known or T.SuiteSpec(suite, label or suite, aggregated=False)


def _defaults(name: str, suite: str, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """``defaults`` validated as ``--set`` values of a task of ``suite``."""
    allowed = {h.name for h in H.applicable(suite, name)}
    out: dict[str, Any] = {}
    for key, value in defaults.items():
        if key not in allowed:
            raise TaskError(
                f"default {key!r} of task {name!r} is not a hyperparameter of its suite; allowed: "
                f"{', '.join(sorted(allowed))}"
            )
        spec = H.BY_NAME[key]
        try:
            out[key] = spec.parse(value) if isinstance(value, str) else spec.validate(value)
        except ValueError as e:
            raise TaskError(f"task {name!r}: {e}") from None
    return out


def register_task(
    name: str,
    factory: str | Callable[[], Any],
    style: str,
    time_limit: int,
    *,
    suite: str = "custom",
    suite_label: str | None = None,
    num_layers: int = 2,
    hidden_size: int = 64,
    defaults: Mapping[str, Any] | None = None,
    note: str = "",
) -> T.TaskSpec:
    """Register task ``name``: ``factory()`` returns its env, of ``style`` (``STYLES``); episodes
    are truncated at ``time_limit`` steps; ``suite`` (label ``suite_label``) groups it in the
    report; ``num_layers`` x ``hidden_size`` is its default MLP; ``defaults`` override library
    hyperparameter defaults. Registering the same task again is a no-op; anything else already
    named ``name`` is refused. Raises TaskError (one line); returns the task's spec."""
    if not isinstance(name, str) or not NAME.match(name):
        raise TaskError(f"task name {name!r} is not allowed; allowed: {_NAME_RULE}")
    if name in T.BUILT_IN:
        raise TaskError(
            f"task {name!r} is a built-in task; allowed: a name not among {', '.join(sorted(T.BUILT_IN))}"
        )
    if style not in STYLES:
        raise TaskError(
            f"style {style!r} of task {name!r} is not allowed; allowed: {', '.join(STYLES)}"
        )
    path = factory_path(factory)
    resolve(path)
    values = {"time_limit": time_limit, "num_layers": num_layers, "hidden_size": hidden_size}
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise TaskError(
                f"{key} {value!r} of task {name!r} is not allowed; allowed: a positive integer"
            )
    for key in ("num_layers", "hidden_size"):
        try:
            H.BY_NAME[key].validate(values[key])
        except ValueError as e:
            raise TaskError(f"task {name!r}: {e}") from None
    suite_spec = _suite(suite, suite_label)
    spec = T.TaskSpec(
        name,
        suite,
        cast(Any, style),  # one of STYLES (checked above)
        path,
        time_limit,
        num_layers,
        hidden_size,
        defaults=_defaults(name, suite, defaults or {}),
        note=note,
        factory=path,
    )
    known = T.TASKS.get(name)
    if known is not None and known != spec:
        raise TaskError(
            f"task {name!r} is registered already (factory {known.factory}, style {known.source}, "
            "other settings); allowed: the same registration again, or another name"
        )
    T.SUITE_BY_NAME.setdefault(suite, suite_spec)
    T.TASKS[name] = spec
    task_modules.note_registration()
    return spec


def adopt(spec: T.TaskSpec) -> None:
    """Know ``spec`` (a job's task, from another process) when no task here has its name."""
    if spec.factory and spec.name not in T.TASKS:
        load_environment()
        T.TASKS.setdefault(spec.name, spec)


# the loading of task modules, where the callers of this module expect it
use_modules = task_modules.use_modules
load_modules = task_modules.load_modules
load_environment = task_modules.load_environment
environment_modules = task_modules.environment_modules
ENV_VAR = task_modules.ENV_VAR
