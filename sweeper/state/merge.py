"""Merging an Optuna study from a shared file into a storage, by its identity.

Every study made by this platform records a ``uuid``. A study of the same name in the destination
is the same study when the uuids match, or, where one of them has none (an older file, or an
import killed before it copied the attributes), when its trials are a prefix of the other's
(number by number: the same parameters). Then the trials the destination lacks are appended in
order, so trial numbers, which the results rows refer to, stay the same. Another study of the
same name (another uuid, or different trials under the same numbers) is a conflict: the import is
refused before anything is written, since its runs would land on the destination's trial numbers.
So is a study under one of this platform's names (``task/method``, or ``task/method@paper`` of
paper-row finals) that was not made by it (trials, but none of the attributes it records: a plain
Optuna study), whose trials the stages cannot read.
``check_runs`` holds the file's runs and trials to each other; ``copies`` turns the plans into the
row copies that ``db.import_results`` writes in the same transaction as the runs.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import optuna
from optuna.trial import FrozenTrial, TrialState

import db
import db.optuna_rows
import db.transfer
from sweeper.state.studies import RECORDED_ATTRS, foreign, is_sweeper_name


@dataclass(frozen=True)
class StudyPlan:
    name: str
    action: str  # 'create' | 'merge' | 'same' | 'conflict'
    add: tuple[FrozenTrial, ...] = ()
    reason: str = ""


def _params(t: FrozenTrial) -> str:
    return json.dumps(t.params, sort_keys=True, default=str)


def plan(src: optuna.Study, dst_storage: optuna.storages.BaseStorage) -> StudyPlan:
    """What importing ``src`` into ``dst_storage`` does (see the module docstring)."""
    name = src.study_name
    if is_sweeper_name(name) and foreign(src):
        return StudyPlan(name, "conflict", reason="it was not made by sweeper (it has trials but none of the "
                         "attributes sweeper records: " + ", ".join(RECORDED_ATTRS) + ")")
    try:
        dst = optuna.load_study(study_name=name, storage=dst_storage)
    except KeyError:
        return StudyPlan(name, "create", tuple(src.get_trials(deepcopy=False)))
    if dst.directions != src.directions:
        return StudyPlan(name, "conflict", reason="it optimises in another direction")
    a, b = src.user_attrs.get("uuid"), dst.user_attrs.get("uuid")
    if a and b and a != b:
        return StudyPlan(name, "conflict", reason=f"it is another study (uuid {str(a)[:8]}, yours {str(b)[:8]})")
    theirs, ours = src.get_trials(deepcopy=False), dst.get_trials(deepcopy=False)
    for t, o in zip(theirs, ours):
        if _params(t) != _params(o):
            return StudyPlan(name, "conflict", reason=f"its trial {t.number} has other parameters than yours")
    missing = tuple(theirs[len(ours):])
    return StudyPlan(name, "merge" if missing else "same", missing)


def copies(plans: Sequence[StudyPlan]) -> list[db.optuna_rows.StudyCopy]:
    """The row copies (``db.optuna_rows``) that carry out the create and merge plans."""
    return [db.optuna_rows.StudyCopy(p.name, p.action == "create", tuple(t.number for t in p.add))
            for p in plans if p.action in ("create", "merge")]


def check_runs(studies: Sequence[optuna.Study], plans: Sequence[StudyPlan], runs: Sequence[db.transfer.SourceRun],
               has_studies: bool) -> None:
    """Refuse (ValueError, one line) a file whose runs or trials do not vouch for each other.

    * Every run that names a study comes with that study: a run whose study the file lacks (a
      file of results tables only, or a study renamed in the file) would land on the storage's
      trial numbers of another group's study.
    * A sweep run's trial is in the file's study, its seed among the trial's seeds and its
      hyperparameters the trial's.
    * Every COMPLETE trial added to a study of the storage (a merge), or to a study of this
      platform (one with a ``uuid``), comes with its agents, and its value is their mean: a file
      carrying a study's uuid cannot append trials that no agents stand behind.
    """
    by_name = {s.study_name: s for s in studies}
    trials = {name: {t.number: t for t in s.get_trials(deepcopy=False)} for name, s in by_name.items()}
    agents: dict[tuple[str, int], list[db.RunRecord]] = {}
    for run in runs:
        r = run.record
        if r.study_name is None:
            continue
        if r.study_name not in by_name:
            where = "the file has no Optuna studies" if not has_studies else "the file does not carry that study"
            raise ValueError(f"run {run.id} names study {r.study_name!r}, but {where}; runs are imported only with "
                             "their study (export with `sweeper export`)")
        if r.trial_number is None:
            continue
        trial = trials[r.study_name].get(r.trial_number)
        if trial is None:
            raise ValueError(f"run {run.id} names trial {r.trial_number} of study {r.study_name!r}, which the file's "
                             "study does not have")
        seeds = trial.user_attrs.get("seeds")
        if seeds is not None and r.seed not in seeds:
            raise ValueError(f"run {run.id}: seed {r.seed} is not one of trial {r.trial_number}'s seeds in study "
                             f"{r.study_name!r}")
        hp = trial.user_attrs.get("hyperparameters")
        if hp is not None and db.results.canonical_json(hp) != db.results.canonical_json(r.hyperparameters):
            raise ValueError(f"run {run.id}: its hyperparameters are not those of trial {r.trial_number} of study "
                             f"{r.study_name!r}")
        agents.setdefault((r.study_name, r.trial_number), []).append(r)
    for p in plans:
        if p.action not in ("create", "merge") or (p.action == "create" and not by_name[p.name].user_attrs.get("uuid")):
            continue
        for t in p.add:
            if t.state != TrialState.COMPLETE:
                continue
            rows = agents.get((p.name, t.number), [])
            seeds = t.user_attrs.get("seeds")
            finals = [r.final_return for r in rows]
            if not rows or (seeds is not None and sorted(r.seed for r in rows) != sorted(seeds)) \
                    or any(f is None for f in finals) or not math.isclose(t.value, statistics.fmean(finals),
                                                                          rel_tol=1e-9, abs_tol=1e-9):
                raise ValueError(f"trial {t.number} of study {p.name!r} is COMPLETE with value {t.value!r}, but the "
                                 f"file's agents of that trial ({len(rows)}) do not give that value; a trial is "
                                 "imported only with the agents behind it")

