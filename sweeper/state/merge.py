"""Merging an Optuna study from a shared file into a storage, by its identity.

A study of the same name is the same study when the uuids (recorded by every study this platform
makes) match, or, where one has none, when its trials are a prefix of the other's; then the
trials the destination lacks are appended in order, keeping the trial numbers the results rows
refer to. Another study of the same name, or one under this platform's names (``task/method``,
``task/method@paper``) that it did not make, is refused before anything is written.
``check_runs`` holds the file's runs and trials to each other, ``check_space`` every added trial
to the destination's search space, and ``copies`` turns the plans into the row copies that
``db.import_results`` writes with the runs in one transaction. An unfinished trial is copied FAIL
without its runs, never work to do here. The caller plans and writes under the studies' locks
(``db.leases.LeaseStore.study_locks``), so no trial is numbered between the plan and the write.
The whole rule set: docs/decisions/sweeper.md, "sweeper/state/merge.py".
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

import db
import db.optuna_rows
import db.transfer
from studies import coopt as C
from studies import hparams as H
from studies import methods as M
from studies import presets
from studies import search_space as S
from sweeper.state.studies import foreign, is_sweeper_name, not_made_here

UNFINISHED = (TrialState.RUNNING, TrialState.WAITING)
DONE_FAILURES: tuple[str, ...] = ("an agent never had a finite evaluation", "diverged")
"""The ``failure`` of a FAIL trial that counts as done (its agents trained, none had a finite
evaluation): ``sweeper.execution.jobs.NO_FINITE_EVALUATION`` and version 1's name for it, as the
grid stage adopts them (``sweeper.stages.grids.LEGACY_DONE_FAILURES``; a test keeps them equal)."""


@dataclass(frozen=True)
class StudyPlan:
    name: str
    action: str  # 'create' | 'merge' | 'same' | 'conflict'
    add: tuple[FrozenTrial, ...] = ()
    reason: str = ""
    have: int = 0
    """The trials the destination's study held when planned."""
    attrs: Mapping[str, Any] = field(default_factory=dict, compare=False)
    """The study's attributes after the import: the destination's, and the file's it lacks."""

    @property
    def unfinished(self) -> tuple[FrozenTrial, ...]:
        return tuple(t for t in self.add if t.state in UNFINISHED)


def _params(t: FrozenTrial) -> str:
    return json.dumps(t.params, sort_keys=True, default=str)


def plan(src: optuna.Study, dst_storage: optuna.storages.BaseStorage) -> StudyPlan:
    """What importing ``src`` into ``dst_storage`` does (see the module docstring). ValueError (one
    line) for a study whose trials are not numbered 0, 1, 2 ... as Optuna numbers them."""
    name = src.study_name
    if is_sweeper_name(name) and foreign(src):
        return StudyPlan(name, "conflict", reason=not_made_here(src))
    theirs = sorted(src.get_trials(deepcopy=False), key=lambda t: t.number)
    numbers = [t.number for t in theirs]
    if numbers != list(range(len(theirs))):
        wrong = next(n for i, n in enumerate(numbers) if n != i)
        raise ValueError(
            f"its {len(theirs)} trials are not numbered 0..{len(theirs) - 1} (trial {wrong} is out of "
            "place); allowed: trials numbered as Optuna numbers them"
        )
    try:
        dst = optuna.load_study(study_name=name, storage=dst_storage)
    except KeyError:
        return StudyPlan(name, "create", tuple(theirs), attrs=dict(src.user_attrs))
    if dst.directions != src.directions:
        return StudyPlan(name, "conflict", reason="it optimises in another direction")
    a, b = src.user_attrs.get("uuid"), dst.user_attrs.get("uuid")
    if a and b and a != b:
        return StudyPlan(
            name, "conflict", reason=f"it is another study (uuid {str(a)[:8]}, yours {str(b)[:8]})"
        )
    ours = sorted(dst.get_trials(deepcopy=False), key=lambda t: t.number)
    for t, o in zip(theirs, ours):
        if _params(t) != _params(o):
            return StudyPlan(
                name, "conflict", reason=f"its trial {t.number} has other parameters than yours"
            )
    missing = tuple(theirs[len(ours) :])
    return StudyPlan(
        name,
        "merge" if missing else "same",
        missing,
        have=len(ours),
        attrs={**src.user_attrs, **dst.user_attrs},
    )


def unfinished_reason(trial: FrozenTrial) -> str:
    """The ``failure`` of a trial the file holds unfinished, as the destination records it."""
    return f"unfinished in the imported file ({trial.state.name}): not work to do here"


def copies(plans: Sequence[StudyPlan]) -> list[db.optuna_rows.StudyCopy]:
    """The row copies (``db.optuna_rows``) that carry out the create and merge plans, by study
    name: a merge checked against the trials it was planned with, unfinished trials FAIL."""
    return [
        db.optuna_rows.StudyCopy(
            p.name,
            p.action == "create",
            tuple(t.number for t in p.add),
            expected_trials=None if p.action == "create" else p.have,
            as_failed=tuple((t.number, unfinished_reason(t)) for t in p.unfinished),
        )
        for p in sorted(plans, key=lambda p: p.name)
        if p.action in ("create", "merge")
    ]


def left_out(plans: Sequence[StudyPlan]) -> set[tuple[str, int]]:
    """(study, trial number) of the trials copied FAIL as unfinished: their runs are not imported."""
    return {
        (p.name, t.number) for p in plans if p.action in ("create", "merge") for t in p.unfinished
    }


def check_runs(
    studies: Sequence[optuna.Study],
    plans: Sequence[StudyPlan],
    runs: Sequence[db.transfer.SourceRun],
    has_studies: bool,
) -> None:
    """Refuse (ValueError, one line) a file whose runs or trials do not vouch for each other.

    * Every run that names a study comes with that study: a run whose study the file lacks (a
      file of results tables only, or a study renamed in the file) would land on the storage's
      trial numbers of another group's study.
    * A sweep run's trial is in the file's study, its seed among the trial's seeds and its
      hyperparameters the trial's.
    * Every COMPLETE trial added to a study of the storage (a merge), to a study under one of this
      platform's names (whatever its attributes: with or without a ``uuid``) or to any study with a
      ``uuid``, comes with its agents, and its value is their mean; a FAIL trial that counts as done
      (``DONE_FAILURES``) comes with its agents, one without a finite evaluation among them. A file
      cannot add trials that no agents stand behind. (A plain Optuna study under another name, which
      no stage reads, is imported as it is.)
    """
    by_name = {s.study_name: s for s in studies}
    trials = {
        name: {t.number: t for t in s.get_trials(deepcopy=False)} for name, s in by_name.items()
    }
    agents: dict[tuple[str, int], list[db.RunRecord]] = {}
    for run in runs:
        r = run.record
        if r.study_name is None:
            continue
        if r.study_name not in by_name:
            where = (
                "the file has no Optuna studies"
                if not has_studies
                else "the file does not carry that study"
            )
            raise ValueError(
                f"run {run.id} names study {r.study_name!r}, but {where}; runs are imported only with "
                "their study (export with `sweeper export`)"
            )
        if r.trial_number is None:
            continue
        trial = trials[r.study_name].get(r.trial_number)
        if trial is None:
            raise ValueError(
                f"run {run.id} names trial {r.trial_number} of study {r.study_name!r}, which the file's "
                "study does not have"
            )
        seeds = trial.user_attrs.get("seeds")
        if seeds is not None and r.seed not in seeds:
            raise ValueError(
                f"run {run.id}: seed {r.seed} is not one of trial {r.trial_number}'s seeds in study "
                f"{r.study_name!r}"
            )
        hp = trial.user_attrs.get("hyperparameters")
        if hp is not None and db.results.canonical_json(hp) != db.results.canonical_json(
            r.hyperparameters
        ):
            raise ValueError(
                f"run {run.id}: its hyperparameters are not those of trial {r.trial_number} of study "
                f"{r.study_name!r}"
            )
        agents.setdefault((r.study_name, r.trial_number), []).append(r)
    for p in plans:
        if p.action not in ("create", "merge") or (
            p.action == "create"
            and not is_sweeper_name(p.name)
            and not by_name[p.name].user_attrs.get("uuid")
        ):
            continue
        for t in p.add:
            rows = agents.get((p.name, t.number), [])
            seeds = t.user_attrs.get("seeds")
            finals = [r.final_return for r in rows]
            scored = [f for f in finals if f is not None]
            if t.state == TrialState.COMPLETE:
                if (
                    not rows
                    or (seeds is not None and sorted(r.seed for r in rows) != sorted(seeds))
                    or len(scored) < len(finals)
                    or t.value is None
                    or not math.isclose(
                        t.value, statistics.fmean(scored), rel_tol=1e-9, abs_tol=1e-9
                    )
                ):
                    raise ValueError(
                        f"trial {t.number} of study {p.name!r} is COMPLETE with value {t.value!r}, but "
                        f"the file's agents of that trial ({len(rows)}) do not give that value; a trial "
                        "is imported only with the agents behind it"
                    )
            elif t.state == TrialState.FAIL and t.user_attrs.get("failure") in DONE_FAILURES:
                if (
                    not rows
                    or (seeds is not None and sorted(r.seed for r in rows) != sorted(seeds))
                    or all(f is not None for f in finals)
                ):
                    raise ValueError(
                        f"trial {t.number} of study {p.name!r} is FAIL as done ({t.user_attrs['failure']}), "
                        f"but the file's agents of that trial ({len(rows)}) are not its agents with one "
                        "that never had a finite evaluation; a trial is imported only with the agents "
                        "behind it"
                    )


# --------------------------------------------------------------------------- search spaces
@dataclass(frozen=True)
class _Param:
    """One Optuna parameter of a study's search space: the hyperparameter ``dim`` it sets, as an
    integer (``pow2``: its base-2 exponent) or a float in [low, high], or one of ``values`` (a grid axis)."""

    name: str
    dim: str
    kind: str  # 'int' | 'pow2' | 'float'
    low: float
    high: float
    values: tuple[float, ...] = ()

    def allowed(self) -> str:
        if self.values:
            return f"one of {', '.join(f'{v:g}' for v in self.values)}"
        return f"{'an integer' if self.kind != 'float' else 'a number'} in [{self.low:g}, {self.high:g}]"

    def holds(self, value: Any) -> bool:
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            return False
        if self.kind != "float":
            return isinstance(value, int) and self.low <= value <= self.high
        if self.values:
            return any(math.isclose(value, v, rel_tol=1e-9, abs_tol=1e-12) for v in self.values)
        slack = 1e-9 * max(abs(self.low), abs(self.high))
        return self.low - slack <= value <= self.high + slack

    def value(self, param: Any) -> Any:
        """The hyperparameter's value that parameter value ``param`` stands for."""
        return 2**param if self.kind == "pow2" else param


def _tpe_params(space: Sequence[S.Dimension]) -> dict[str, _Param]:
    """The parameters that ``sweeper.stages.baseline.suggest_baseline`` suggests over ``space``."""
    out = {}
    for d in space:
        name = f"log2_{d.name}" if d.scale == "pow2" else d.name
        kind = "pow2" if d.scale == "pow2" else "int" if d.scale == "int" else "float"
        out[name] = _Param(name, d.name, kind, d.low, d.high)
    return out


def search_space(name: str) -> tuple[str, dict[str, _Param]]:
    """The destination's search space of study ``name`` (a name of this platform), from the name
    alone: ('tpe', parameters) of the baseline and the co-optimisations, ('grid', axes) of a grid
    method (the values of every stride, 0.0 of ``--with-zero`` too), ('none', {}) where a study has
    no trials (paper-row finals)."""
    _, _, method = name.partition("/")
    if method == M.BASELINE:
        return "tpe", _tpe_params(S.BASELINE_SPACE)
    base = C.base_of(method)
    if base is not None:
        return "tpe", _tpe_params(C.space(base))
    if method in M.GRIDS:
        grid = M.GRIDS[method]
        return "grid", {
            axis: _Param(
                axis, axis, "float", *grid.bounds(axis, True), values=grid.values(axis, True)
            )
            for axis, _ in grid.axes
        }
    return "none", {}


def _same_value(a: Any, b: Any) -> bool:
    if (
        isinstance(a, (int, float))
        and isinstance(b, (int, float))
        and not isinstance(a, bool)
        and not isinstance(b, bool)
    ):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def _sets(attrs: Mapping[str, Any]) -> dict[str, Any]:
    """The study's ``--set`` values (its ``sets`` attribute: [name, value] pairs)."""
    raw = attrs.get("sets") or []
    if not isinstance(raw, list) or not all(
        isinstance(s, list) and len(s) == 2 and isinstance(s[0], str) for s in raw
    ):
        raise ValueError(
            "its 'sets' attribute is not a list of [name, value] pairs; allowed: what sweeper records"
        )
    return {k: v for k, v in raw}


def check_space(plans: Sequence[StudyPlan]) -> None:
    """Refuse (ValueError, one line) a trial added to a study under one of this platform's names
    that is not of the destination's search space (``search_space``), whatever the study's
    attributes: every parameter (a WAITING trial's fixed ones too) is a parameter of the space, in
    range; a grid point's ``grid_id`` is a point of the grid; and a COMPLETE trial, which later
    stages may train again (the frozen base, finals), records the hyperparameters it was trained
    with: each valid (``studies.hparams``), the searched ones its parameters, the others of the space
    fixed by the study's ``--set`` values."""
    for p in plans:
        if p.action not in ("create", "merge") or not is_sweeper_name(p.name):
            continue
        kind, params = search_space(p.name)
        for t in p.add:
            where = f"trial {t.number} of study {p.name!r}"
            if kind == "none":
                raise ValueError(
                    f"{where}: this study holds no trials (final agents only); allowed: none"
                )
            given = dict(t.params)
            fixed = t.system_attrs.get("fixed_params") if t.state == TrialState.WAITING else None
            if fixed is not None:
                if not isinstance(fixed, dict):
                    raise ValueError(
                        f"{where} is WAITING with fixed parameters that are not a mapping"
                    )
                given.update(fixed)
            for name, value in given.items():
                spec = params.get(name)
                if spec is None:
                    raise ValueError(
                        f"{where} has parameter {str(name)[:40]!r}, which is not of the study's search "
                        f"space; allowed: {', '.join(params)}"
                    )
                if not spec.holds(value):
                    raise ValueError(
                        f"{where}: {name} = {str(value)[:40]} is outside the search space; allowed: "
                        f"{spec.allowed()}"
                    )
            if kind == "grid":
                _check_grid_id(where, t, p.name)
            if t.state == TrialState.COMPLETE:
                _check_trained(where, t, kind, params, p.attrs)


def _check_grid_id(where: str, t: FrozenTrial, name: str) -> None:
    gid = t.user_attrs.get("grid_id")
    if gid is None:
        return
    size = len(M.GRIDS[name.partition("/")[2]].points(1, with_zero=True))
    if isinstance(gid, bool) or not isinstance(gid, int) or not 0 <= gid < size:
        raise ValueError(
            f"{where}: grid_id {str(gid)[:40]} is not a point of the grid; allowed: 0..{size - 1}"
        )


def _check_trained(
    where: str, t: FrozenTrial, kind: str, params: Mapping[str, _Param], attrs: Mapping[str, Any]
) -> None:
    hp = t.user_attrs.get("hyperparameters")
    if not isinstance(hp, dict):
        raise ValueError(
            f"{where} is COMPLETE without the hyperparameters it was trained with (its "
            "'hyperparameters' attribute); allowed: trials recorded by sweeper"
        )
    for key, value in hp.items():
        if key in H.BY_NAME:
            try:
                H.BY_NAME[key].validate(value)
            except ValueError as e:
                raise ValueError(f"{where}: its hyperparameters: {e}") from None
    if "preset" in hp:
        try:
            presets.get(hp["preset"])
        except (KeyError, TypeError):
            raise ValueError(
                f"{where}: its hyperparameters name preset {str(hp['preset'])[:40]!r}; allowed: "
                f"{', '.join(presets.PRESETS)}"
            ) from None
    try:
        sets = _sets(attrs) if kind == "tpe" else {}
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    for spec in params.values():
        have = hp.get(spec.dim)
        if spec.name in t.params:
            want = spec.value(t.params[spec.name])
            if not _same_value(have, want):
                raise ValueError(
                    f"{where}: it was trained with {spec.dim} = {str(have)[:40]}, not its parameter's "
                    f"{want!r}; allowed: the values it searched"
                )
        elif kind == "grid":
            raise ValueError(
                f"{where} has no value of grid axis {spec.name}; allowed: a point of the grid"
            )
        elif spec.dim not in sets or not _same_value(have, sets[spec.dim]):
            raise ValueError(
                f"{where}: {spec.dim} = {str(have)[:40]} is neither searched (parameter {spec.name}, "
                f"{spec.allowed()}) nor fixed by the study's --set values; allowed: one or the other"
            )
