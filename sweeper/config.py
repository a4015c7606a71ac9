"""Resolve a run's full configuration from task, method, preset and user overrides.

Order: library defaults (studies.hparams) < task defaults < paper values (``--hparams paper``)
< the method's outer values < ``--set name=value``. Every value is validated against the
hyperparameter table; errors are :class:`UsageError` with a one-line message.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from studies import coopt as C
from studies import hparams as H
from studies import methods as M
from studies import presets, tasks
from studies.presets import Preset
from studies.tasks import TaskSpec
from sweeper.errors import UsageError

# Keys of a resolved configuration that describe the budget, not a hyperparameter.
ENV_OPTION_NAMES = ("backend", "action_masks", "board_encoding", "truncation")
BUDGET_KEYS = ("total_timesteps", "num_evals", "eval_episodes", "final_eval_episodes")


@dataclass(frozen=True)
class RunConfig:
    """Everything one agent's training needs, as plain data.

    values: every hyperparameter that applies to the task (name -> value), including static
      ones (num_envs, ..., num_layers, hidden_size, backend/action_masks where they apply).
    """

    task: TaskSpec
    method: str
    preset: Preset
    total_timesteps: int
    values: dict[str, Any]

    def hyperparameters(self) -> dict[str, Any]:
        """Every value used, as recorded in the database and the --json output."""
        out = dict(self.values)
        out.update(
            total_timesteps=self.total_timesteps,
            num_evals=self.preset.num_evals,
            eval_episodes=self.preset.eval_episodes,
            final_eval_episodes=self.preset.final_eval_episodes,
            preset=self.preset.name,
        )
        return out


def get_task(name: str) -> TaskSpec:
    try:
        return tasks.get(name)
    except KeyError as e:
        raise UsageError(e.args[0]) from None


def get_preset(name: str) -> Preset:
    try:
        return presets.get(name)
    except KeyError as e:
        raise UsageError(e.args[0]) from None


def get_method(name: str) -> str:
    """A method a run may have: the registry's, or a co-optimised variant (``studies.coopt``)."""
    try:
        return C.get(name).name
    except KeyError as e:
        raise UsageError(e.args[0]) from None


def _check_name(name: str, task: TaskSpec, allowed: set[str]) -> H.HParamSpec:
    """The spec of an overridden hyperparameter; unknown names and ones that do not apply to ``task`` are errors."""
    if name not in H.BY_NAME:
        raise UsageError(
            f"unknown hyperparameter {name!r}; allowed: {', '.join(h.name for h in H.applicable(task.suite, task.name))}"
        )
    if name not in allowed:
        spec = H.BY_NAME[name]
        where = ", ".join(spec.tasks) if spec.tasks else f"{', '.join(spec.suites or ())} tasks"
        raise UsageError(
            f"{name} does not apply to task {task.name} (suite {task.suite}); it applies to {where}"
        )
    return H.BY_NAME[name]


def parse_sets(items: Iterable[str], task: TaskSpec) -> dict[str, Any]:
    """Parse ``name=value`` strings; unknown names, bad values or inapplicable ones are errors."""
    out: dict[str, Any] = {}
    allowed = {h.name for h in H.applicable(task.suite, task.name)}
    for item in items:
        if "=" not in item:
            raise UsageError(
                f"--set {item!r} is not name=value; names: {', '.join(sorted(allowed))}"
            )
        name, text = (s.strip() for s in item.split("=", 1))
        spec = _check_name(name, task, allowed)
        try:
            out[name] = spec.parse(text)
        except ValueError as e:
            raise UsageError(str(e)) from None
    return out


def check_sets(overrides: Mapping[str, Any], task: TaskSpec) -> dict[str, Any]:
    """``parse_sets`` for overrides given as a mapping name -> value (``sweeper.api.train``), with
    the same messages: a string value is parsed as ``--set name=value`` would parse it, any other
    is validated as it is (``0.5``, ``True``, ``64``)."""
    out: dict[str, Any] = {}
    allowed = {h.name for h in H.applicable(task.suite, task.name)}
    for name, value in overrides.items():
        spec = _check_name(str(name), task, allowed)
        try:
            out[spec.name] = spec.parse(value) if isinstance(value, str) else spec.validate(value)
        except ValueError as e:
            raise UsageError(str(e)) from None
    return out


def base_values(task: TaskSpec, source: str = "default") -> dict[str, Any]:
    """Library defaults with the task's overrides, or the paper's tuned base row (source='paper')."""
    values = {h.name: h.default for h in H.applicable(task.suite, task.name)}
    values.update(num_layers=task.num_layers, hidden_size=task.hidden_size)
    values.update(task.defaults)
    if source == "paper":
        from studies import reference

        try:
            values.update(reference.paper_hparams(task.name, "baseline"))
        except KeyError as e:
            raise UsageError(e.args[0]) from None
    elif source != "default":
        raise UsageError(f"--hparams {source!r} is not allowed; allowed: default, paper")
    return values


def resolve(
    task_name: str,
    method: str = "baseline",
    preset_name: str = "quick",
    sets: Mapping[str, Any] | Iterable[str] = (),
    timesteps: int | None = None,
    source: str = "default",
) -> RunConfig:
    """Build and validate the configuration of one run (see module docstring for the order)."""
    task = get_task(task_name)
    method = get_method(method)
    preset = get_preset(preset_name)
    overrides = dict(sets) if isinstance(sets, Mapping) else parse_sets(sets, task)
    values = base_values(task, source)
    outer_overrides = {k: v for k, v in overrides.items() if k in H.OUTER_NAMES}
    paper_outer: dict[str, float] = {}
    rule = C.rule_of(method)  # a co-optimised variant moves its outer method's hyperparameters
    if source == "paper" and method != "baseline":
        from studies import reference

        if (
            rule in reference.METHODS
        ):  # a method the paper did not run (outer-adam): its own defaults
            paper_outer = {
                k: v
                for k, v in reference.paper_hparams(task.name, rule).items()
                if k in H.OUTER_NAMES
            }
    try:
        values.update(M.outer_values(rule, {**paper_outer, **outer_overrides}))
    except ValueError as e:
        raise UsageError(str(e)) from None
    values.update({k: v for k, v in overrides.items() if k not in H.OUTER_NAMES})
    for name, value in values.items():
        try:
            values[name] = H.BY_NAME[name].validate(value)
        except ValueError as e:
            raise UsageError(str(e)) from None
    total = preset.timesteps_for(task.name) if timesteps is None else int(timesteps)
    if total <= 0:
        raise UsageError(f"--timesteps {total} is not allowed; allowed: a positive integer")
    return RunConfig(task, method, preset, total, values)


def env_options(cfg: RunConfig) -> dict[str, Any]:
    """The environment settings (backend, action_masks, board_encoding, truncation) that apply to the task."""
    return {k: cfg.values[k] for k in ENV_OPTION_NAMES if k in cfg.values}


def traced_values(values: Mapping[str, Any]) -> dict[str, float]:
    return {k: float(values[k]) for k in H.TRACED_NAMES}
