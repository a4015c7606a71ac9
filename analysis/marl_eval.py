"""The final agents in marl-eval's JSON layout, the input of InstaDeep's marl-eval (rliable)::

    {suite: {task: {method: {"seed_<seed>": {
        "step_1": {"step_count": <env steps>, "episode_return": [<mean return>]}, ...,
        "absolute_metrics": {"episode_return": [<final return>]}}, ...}}}}

One ``seed_<seed>`` per phase 'final' agent (failed runs left out); ``step_<i>``: its evaluation
after ``i`` intervals; ``absolute_metrics`` last, holding ``runs.final_return``. Every list holds
one element, the mean (the storage keeps only means); a missing or non-finite value is ``null``.
Normalise with ``metrics_to_normalize=["episode_return"]``, as ``sweeper report --bounds finals``
does. Pure pandas, no SQL. How the tables map onto the layout: docs/decisions/analysis.md.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import pandas as pd

from analysis.frames import coerce_evaluations, coerce_runs
from analysis.names import METHODS, SUITE_ORDER

METRIC = "episode_return"
"""The metric's name; marl-eval prefixes ``mean_`` (and ``mean_norm_``) to it in its matrices."""
ABSOLUTE = "absolute_metrics"

MarlEvalData = dict[str, dict[str, dict[str, dict[str, dict[str, dict[str, Any]]]]]]
"""suite -> task -> method -> ``seed_<seed>`` -> ``step_<i>`` | ``absolute_metrics`` -> metrics."""


def _value(x: Any) -> float | None:
    """A finite float, or None (``null`` in the file) for NaN, inf and missing values."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _order(values: list[str], first: tuple[str, ...]) -> list[str]:
    """``values`` with the known names in their usual order first, then the rest sorted."""
    known = [v for v in first if v in values]
    return known + sorted(v for v in values if v not in first)


def final_runs(runs: pd.DataFrame | None) -> pd.DataFrame:
    """The runs written by :func:`marl_eval_data`: phase 'final', status not 'failed'."""
    df = coerce_runs(runs)
    return df[(df["phase"] == "final") & ~df["failed"]].reset_index(drop=True)


def marl_eval_data(runs: pd.DataFrame | None, evaluations: pd.DataFrame | None) -> MarlEvalData:
    """The final agents of ``runs`` and their evaluation curves, in marl-eval's layout.

    Args:
        runs: the ``runs`` table (any phases; only 'final' agents that did not fail are used).
        evaluations: the ``evaluations`` table (``run_id, step, mean_return``); rows of other
            runs are ignored.

    Returns:
        The nested dict described in the module docstring, ready for ``json.dump`` (plain ints,
        floats, None and strings; insertion order is the layout's order: suites, tasks, methods,
        seeds ascending, evaluations by env step, ``absolute_metrics`` last). Empty when there
        are no final agents.

    Raises:
        ValueError: two final agents share suite, task, method and seed (e.g. runs from two
            studies of one task and method), which the layout cannot tell apart.
    """
    finals = final_runs(runs)
    evals = coerce_evaluations(evaluations)
    evals = evals[evals["run_id"].isin(finals["id"])].sort_values(["run_id", "step"])
    curves: dict[int, list[tuple[int, float | None]]] = defaultdict(list)
    for run_id, step, mean in zip(evals["run_id"], evals["step"], evals["mean_return"]):
        curves[int(run_id)].append((int(step), _value(mean)))

    data: MarlEvalData = {}
    for suite in _order(list(finals["suite"].unique()), SUITE_ORDER):
        of_suite = finals[finals["suite"] == suite]
        for task in sorted(of_suite["task"].unique()):
            of_task = of_suite[of_suite["task"] == task]
            for method in _order(list(of_task["method"].unique()), METHODS):
                agents: dict[str, dict[str, Any]] = {}
                for run in (
                    of_task[of_task["method"] == method].sort_values(["seed", "id"]).itertuples()
                ):
                    key = f"seed_{int(run.seed)}"
                    if key in agents:
                        raise ValueError(
                            f"two final agents of {suite}/{task}/{method} have seed {int(run.seed)} "
                            f"(runs of studies {sorted(set(of_task['study_name'].dropna()))}); "
                            "marl-eval names agents by seed"
                        )
                    curve = curves.get(int(run.id), [])
                    first = (
                        0 if curve and curve[0][0] == 0 else 1
                    )  # step_0: an initial evaluation only
                    agent: dict[str, Any] = {
                        f"step_{i}": {"step_count": step, METRIC: [mean]}
                        for i, (step, mean) in enumerate(curve, start=first)
                    }
                    agent[ABSOLUTE] = {METRIC: [_value(run.final_return)]}
                    agents[key] = agent
                data.setdefault(suite, {}).setdefault(task, {})[method] = agents
    return data


def count_agents(data: MarlEvalData) -> int:
    """The number of agents (``seed_<seed>`` entries) in ``data``."""
    return sum(
        len(agents)
        for tasks in data.values()
        for methods in tasks.values()
        for agents in methods.values()
    )


def notes(data: MarlEvalData) -> list[str]:
    """What would stop marl-eval from reading ``data`` as it is, one line each (empty: nothing).

    marl-eval requires finite values, and within an environment the same seeds for every task
    and method and the same number of evaluations for every agent.
    """
    out = []
    missing = [
        f"{suite}/{task}/{method}"
        for suite, tasks in data.items()
        for task, methods in tasks.items()
        for method, agents in methods.items()
        if any(v is None for agent in agents.values() for m in agent.values() for v in m[METRIC])
    ]
    if missing:
        out.append(
            f"null values (an evaluation after divergence or an agent never scored) in {len(missing)} "
            f"task/method pairs ({', '.join(missing[:4])}{', ...' if len(missing) > 4 else ''}): "
            "fill or drop those agents before marl-eval"
        )
    for suite, tasks in data.items():
        seeds = {tuple(agents) for methods in tasks.values() for agents in methods.values()}
        steps = {
            len(agent) - 1
            for methods in tasks.values()
            for agents in methods.values()
            for agent in agents.values()
        }
        if len(seeds) > 1:
            out.append(
                f"{suite}: the tasks and methods do not all have the same seeds, which marl-eval requires"
            )
        if len(steps) > 1:
            out.append(
                f"{suite}: agents have {', '.join(map(str, sorted(steps)))} evaluations; marl-eval requires "
                "the same number for every agent of an environment"
            )
    return out
