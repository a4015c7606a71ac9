"""The co-optimisation stage: the baseline's TPE stage over the base and one outer method's
hyperparameters together, study ``{task}/coopt-{method}`` (``studies.coopt``).

For a fair comparison with the baseline it is the baseline's stage itself
(``sweeper.stages.baseline.BaselineStage``) with another study name and space: the same sampler
(TPE with the recorded arguments, seeded per trial), 4 agent seeds per trial drawn as the
baseline draws them, the same exactly-once leases, targets, resumption, ``--pruner`` and
``--max-failures``. Its finals are ``sweeper final --method coopt-{method}`` (``FinalStage``: the
best of the first ``--trials`` completed trials, 64 fresh seeds).
"""

from __future__ import annotations

from studies import coopt
from sweeper.config import get_task
from sweeper.errors import UsageError
from sweeper.execution.jobs import Progress, noop
from sweeper.stages.baseline import BaselineStage, SweepOptions
from sweeper.state import studies
from sweeper.state.leases import Worker
from sweeper.state.storage import Storage


def coopt_method(method: str) -> str:
    """The run method of co-optimising outer method ``method`` (``coopt-{method}``); a UsageError
    naming the outer methods for anything else (the baseline, a variant, an unknown name)."""
    try:
        return coopt.name(coopt.check_outer(method))
    except ValueError as e:
        raise UsageError(str(e)) from None


def check_preset(storage: Storage, task: str, preset: str) -> None:
    """A co-optimisation is compared with the task's baseline: it must train at the baseline
    study's preset, where one exists."""
    base = studies.load_study(storage, studies.study_name(task, "baseline"))
    stored = None if base is None else base.user_attrs.get("preset")
    if stored is not None and stored != preset:
        raise UsageError(
            f"--preset {preset!r}: the baseline study of {task!r} used preset {stored!r}; a "
            f"co-optimisation is compared with it, so use --preset {stored}"
        )


def coopt_stage(
    storage: Storage,
    worker: Worker,
    task: str,
    method: str,
    target: int,
    options: SweepOptions,
    progress: Progress = noop,
) -> BaselineStage:
    """The stage of ``{task}/coopt-{method}`` toward ``target`` COMPLETE trials."""
    get_task(task)
    name = coopt_method(method)
    check_preset(storage, task, options.preset)
    return BaselineStage(
        storage, worker, task, target, options, progress, method=name, space=coopt.space(method)
    )
