"""Hyperparameter importances and the optimisation history of the baseline sweeps, by Optuna's own code.

Each task's baseline study is rebuilt in memory (Optuna's in-memory storage, one
``create_trial`` per row) from the ``trials`` frame, with the distributions of the search space
(``studies.search_space.BASELINE_SPACE``; a power of two searched as its exponent ``log2_{name}``).
Trials that are not COMPLETE (and gaps in the numbering) become FAIL placeholders, so every trial
keeps its number; the rebuilt studies maximise.

Importances are fANOVA's (``FanovaImportanceEvaluator(seed=...)``, computed by
``analysis.fanova``), normalised to sum to 1; they need at least ``MIN_TRIALS`` COMPLETE trials
whose parameters and values vary (from fewer, the forest's ranking changes with its seed), else
the task is skipped and the reason returned. The freeze: the grids' base is the best of the
first ``freeze_at`` COMPLETE baseline trials in number order (the recorded ``freeze_at`` column,
else ``studies.search_space.FREEZE_AT``).
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, cast

import optuna
import pandas as pd
from optuna.distributions import FloatDistribution, IntDistribution
from optuna.importance import BaseImportanceEvaluator, get_param_importances
from optuna.trial import FrozenTrial, TrialState

from analysis.fanova import FanovaEvaluator
from analysis.frames import coerce_trials
from analysis.names import BASELINE
from studies.search_space import BASELINE_SPACE, FREEZE_AT

MIN_TRIALS = 20
"""COMPLETE trials a study needs before its fANOVA importances are computed and drawn."""
POW2_PREFIX = "log2_"
IMPORTANCE_COLUMNS: tuple[str, ...] = (
    "task",
    "param",
    "hyperparameter",
    "scale",
    "importance",
    "rank",
    "n_trials",
)


def _search_distributions() -> dict[str, IntDistribution | FloatDistribution]:
    out: dict[str, IntDistribution | FloatDistribution] = {}
    for d in BASELINE_SPACE:
        if d.scale == "pow2":
            out[POW2_PREFIX + d.name] = IntDistribution(int(d.low), int(d.high))
        elif d.scale == "int":
            out[d.name] = IntDistribution(int(d.low), int(d.high))
        else:
            out[d.name] = FloatDistribution(d.low, d.high, log=d.scale == "log")
    return out


DISTRIBUTIONS: dict[str, IntDistribution | FloatDistribution] = _search_distributions()
"""Optuna parameter name -> distribution, for every dimension of the baseline search space."""
_SCALES: dict[str, tuple[str, str]] = {
    (POW2_PREFIX + d.name if d.scale == "pow2" else d.name): (d.name, d.scale)
    for d in BASELINE_SPACE
}


def hyperparameter_of(param: str) -> tuple[str, str]:
    """(hyperparameter name, scale) of an Optuna parameter: ``log2_num_envs`` -> (num_envs, pow2)."""
    return _SCALES.get(param, (param, "unknown"))


@dataclass(frozen=True)
class Rebuilt:
    """A task's baseline study rebuilt in memory.

    complete: COMPLETE trials with a finite value and parameters that fit the search space.
    dropped: COMPLETE rows with a finite value left out (a parameter outside the search space, or
      none recorded); they are FAIL placeholders in the study.
    """

    task: str
    study: optuna.Study
    complete: int
    dropped: int


def _fitting(params: Mapping) -> dict | None:
    """``params`` as Optuna values of the search space, or None where one does not fit it (an unknown
    name, a value that is not a number of the distribution's type, or one outside its range)."""
    out: dict = {}
    for name, value in params.items():
        dist = DISTRIBUTIONS.get(str(name))
        if dist is None or isinstance(value, bool):
            return None
        try:
            number = float(value)
        except (TypeError, ValueError):
            return None
        if not (dist.low <= number <= dist.high):
            return None
        if isinstance(dist, IntDistribution):
            if not number.is_integer():
                return None
            out[str(name)] = int(number)
        else:
            out[str(name)] = number
    return out


@contextlib.contextmanager
def _quiet_optuna() -> Iterator[None]:
    """Optuna's INFO lines ("A new study created in memory ...") off, and the caller's level back."""
    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(max(level, optuna.logging.WARNING))
    try:
        yield
    finally:
        optuna.logging.set_verbosity(level)


def rebuild_baseline_studies(trials: pd.DataFrame | None) -> dict[str, Rebuilt]:
    """Per task with baseline trials in the frame, its study rebuilt in memory (module docstring)."""
    tr = coerce_trials(trials)
    tr = tr[(tr["method"] == BASELINE) & tr["number"].notna() & tr["task"].notna()]
    out: dict[str, Rebuilt] = {}
    for task, rows in tr.groupby("task", sort=True):
        rows = rows.sort_values("number").drop_duplicates("number")
        numbers = rows["number"].astype(int)
        if (numbers < 0).any() or int(numbers.max()) + 1 > 2 * len(rows) + 100:
            continue  # not an Optuna numbering (hand-made or damaged rows): nothing to rebuild faithfully
        by_number = dict(zip(numbers, rows.itertuples(index=False)))
        with _quiet_optuna():
            study = optuna.create_study(
                study_name=f"{task}/{BASELINE}",
                direction="maximize",
                storage=optuna.storages.InMemoryStorage(),
            )
        complete = dropped = 0
        built: list[FrozenTrial] = []
        for n in range(int(numbers.max()) + 1):
            row: Any = by_number.get(n)
            scored = row is not None and row.state == "COMPLETE" and math.isfinite(row.value)
            params = _fitting(row.params) if scored and row.params else None
            if params:
                built.append(
                    optuna.trial.create_trial(
                        state=TrialState.COMPLETE,
                        value=float(row.value),
                        params=params,
                        distributions={k: DISTRIBUTIONS[k] for k in params},
                    )
                )
                complete += 1
            else:
                dropped += int(scored)
                built.append(optuna.trial.create_trial(state=TrialState.FAIL))
        with _quiet_optuna():
            study.add_trials(built)
        out[str(task)] = Rebuilt(str(task), study, complete, dropped)
    return out


def _why_not(rebuilt: Rebuilt) -> str | None:
    """Why importances cannot be computed for this study, or None if they can."""
    done = rebuilt.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if len(done) < MIN_TRIALS:
        return (
            f"{len(done)} completed baseline trial{'' if len(done) == 1 else 's'} with recorded parameters "
            f"(at least {MIN_TRIALS} needed: from fewer, fANOVA's ranking of the parameters changes with its seed)"
        )
    names = set.intersection(*(set(t.params) for t in done))
    if not any(len({t.params[k] for t in done}) > 1 for k in names):
        return "the searched parameters never vary across its completed trials"
    if len({t.value for t in done}) < 2:
        return "every completed trial has the same value"
    return None


def _fanova(trials: Sequence[FrozenTrial], seed: int) -> dict[str, float]:
    """fANOVA importances of a study rebuilt in memory from ``trials``: what the study the trials
    came from gives (the same COMPLETE trials in the same order, the same forest seed), computed
    in whichever process calls it."""
    with _quiet_optuna():
        study = optuna.create_study(direction="maximize", storage=optuna.storages.InMemoryStorage())
        study.add_trials(trials)
    return dict(get_param_importances(study, evaluator=FanovaEvaluator(seed=seed)))


class PendingImportances:
    """:func:`param_importances` under way: the forests of several tasks fit in background
    processes (one per core, at most one per task), so that the report draws its other sections
    meanwhile; :meth:`result` waits for them. One task, one core, or a pool that cannot start:
    computed in this process when :meth:`result` is called."""

    def __init__(
        self, studies: Mapping[str, Rebuilt], seed: int = 0, workers: int | None = None
    ) -> None:
        self._studies, self._seed = dict(studies), seed
        self._skipped = {
            task: r
            for task, rebuilt in self._studies.items()
            if (r := _why_not(rebuilt)) is not None
        }
        todo = [task for task in self._studies if task not in self._skipped]
        n = min(len(todo), workers if workers is not None else len(os.sched_getaffinity(0)))
        self._pool, self._futures = None, {}
        if n > 1:
            try:
                self._pool = ProcessPoolExecutor(
                    max_workers=n, mp_context=multiprocessing.get_context("spawn")
                )
                self._futures = {
                    task: self._pool.submit(
                        _fanova, self._studies[task].study.get_trials(deepcopy=False), seed
                    )
                    for task in todo
                }
            except (
                OSError,
                RuntimeError,
            ):  # no processes here (a sandbox): the same numbers, in this one
                self._close()
                self._futures = {}

    def _close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def result(self) -> tuple[pd.DataFrame, dict[str, str]]:
        """As :func:`param_importances` returns."""
        try:
            values = {
                task: (
                    self._futures[task].result()
                    if task in self._futures
                    else _fanova(rebuilt.study.get_trials(deepcopy=False), self._seed)
                )
                for task, rebuilt in self._studies.items()
                if task not in self._skipped
            }
        finally:
            self._close()
        return _importance_rows(self._studies, values), dict(self._skipped)


def param_importances(
    studies: Mapping[str, Rebuilt], seed: int = 0, workers: int | None = 1
) -> tuple[pd.DataFrame, dict[str, str]]:
    """fANOVA importances per task: (DataFrame[task, param, hyperparameter, scale, importance, rank,
    n_trials], {task: why it was skipped}). ``importance`` sums to 1 over a task's searched
    parameters; rank 1 is the most important; ``param`` is the Optuna name (``log2_num_envs``),
    ``hyperparameter`` the platform's (``num_envs``). ``workers``: processes to fit the tasks'
    forests in (None: one per core; 1: this one); the numbers do not depend on it."""
    return PendingImportances(studies, seed, workers).result()


def _importance_rows(
    studies: Mapping[str, Rebuilt], importances: Mapping[str, Mapping[str, float]]
) -> pd.DataFrame:
    rows = []
    for task, values in importances.items():
        rebuilt = studies[task]
        ordered = sorted(values.items(), key=lambda kv: (-kv[1], kv[0]))
        for rank, (param, value) in enumerate(ordered, start=1):
            name, scale = hyperparameter_of(param)
            rows.append(
                {
                    "task": task,
                    "param": param,
                    "hyperparameter": name,
                    "scale": scale,
                    "importance": float(value),
                    "rank": rank,
                    "n_trials": rebuilt.complete,
                }
            )
    return pd.DataFrame(rows, columns=list(IMPORTANCE_COLUMNS))


class FixedImportances(BaseImportanceEvaluator):
    """An evaluator that returns importances computed before, so that Optuna's importance plot
    draws exactly the table's values without fitting the forest a second time."""

    def __init__(self, importances: Mapping[str, float]) -> None:
        self._importances = dict(importances)

    def evaluate(self, study, params=None, *, target=None) -> dict[str, float]:
        keys = params if params is not None else list(self._importances)
        return {k: self._importances[k] for k in keys}


@dataclass(frozen=True)
class Freeze:
    """Where a task's baseline sweep was frozen.

    freeze_at: the freeze point (the N of "the best of the first N completed trials");
    recorded: True if the frame carries the task's recorded point, False for the default;
    cutoff: the number of the N-th COMPLETE trial (None: fewer than N completed);
    base: the frozen base, the best of those N (None: fewer than N completed).
    """

    freeze_at: int
    recorded: bool
    cutoff: int | None
    base: FrozenTrial | None


def freeze_points(trials: pd.DataFrame | None) -> dict[str, int]:
    """Per task, the freeze point recorded with its baseline trials (column ``freeze_at``)."""
    tr = coerce_trials(trials)
    tr = tr[(tr["method"] == BASELINE) & tr["freeze_at"].notna() & (tr["freeze_at"] > 0)]
    return {str(task): int(group.max()) for task, group in tr.groupby("task")["freeze_at"]}


def freeze_of(study: optuna.Study, freeze_at: int | None) -> Freeze:
    """The freeze of a (rebuilt) baseline study at ``freeze_at`` (None: the default)."""
    n = int(freeze_at) if freeze_at else FREEZE_AT
    done = sorted(
        study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number
    )
    if len(done) < n:
        return Freeze(n, freeze_at is not None, None, None)
    first = done[:n]
    best = max(
        first, key=lambda t: cast(float, t.value)
    )  # ties: the first, as max keeps the earliest
    return Freeze(n, freeze_at is not None, first[-1].number, best)
