"""Optuna studies of the sweeps: names, creation with recorded attributes, the per-trial seeded
TPE sampler, and trial state changes that tolerate other workers and database blips.

Optuna's API asks trials (``Study.ask``, the sampler ``optuna.samplers.BaseSampler``) and
reads them; the state changes of a unit of work (a trial told, grid points' trials created) are
written on Optuna's tables in one transaction each by ``db.optuna_rows``, where Optuna's API takes
several round trips and transactions (its on-disk format, as the import and export copy it).
"""

from __future__ import annotations

import json
import math
import uuid
import warnings
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution
from optuna.trial import FrozenTrial, TrialState

import db.optuna_rows
from sweeper.errors import UsageError
from sweeper.state import retry, study_files
from sweeper.state.outage import out_of_space, outlast, transient
from sweeper.state.storage import Storage

# TPE as the paper ran it (Optuna 4's defaults: independent sampling, 10 random start-up trials),
# with a constant liar for new studies so that parallel workers, which ask while others' trials
# are RUNNING, do not all propose the same point. Studies record these and keep what they recorded.
TPE_ARGS: dict[str, Any] = dict(
    n_startup_trials=10, n_ei_candidates=24, multivariate=False, constant_liar=True
)
TPE_ARG_NAMES = tuple(TPE_ARGS)
RETRIES = retry.BLIP_RETRIES


def study_name(task: str, method: str) -> str:
    return f"{task}/{method}"


# What every study this platform makes records, by kind, in every version (``open_study`` sets any
# of them it lacks before a trial is asked): a study under one of its names that has trials and lacks
# any of these was made elsewhere (a plain Optuna study, or one given an attribute or two) and is
# never adopted: its trials carry none of the configurations and seeds the stages read.
RECORDED_BY_KIND: dict[str, tuple[str, ...]] = {
    "baseline": (
        "task",
        "method",
        "preset",
        "sets",
        "seed",
        "search_space",
    ),  # and a co-optimisation's
    "grid": (
        "task",
        "method",
        "preset",
        "sets",
        "seed",
        "freeze_at",
        "base_trial",
        "base",
        "grid",
        "grid_stride",
    ),
    "paper": ("task", "method", "preset", "hparams", "kind"),
}


METRIC = "final_return"
"""The name of every study's objective: a trial's mean final (absolute) return over its agents."""


def is_sweeper_name(name: str) -> bool:
    """``task/method`` with a known task and method (a co-optimised variant's too), or a paper-row
    finals study ``task/method@paper`` (``studies.paper_finals``): a name this platform's studies use."""
    from studies import coopt
    from studies.paper_finals import is_paper_study
    from studies.tasks import TASKS

    task, _, method = name.partition("/")
    return (task in TASKS and method in coopt.run_methods()) or is_paper_study(name)


def recorded_attrs(name: str) -> tuple[str, ...]:
    """The attributes every study of this platform under ``name`` records (``RECORDED_BY_KIND``): a
    paper-row finals study's, a TPE study's (the baseline, a co-optimisation) or a grid's."""
    from studies import coopt
    from studies.paper_finals import is_paper_study

    if is_paper_study(name):
        return RECORDED_BY_KIND["paper"]
    method = name.partition("/")[2]
    return RECORDED_BY_KIND[
        "baseline" if method == "baseline" or coopt.base_of(method) is not None else "grid"
    ]


def missing_attrs(study: optuna.Study) -> tuple[str, ...]:
    """The attributes of ``recorded_attrs`` a study with trials lacks (none for a study without trials)."""
    if not study.get_trials(deepcopy=False):
        return ()
    return tuple(key for key in recorded_attrs(study.study_name) if key not in study.user_attrs)


def foreign(study: optuna.Study) -> bool:
    """A study with trials that lacks an attribute this platform records for it (``missing_attrs``)."""
    return bool(missing_attrs(study))


def not_made_here(study: optuna.Study) -> str:
    """Why ``study`` (``foreign``) was not made by sweeper, for a one-line refusal."""
    return (
        f"it was not made by sweeper ({len(study.get_trials(deepcopy=False))} trials, without "
        f"{', '.join(missing_attrs(study))} of the attributes sweeper records for it: "
        f"{', '.join(recorded_attrs(study.study_name))})"
    )


def recorded_hyperparameters(study_name: str, trial: FrozenTrial) -> dict[str, Any]:
    """The hyperparameters trial ``trial`` of ``study_name`` was trained with, completed with the
    legacy values of settings it predates; UsageError (one line) for a trial that records none (one
    sweeper did not train)."""
    from studies import hparams

    hp = trial.user_attrs.get("hyperparameters")
    if not isinstance(hp, dict) or not isinstance(hp.get("preset"), str):
        raise UsageError(
            f"trial {trial.number} of study {study_name!r} records no hyperparameters (sweeper did "
            "not train it); nothing was changed; use another --storage, or delete or rename that study"
        )
    return hparams.with_legacy(hp)


def trial_seed(seed: int, number: int) -> int:
    """The sampling seed of trial ``number`` of a study seeded with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(number)]).generate_state(1)[0])


class PerTrialSampler(optuna.samplers.BaseSampler):
    """A sampler whose randomness for trial n is a fresh TPE seeded with (study seed, n).

    A TPESampler seeded once per process makes every worker (and every resumed command) draw the
    same start-up points: the k-th ask of each process replays the same random stream. Seeding by
    trial number keeps a study reproducible (trial n's draw depends only on the seed, n and the
    trials finished before it) while parallel workers, who get different trial numbers from the
    storage, draw different points. TPE itself is stateless apart from its random stream: its
    model is rebuilt from the storage's trials at every ask.
    """

    def __init__(self, seed: int, make: Callable[[int], optuna.samplers.BaseSampler]) -> None:
        self._seed = int(seed)
        self._make = make
        self._current: tuple[int, optuna.samplers.BaseSampler] | None = None

    def _for(self, trial: FrozenTrial) -> optuna.samplers.BaseSampler:
        if self._current is None or self._current[0] != trial.number:
            self._current = (trial.number, self._make(trial_seed(self._seed, trial.number)))
        return self._current[1]

    def infer_relative_search_space(
        self, study: optuna.Study, trial: FrozenTrial
    ) -> dict[str, BaseDistribution]:
        return self._for(trial).infer_relative_search_space(study, trial)

    def sample_relative(
        self, study: optuna.Study, trial: FrozenTrial, search_space: dict[str, BaseDistribution]
    ) -> dict[str, Any]:
        return self._for(trial).sample_relative(study, trial, search_space)

    def sample_independent(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        param_name: str,
        param_distribution: BaseDistribution,
    ) -> Any:
        return self._for(trial).sample_independent(study, trial, param_name, param_distribution)

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        self._for(trial).before_trial(study, trial)

    def after_trial(
        self,
        study: optuna.Study,
        trial: FrozenTrial,
        state: TrialState,
        values: Sequence[float] | None,
    ) -> None:
        self._for(trial).after_trial(study, trial, state, values)

    def reseed_rng(self) -> None:  # the randomness is a function of the trial number by design
        pass


def tpe_sampler(seed: int, args: dict[str, Any]) -> PerTrialSampler:
    """The baseline sampler: TPE with ``args`` (a subset of TPE_ARG_NAMES), seeded per trial."""
    import warnings

    def make(s: int) -> optuna.samplers.BaseSampler:
        with (
            warnings.catch_warnings()
        ):  # constant_liar is "experimental": say it once in the docs, not per trial
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.TPESampler(seed=s, **args)

    return PerTrialSampler(seed, make)


def sampler_record(seed: int, args: dict[str, Any]) -> dict[str, Any]:
    """How a study records its sampler (``user_attrs['sampler']``)."""
    return {"name": "TPESampler", "seed": int(seed), "seeding": "per-trial", **args}


def recorded_tpe_args(study: optuna.Study | None) -> dict[str, Any]:
    """The TPE arguments a study recorded (studies made before constant_liar keep theirs)."""
    rec = (study.user_attrs.get("sampler") or {}) if study is not None else {}
    return {k: rec[k] for k in TPE_ARG_NAMES if k in rec} or dict(TPE_ARGS)


# --------------------------------------------------------------------------- studies
# Study records that gain keys when a setting is added (the baseline's ``trainer``: studies.hparams.LEGACY)
GROWING_RECORDS = ("trainer",)


def _check_attrs(study: optuna.Study, expected: dict) -> None:
    """A recorded attribute must equal the expected one; a record of ``GROWING_RECORDS`` only on the
    keys it holds: it predates the others (``grown_records``)."""
    attrs = study.user_attrs
    expected = json.loads(json.dumps(expected))  # compare as stored (tuples become lists)
    for key, value in expected.items():
        stored = attrs.get(key)
        if key in GROWING_RECORDS and isinstance(stored, dict) and isinstance(value, dict):
            value = {k: v for k, v in value.items() if k in stored}
        if key in attrs and stored != value:
            raise UsageError(
                f"study {study.study_name!r} exists with {key}={attrs[key]!r}, not {value!r}; "
                f"use another --storage or the study's own {key}"
            )


def open_study(
    storage: Storage, name: str, sampler: optuna.samplers.BaseSampler, attrs: dict
) -> optuna.Study:
    """Create or load study ``name``; its recorded ``attrs`` must match (else UsageError).

    A new study records ``attrs`` and a ``uuid`` (its identity across shared files), under the
    study's lock so that workers starting together agree; any study opened records the command's
    ``--config`` file (``study_files``).
    """
    with storage.leases.study_lock(name):
        study = optuna.create_study(
            study_name=name,
            storage=storage.optuna,
            sampler=sampler,
            direction="maximize",
            load_if_exists=True,
        )
        if foreign(study):
            raise UsageError(
                f"study {name!r} in this storage: {not_made_here(study)}; nothing was changed; "
                "use another --storage, or delete or rename that study"
            )
        _check_attrs(study, attrs)
        if study.metric_names is None:  # the objective is named, not "Objective 0"
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                study.set_metric_names([METRIC])
        for key, value in {**attrs, "uuid": None}.items():
            if key not in study.user_attrs:
                study.set_user_attr(key, uuid.uuid4().hex if key == "uuid" else value)
        for key, value in grown_records(study.user_attrs, attrs).items():
            study.set_user_attr(key, value)
        study_files.record(study)
    return study


def grown_records(stored: dict, attrs: dict) -> dict:
    """The dict-valued ``attrs`` that add keys to a stored record of the same name (settings added
    since it was written, with the values its trials were trained with), to be recorded whole."""
    attrs = json.loads(json.dumps(attrs))
    return {
        k: {**stored[k], **v}
        for k, v in attrs.items()
        if k in GROWING_RECORDS
        and isinstance(v, dict)
        and isinstance(stored.get(k), dict)
        and set(v) - set(stored[k])
    }


_LOADED: weakref.WeakKeyDictionary[Any, dict[str, optuna.Study]] = weakref.WeakKeyDictionary()
"""Per Optuna storage of this process, the studies loaded from it, by name (see ``load_study``)."""


def load_study(
    storage: Storage, name: str, sampler: optuna.samplers.BaseSampler | None = None
) -> optuna.Study | None:
    """Study ``name`` of ``storage`` (None: there is none). Without a ``sampler``, the same Study
    object for the same name within this command: Optuna caches a study's finished trials in the
    object (they never change, and the unfinished and new ones are read again on every call, so
    other workers' writes are seen), and a fresh object reads every trial again, which for a
    600-trial study costs a fifth of a second of CPU each time a stage looks."""
    loaded = _LOADED.setdefault(storage.optuna, {}) if sampler is None else {}
    if name in loaded:
        return loaded[name]
    try:
        study = optuna.load_study(study_name=name, storage=storage.optuna, sampler=sampler)
    except KeyError:
        return None
    loaded[name] = study
    return study


def complete_trials(study: optuna.Study) -> list[FrozenTrial]:
    return sorted(
        study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number
    )


def complete_value(trial: FrozenTrial) -> float:
    """The value of a COMPLETE trial (Optuna gives every one a value; other states may lack it)."""
    if trial.value is None:
        raise ValueError(f"trial {trial.number} ({trial.state.name}) has no value")
    return trial.value


def owned_complete(study: optuna.Study, owner: str) -> int:
    """The study's COMPLETE trials that worker ``owner`` trained (each trial records its worker as
    ``owner`` when it is made): what one command added, whatever other workers completed meanwhile."""
    return sum(
        t.user_attrs.get("owner") == owner
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    )


def complete_count(storage: Storage, study: optuna.Study) -> int:
    """The study's COMPLETE trials, counted by one aggregate query (``complete_trials`` builds them all)."""
    return state_counts(storage, study).get("COMPLETE", 0)


@dataclass(frozen=True)
class Overview:
    """A study's trial counts by state name (``counts``) and its best COMPLETE trial (``best``:
    the highest value, the lowest number among equals; None before one), read without building
    every trial."""

    counts: dict[str, int]
    best: FrozenTrial | None


def overview(storage: Storage, study: optuna.Study) -> Overview:
    return Overview(state_counts(storage, study), best_of(storage, complete_values(storage, study)))


def complete_values(storage: Storage, study: optuna.Study) -> list[tuple[int, int, float | None]]:
    """(trial id, number, value) of the study's COMPLETE trials in number order, read without
    building them (``db.optuna_rows.complete_values``)."""
    return db.optuna_rows.complete_values(storage.optuna.engine, _study_id(storage, study))


def running_numbers(storage: Storage, study: optuna.Study) -> list[int]:
    """The numbers of the study's RUNNING trials, ascending."""
    return db.optuna_rows.trial_numbers(storage.optuna.engine, _study_id(storage, study), "RUNNING")


def best_of(
    storage: Storage, values: Sequence[tuple[int, int, float | None]]
) -> FrozenTrial | None:
    """The trial of the highest value among ``complete_values`` rows (the first in their order
    among equals, as ``max`` over trials in number order), read alone; None without a value."""
    best = None
    for trial_id, _, value in values:
        if value is not None and (best is None or value > best[1]):
            best = (trial_id, value)
    return None if best is None else storage.optuna.get_trial(best[0])


def trial_by_number(storage: Storage, study: optuna.Study, number: int) -> FrozenTrial:
    """Trial ``number`` of ``study``, read alone (``study.get_trials`` builds them all)."""
    return storage.optuna.get_trial(
        storage.optuna.get_trial_id_from_study_id_trial_number(_study_id(storage, study), number)
    )


def running_trials(storage: Storage, study: optuna.Study) -> list[FrozenTrial]:
    """The study's RUNNING trials; none without building any when none runs (Optuna's first read
    of a study builds every trial of it)."""
    if not running_numbers(storage, study):
        return []
    return study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))


def create_running_trials(
    storage: Storage,
    study: optuna.Study,
    points: Sequence[tuple[dict[str, float], dict[str, Any]]],
    distributions: Mapping[str, BaseDistribution],
) -> list[int]:
    """New RUNNING trials with fixed params (grid points), each (params, user attributes), in one
    transaction; returns their numbers. The caller holds the study's lock (``db.optuna_rows``)."""
    dists = {
        name: (dist, optuna.distributions.distribution_to_json(dist))
        for name, dist in distributions.items()
    }
    rows = [
        (
            {
                name: (dists[name][0].to_internal_repr(value), dists[name][1])
                for name, value in params.items()
            },
            dict(user_attrs),
        )
        for params, user_attrs in points
    ]
    return db.optuna_rows.create_running_trials(
        storage.optuna.engine, _study_id(storage, study), rows
    )


def state_counts(
    storage: Storage, study: optuna.Study, failure: str | None = None
) -> dict[str, int]:
    """The study's trials by state name, and, given a ``failure``, its FAIL trials with it under
    ``'FAIL:' + failure`` (aggregate queries: ``db.optuna_rows.state_counts``)."""
    return db.optuna_rows.state_counts(storage.optuna.engine, _study_id(storage, study), failure)


_STUDY_IDS: weakref.WeakKeyDictionary[Any, dict[str, int]] = weakref.WeakKeyDictionary()
"""Per Optuna storage of this process, study ids by name: a study's id never changes (sweeper
never deletes a study), and looking it up was a query per trial state change."""


def _study_id(storage: Storage, study: optuna.Study) -> int:
    ids = _STUDY_IDS.setdefault(storage.optuna, {})
    found = ids.get(study.study_name)
    if found is None:
        found = ids[study.study_name] = storage.optuna.get_study_id_from_name(study.study_name)
    return found


def with_retries(what: str, fn: Callable[[], Any], retries: int = RETRIES) -> Any:
    """Call ``fn``, retrying a database blip (Optuna's StorageInternalError) with the policy's
    backoff (``sweeper.state.retry``) and an outage with ``outlast``; a storage out of space is
    raised at once."""
    return outlast(
        what,
        lambda: retry.blips(
            fn,
            errors=(optuna.exceptions.StorageInternalError,),
            said=lambda e: f"{what} failed ({retry.brief(e)}); retrying",
            passes=lambda e: transient(e) or out_of_space(e),
            tries=retries,
        ),
    )


def tell(
    storage: Storage,
    study: optuna.Study,
    number: int,
    value: float | None,
    failure: str | None = None,
    intermediate: dict[int, float] | None = None,
) -> bool:
    """Finish trial ``number``: COMPLETE with ``value``, or FAIL with ``failure`` recorded.

    ``intermediate``: the trial's learning curve, {env step: mean evaluation return of its agents},
    recorded as Optuna's intermediate values first (the dashboard draws them; a pruner reads them).

    Returns False when the trial was already finished (another worker reclaimed or healed it):
    never an error. Retries database blips.
    """
    if failure is None and (value is None or math.isnan(value)):
        failure = f"value {value} is no number"  # (Optuna's tell fails such a trial too)

    def go() -> bool:
        return db.optuna_rows.finish_trial(
            storage.optuna.engine,
            _study_id(storage, study),
            number,
            value=None if failure is not None or value is None else float(value),
            intermediate=intermediate or {},
            user_attrs=None if failure is None else {"failure": failure},
        )

    return with_retries(f"telling trial {number} of {study.study_name}", go)


def tell_pruned(
    storage: Storage, study: optuna.Study, number: int, intermediate: dict[int, float]
) -> bool:
    """Finish trial ``number`` PRUNED, its ``intermediate`` values ({env step: mean evaluation
    return}, what it trained before it stopped) recorded first; Optuna gives a PRUNED trial its last
    intermediate value as its value. False when it was already finished (as ``tell``)."""

    def go() -> bool:
        try:
            trial_id = storage.optuna.get_trial_id_from_study_id_trial_number(
                _study_id(storage, study), number
            )
            if not db.optuna_rows.record_intermediate_values(
                storage.optuna.engine, trial_id, intermediate
            ):
                return False
            study.tell(number, state=TrialState.PRUNED, skip_if_finished=True)
            return True
        except optuna.exceptions.UpdateFinishedTrialError:
            return False

    return with_retries(f"telling trial {number} of {study.study_name} pruned", go)


def set_trial_attrs(
    storage: Storage, study: optuna.Study, number: int, attrs: dict[str, Any]
) -> None:
    """Set user attributes of running trial ``number``, in one transaction (Optuna commits each);
    Optuna's UpdateFinishedTrialError for a finished one, as Optuna's own call raises."""
    trial_id = storage.optuna.get_trial_id_from_study_id_trial_number(
        _study_id(storage, study), number
    )
    if not db.optuna_rows.set_user_attrs(storage.optuna.engine, trial_id, attrs):
        raise optuna.exceptions.UpdateFinishedTrialError(
            f"trial {number} of {study.study_name} is already finished"
        )
