"""Merging an Optuna study from a shared file into a storage, by its identity.

Every study made by this platform records a ``uuid``. A study of the same name in the destination
is the same study when the uuids match, or, where one of them has none (an older file, or an
import killed before it copied the attributes), when its trials are a prefix of the other's
(number by number: the same parameters). Then the trials the destination lacks are appended in
order, so trial numbers, which the results rows refer to, stay the same; an import killed
half-way is completed by importing the file again. Another study of the same name (another uuid,
or different trials under the same numbers) is a conflict: the import is refused before anything
is written, since its runs would land on the destination's trial numbers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import optuna
from optuna.trial import FrozenTrial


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


def apply(p: StudyPlan, src: optuna.Study, dst_storage: optuna.storages.BaseStorage) -> int:
    """Carry out a create or merge plan; returns the trials added."""
    if p.action not in ("create", "merge"):
        return 0
    dst = optuna.create_study(study_name=p.name, storage=dst_storage, directions=src.directions, load_if_exists=True)
    study_id = dst_storage.get_study_id_from_name(p.name)
    for key, value in src.user_attrs.items():
        if key not in dst.user_attrs:
            dst.set_user_attr(key, value)
    for trial in p.add:
        dst_storage.create_new_trial(study_id, template_trial=trial)
    return len(p.add)
