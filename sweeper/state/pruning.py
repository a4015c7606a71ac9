"""``baseline --pruner``: Optuna's pruners deciding, at each evaluation of a trial, whether to stop it.

The paper prunes nothing (``none``, the default). ``median`` is Optuna's ``MedianPruner`` (5
COMPLETE trials and a quarter of the evaluations as warm-up); ``hyperband`` is Optuna's
``HyperbandPruner`` (reduction factor 3, from the first evaluation to the last).

The pruners see each trial's evaluations numbered 1, 2, ... (the k-th with a finite mean over the
trial's agents), not by env step: the searched batch size moves the env step of the k-th evaluation
from trial to trial, so a median "at the same step" would rarely find a trial to compare with.
The storage keeps the intermediate values by env step. A decision reads the study's trials and
writes the trial's curve so far as its intermediate values (visible in the dashboard); Hyperband
also records its rungs in the trial's system attributes, as Optuna's does.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import optuna
from optuna.trial import FrozenTrial, TrialState

import db.optuna_rows
from sweeper.errors import UsageError
from sweeper.state.storage import Storage

PRUNERS: tuple[str, ...] = ("none", "median", "hyperband")
MEDIAN_STARTUP_TRIALS = 5  # COMPLETE trials before the median prunes (Optuna's default)
HYPERBAND_REDUCTION = 3  # Optuna's default


def check_pruner(name: str) -> str:
    """``--pruner``: one of PRUNERS (case-insensitive); UsageError otherwise."""
    value = str(name).strip().lower()
    if value not in PRUNERS:
        raise UsageError(f"--pruner {name!r} is not allowed; allowed: {' | '.join(PRUNERS)}")
    return value


def by_evaluation(values: Mapping[int, float]) -> dict[int, float]:
    """``{env step: value}`` renumbered ``{1, 2, ...: value}`` in step order (what the pruners see)."""
    return {k + 1: float(v) for k, (_, v) in enumerate(sorted(values.items()))}


class _EvaluationView:
    """The study as a pruner reads it (``get_trials``, ``direction``): each trial's intermediate
    values renumbered by evaluation (``by_evaluation``). Finished trials never change: their
    renumbered copies are kept."""

    def __init__(self, study: optuna.Study, cache: dict[int, FrozenTrial]) -> None:
        self._study, self._cache = study, cache
        self.direction = study.direction
        self.study_name = study.study_name

    def get_trials(
        self, deepcopy: bool = False, states: tuple[TrialState, ...] | None = None
    ) -> list[FrozenTrial]:
        out = []
        for t in self._study.get_trials(deepcopy=False, states=states):
            view = self._cache.get(t.number) if t.state.is_finished() else None
            if view is None:
                view = renumbered(t)
                if t.state.is_finished():
                    self._cache[t.number] = view
            out.append(view)
        return out


def renumbered(trial: FrozenTrial, values: Mapping[int, float] | None = None) -> FrozenTrial:
    """A copy of ``trial`` whose intermediate values are ``values`` (default: its own), renumbered."""
    view = copy.copy(trial)
    view.intermediate_values = by_evaluation(
        trial.intermediate_values if values is None else values
    )
    return view


class TrialPruner:
    """One stage's pruner (Optuna's, which keeps state across calls: one per command).

    ``evaluations``: the preset's evaluations per agent (the median's warm-up, Hyperband's largest
    resource)."""

    def __init__(self, name: str, evaluations: int) -> None:
        self.name = check_pruner(name)
        evaluations = max(1, int(evaluations))
        self._finished: dict[int, FrozenTrial] = {}
        if self.name == "median":
            self._pruner: optuna.pruners.BasePruner = optuna.pruners.MedianPruner(
                n_startup_trials=MEDIAN_STARTUP_TRIALS, n_warmup_steps=max(1, evaluations // 4)
            )
        elif self.name == "hyperband":
            self._pruner = optuna.pruners.HyperbandPruner(
                min_resource=1,
                max_resource=max(2, evaluations),
                reduction_factor=HYPERBAND_REDUCTION,
            )
        else:
            raise ValueError("pruner 'none' prunes nothing: make no TrialPruner")

    def should_prune(
        self, storage: Storage, study: optuna.Study, number: int, curve: Mapping[int, float]
    ) -> bool:
        """Record trial ``number``'s ``curve`` so far ({env step: mean evaluation return}) as its
        intermediate values and ask the pruner; False when the trial is finished already (another
        worker reclaimed it) or has no value yet."""
        if not curve:
            return False
        trial_id = storage.optuna.get_trial_id_from_study_id_trial_number(
            storage.optuna.get_study_id_from_name(study.study_name), number
        )
        if not db.optuna_rows.record_intermediate_values(storage.optuna.engine, trial_id, curve):
            return False
        trial = renumbered(storage.optuna.get_trial(trial_id), curve)
        target = _EvaluationView(study, self._finished) if self.name == "median" else study
        return bool(self._pruner.prune(target, trial))  # type: ignore[arg-type]
