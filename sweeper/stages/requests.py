"""What a sweep command asks for, as one frozen value per command, checked before anything opens.

The command line parses its options into these, the Python API builds them from its keyword
arguments, both with :meth:`Where.of` (each field from the value of its name), and
``sweeper.stages.protocol`` runs them: an option is a field here, passed down as part of its
request, not as a positional parameter through every layer.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Self

from studies import coopt, search_space
from studies.formatting import duration
from sweeper import limits
from sweeper.config import check_sets, get_preset, get_task, parse_sets, resolve
from sweeper.errors import UsageError
from sweeper.execution.chunks import parse_chunk
from sweeper.stages.baseline import SweepOptions, check_target
from sweeper.state.leases import check_timing
from sweeper.state.pruning import check_pruner

Sets = Sequence[str] | Mapping[str, Any]
"""``--set``'s ``name=value`` strings, or a mapping name -> value (``sweeper.api``)."""

RUN_FIELDS: tuple[str, ...] = ("stop_after",)
"""The run options of every sweep (fields of :class:`Where` beyond ``storage``, ``workers`` and
``prefetch``): the command line adds them to each sweep command and ``plan``
(``sweeper.commands.options.RUN_OPTIONS``), the Python API takes them as keyword arguments."""

HPARAMS: tuple[str, ...] = ("tuned", "paper")
"""``final --hparams``: tuned (the storage's own baseline study and grids choose each method's
configuration) | paper (the paper's published rows, ``sweeper.stages.paper``)."""


@dataclass(frozen=True, kw_only=True)
class Where:
    """Where a sweep runs: ``storage`` (a URL; None: the default), ``workers`` (``--workers``: a
    number or 'auto'), ``prefetch`` (None: where there is a GPU); and for how long:
    ``stop_after`` (``--stop-after``: a duration, or seconds; None: until the targets), checked
    when the request is made."""

    storage: str | None = None
    workers: str = "1"
    prefetch: bool | None = None
    stop_after: str | float | None = None

    def __post_init__(self) -> None:
        stop_after_seconds(self.stop_after)

    @classmethod
    def of(cls, values: Mapping[str, Any], run: Mapping[str, Any] | None = None) -> Self:
        """The request of a command's parsed options or an API call's arguments (``locals()``)
        and its run options (``run``, names of ``RUN_FIELDS``; another is refused): each field
        from the value of its name, the other names left out; ``sets`` and ``also`` as tuples
        where they are lists (a mapping of settings kept). Checked later (``protocol``)."""
        for name in run or {}:
            if name not in RUN_FIELDS:
                allowed = ", ".join(RUN_FIELDS) or "none"
                raise UsageError(f"{name}= is not allowed; allowed run options: {allowed}")
        values = {**values, **(run or {})}
        given = {f.name: values[f.name] for f in fields(cls) if f.name in values}
        for name in ("sets", "also"):
            if isinstance(given.get(name), list):
                given[name] = tuple(given[name])
        return cls(**given)

    def plan_notes(self, stages: Sequence[tuple[str, float]]) -> tuple[PlanNote, ...]:
        """What the run options say of a plan of this request (``sweeper plan``), given its
        stages (a name and the estimated wall seconds each, in the order they run): none when no
        run option bounds the run. ``--stop-after``: the stages that fit whole, the share of the
        estimated work, and how many runs of that length finish it (each resumes the last)."""
        limit = stop_after_seconds(self.stop_after)
        if limit is None:
            return ()
        total, elapsed, fit = sum(w for _, w in stages), 0.0, []
        for name, wall in stages:
            if elapsed + wall > limit:
                break
            elapsed += wall
            fit.append(name)
        share = min(1.0, limit / total) if total > 0 else 1.0
        runs = max(1, math.ceil(total / limit))
        value = {"seconds": limit, "fit": fit, "share": round(share, 4), "runs": runs}
        text = (
            f"with --stop-after {self.stop_after}: {len(fit)} of {len(stages)} rows fit whole"
            f"{' (' + ', '.join(fit) + ')' if fit else ''}, about {share:.0%} of the estimated "
            f"{duration(total)}; {runs} run(s) of it finish the plan, each resuming where the last "
            "stopped"
        )
        return (PlanNote("stop_after", value, text),)


@dataclass(frozen=True)
class PlanNote:
    """A run option's word on a plan: ``key`` and ``value`` for ``plan --json``, ``text`` the
    line the table's reader gets."""

    key: str
    value: Any
    text: str


@dataclass(frozen=True, kw_only=True)
class TuningRequest(Where):
    """``baseline`` (``outer`` None) or ``coopt METHOD`` (``outer`` that outer method): TPE
    toward ``trials`` COMPLETE trials. ``preset`` None: the default, paper."""

    task: str
    outer: str | None = None
    trials: int = search_space.BASELINE_TRIALS
    preset: str | None = None
    seed: int = 0
    sets: Sets = ()
    max_failures: int | None = None
    pruner: str = "none"


@dataclass(frozen=True, kw_only=True)
class GridRequest(Where):
    """``grid METHOD``: every point of ``method``'s grid on the base frozen at ``freeze_at``.
    ``preset`` None: the baseline study's; ``seed`` None: the baseline study's."""

    task: str
    method: str
    freeze_at: int = search_space.FREEZE_AT
    preset: str | None = None
    chunk: str | int | None = "auto"
    seed: int | None = None
    with_zero: bool = False


@dataclass(frozen=True, kw_only=True)
class FinalRequest(Where):
    """``final``: ``seeds`` fresh agents per method; ``trials`` None: the protocol's 600;
    ``hparams`` 'paper': the paper's published rows (``sweeper.stages.paper``)."""

    task: str
    method: str = "all"
    seeds: int = search_space.FINAL_SEEDS
    trials: int | None = None
    preset: str | None = None
    allow_partial: bool = False
    hparams: str = "tuned"


@dataclass(frozen=True, kw_only=True)
class PipelineRequest(Where):
    """``pipeline``: the baseline, the protocol's grids, then the finals. ``trials``,
    ``freeze_at``, ``seeds``: the preset's where None; ``also`` (``--with``): opt-in grids and
    co-optimisations run after the protocol's, their finals with theirs."""

    task: str
    preset: str | None = None
    trials: int | None = None
    freeze_at: int | None = None
    seeds: int | None = None
    chunk: str | int | None = "auto"
    seed: int = 0
    sets: Sets = ()
    max_failures: int | None = None
    pruner: str = "none"
    with_zero: bool = False
    also: Sequence[str] = ()


@dataclass(frozen=True)
class GridSpec:
    """A grid stage's checked settings (``sweeper.stages.grids.GridStage``): ``chunk`` points per
    program (None: as many as fit the devices), ``seed`` None: the baseline study's."""

    task: str
    method: str
    freeze_at: int
    preset: str | None
    chunk: int | None
    seed: int | None = None
    with_zero: bool = False


@dataclass(frozen=True)
class PipelineTargets:
    """A pipeline's checked targets: baseline ``trials``, ``freeze_at``, final ``seeds`` per
    method, ``chunk`` (grid points per program; None: auto), the opt-in ``extra_grids`` and
    ``coopts`` (``coopt-METHOD`` names), in the order asked for."""

    trials: int
    freeze_at: int
    seeds: int
    chunk: int | None
    extra_grids: tuple[str, ...] = ()
    coopts: tuple[str, ...] = ()
    also: tuple[str, ...] = ()


DURATION_PART = re.compile(r"(\d+(?:\.\d+)?)([smhd]?)")
"""One part of a ``--stop-after`` duration: a number and its unit (none: seconds)."""
UNIT_SECONDS = {"": 1.0, "s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}
MAX_STOP_AFTER = 366 * 86400.0
"""The longest ``--stop-after``: a year (a longer one is a typo, not a limit)."""


def stop_after_seconds(value: object) -> float | None:
    """``--stop-after`` in seconds (None: no limit): a positive number of seconds, or a duration
    of parts with units s, m, h, d (``90m``, ``3h``, ``1h30m``); a UsageError for anything else."""
    if value is None:
        return None
    refused = UsageError(
        f"--stop-after {value!r} is not allowed; allowed: a positive duration, in seconds (5400) "
        "or with units s, m, h, d (90m, 3h, 1h30m), at most 366d"
    )
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise refused
    if isinstance(value, str):
        text = value.strip().lower()
        parts = DURATION_PART.findall(text)
        whole = "".join(number + unit for number, unit in parts) == text
        if not text or not whole or (len(parts) > 1 and any(not unit for _, unit in parts)):
            raise refused
        seconds = sum(float(number) * UNIT_SECONDS[unit] for number, unit in parts)
    else:
        seconds = float(value)
    if not (math.isfinite(seconds) and 0 < seconds <= MAX_STOP_AFTER):
        raise refused
    return seconds


def sweep_options(
    task: str,
    preset: str,
    seed: int,
    sets: Sets,
    max_failures: int | None = None,
    pruner: str = "none",
    methods: Sequence[str] = ("baseline",),
) -> SweepOptions:
    """A tuning sweep's options, every one checked before anything is opened or written (what a
    trial would only find when it is made: a seed out of range, a ``--set`` of a hyperparameter
    that a method of ``methods`` does not own)."""
    t = get_task(limits.text(task, "--task", "a task name (see `sweeper tasks`)"))
    get_preset(limits.text(preset, "--preset", "a budget preset"))
    seed = limits.seed(seed)
    if max_failures is not None:
        max_failures = limits.count(max_failures, "--max-failures", limits.MAX_TRIALS)
    fixed = check_sets(sets, t) if isinstance(sets, Mapping) else parse_sets(sets, t)
    for method in methods:  # the values every trial starts from, as a trial resolves them
        resolve(task, method, preset, fixed)
    return SweepOptions(
        preset=preset,
        seed=seed,
        sets=tuple(sorted(fixed.items())),
        max_failures=max_failures,
        pruner=check_pruner(limits.text(pruner, "--pruner", "none | median | hyperband")),
    )


def check_run(storage: str | None, prefetch: bool | None = None, **switches: Any) -> None:
    """The options every sweep command shares, checked before the storage is opened: ``storage``
    (a string or None), ``prefetch`` (True, False or None), ``switches`` (``--flag`` name with
    underscores -> True or False), and the environment's timing settings (``check_timing``)."""
    limits.storage(storage)
    limits.optional_switch(prefetch, "--prefetch")
    for name, value in switches.items():
        limits.switch(value, "--" + name.replace("_", "-"))
    check_timing()


def with_methods(names: Sequence[str]) -> tuple[str, ...]:
    """``pipeline --with``: what the pipeline runs beside the protocol, each once, in the order
    given: opt-in outer methods (their grids after the protocol's) and co-optimised variants
    ``coopt-METHOD`` (their TPE studies after the grids, toward the baseline's target); the
    finals of all of them with the protocol's. UsageError naming the allowed ones."""
    allowed = coopt.pipeline_extras()
    out: list[str] = []
    for name in names:
        if name not in allowed:
            raise UsageError(
                f"--with {name!r} is not allowed; allowed: {' | '.join(allowed)} (an opt-in method's "
                "grid, or a co-optimisation, and its finals; the protocol's run anyway)"
            )
        if name not in out:
            out.append(name)
    return tuple(out)


def pipeline_targets(
    preset: str,
    trials: int | None,
    freeze_at: int | None,
    seeds: int | None,
    chunk: str | int | None,
) -> tuple[int, int, int]:
    """(trials, freeze_at, seeds) of ``pipeline`` (and ``plan``): the preset's defaults where not
    given, every value checked before anything runs (not when its stage is reached)."""
    p = get_preset(preset)
    trials = check_target(
        trials if trials is not None else p.pipeline_trials or search_space.BASELINE_TRIALS
    )
    freeze_at = limits.trials(
        freeze_at if freeze_at is not None else p.pipeline_freeze_at or search_space.FREEZE_AT,
        "--freeze-at",
    )
    seeds = limits.seeds(
        seeds if seeds is not None else p.pipeline_final_seeds or search_space.FINAL_SEEDS
    )
    if freeze_at > trials:
        raise UsageError(
            f"--freeze-at {freeze_at} is not allowed; allowed: 1..{trials} (the baseline trials)"
        )
    parse_chunk(chunk)
    return trials, freeze_at, seeds
