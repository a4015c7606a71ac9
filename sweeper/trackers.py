"""Agents' curves in the tracker researchers already use: TensorBoard event files.

With ``$SWEEPER_TENSORBOARD`` set to a directory, each agent a command stores (a baseline or grid
trial's agents, a final seed, ``train``'s agents) becomes one TensorBoard run under it, named by
its study, trial and seed (:func:`run_path`), holding its evaluation curve (``eval/return``
against environment steps), its final return (``final_return`` at its total steps) and a text
``run`` naming study, trial, seed, task, method, status and hyperparameters. They are written by
the process that stored the agents, after the storage took them: a failed write is a warning, never
a lost result. ``tensorboard --logdir DIR`` shows them; the writer is tensorboardX (the
``tracking`` extra).
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from collections.abc import Sequence
from pathlib import Path

import db
from sweeper import diagnostics
from sweeper.errors import UsageError

TENSORBOARD_ENV = "SWEEPER_TENSORBOARD"
RETURN_TAG = "eval/return"
FINAL_TAG = "final_return"
RUN_TAG = "run"
_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]")


def directory() -> Path | None:
    """``$SWEEPER_TENSORBOARD`` as a directory, None when unset or empty; a UsageError (one line)
    when the writer is not installed or the directory could not be made and written (checked
    without making it: a refused or read-only command leaves nothing behind)."""
    text = os.environ.get(TENSORBOARD_ENV, "").strip()
    if not text:
        return None
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        raise UsageError(
            f"${TENSORBOARD_ENV} needs tensorboardX: pip install 'outer-ppo-sweeper[tracking]' "
            f"(or unset ${TENSORBOARD_ENV})"
        ) from None
    path = Path(text).expanduser()
    existing = next(p for p in (path, *path.parents) if p.exists() or p == p.parent)
    if not (existing.is_dir() and os.access(existing, os.W_OK | os.X_OK)):
        what = (
            "is not a writable directory" if existing == path else f"cannot be made in {existing}"
        )
        raise UsageError(
            f"${TENSORBOARD_ENV}={text!r} {what}; allowed: a directory this user can write"
        )
    return path


def _part(text: str) -> str:
    """One path component: unsafe characters as ``_``, never empty, ``.`` or ``..``."""
    safe = _UNSAFE.sub("_", text).lstrip(".")
    return safe or "_"


def run_path(record: db.RunRecord, adhoc_group: str) -> Path:
    """The run of one agent, relative to the tracker's directory: ``STUDY/trial-N/seed-S`` (a
    baseline or grid trial), ``STUDY/seed-S`` (finals), ``adhoc/GROUP/seed-S`` (``train``)."""
    seed = f"seed-{record.seed}"
    if record.study_name is None:
        return Path("adhoc", _part(adhoc_group), seed)
    if record.trial_number is None:
        return Path(_part(record.study_name), seed)
    return Path(_part(record.study_name), f"trial-{record.trial_number:04d}", seed)


def adhoc_group(task: str, method: str) -> str:
    """The folder of one ``train`` command's agents: its task, method and UTC start time."""
    return f"{task}-{method}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{os.getpid()}"


def write(root: Path, records: Sequence[db.RunRecord], group: str = "") -> None:
    """Write each record as one TensorBoard run under ``root`` (see :func:`run_path`)."""
    for record in records:
        _write_run(root / run_path(record, group), record)


def _write_run(run: Path, record: db.RunRecord) -> None:
    """One events file, written synchronously (no writer thread per agent)."""
    from tensorboardX import summary
    from tensorboardX.event_file_writer import EventsWriter
    from tensorboardX.proto import event_pb2

    run.mkdir(parents=True, exist_ok=True)
    writer = EventsWriter(str(run / "events"))
    now = time.time()
    points = [(summary.text(RUN_TAG, _describe(record)), 0)]
    points += [
        (summary.scalar(RETURN_TAG, value), step)
        for step, value in record.evaluations
        if value is not None and math.isfinite(value)
    ]
    if record.final_return is not None and math.isfinite(record.final_return):
        points.append((summary.scalar(FINAL_TAG, record.final_return), record.total_timesteps))
    try:
        for made, step in points:
            writer.write_event(event_pb2.Event(summary=made, step=step, wall_time=now))
    finally:
        writer.close()


def _describe(record: db.RunRecord) -> str:
    facts = {
        "study": record.study_name,
        "trial": record.trial_number,
        "seed": record.seed,
        "phase": record.phase,
        "task": record.task,
        "method": record.method,
        "status": record.status,
        "total_timesteps": record.total_timesteps,
        "hyperparameters": dict(record.hyperparameters),
    }
    return "```json\n" + json.dumps(facts, indent=1, sort_keys=True) + "\n```"


def track(records: Sequence[db.RunRecord], group: str = "") -> None:
    """Write ``records`` to the trackers the environment asks for (none: nothing). Called after
    they are stored; a tracker that cannot write is one warning, the sweep goes on."""
    try:
        root = directory()
    except UsageError as e:
        diagnostics.warn(f"tracking skipped: {e}")
        return
    if root is None or not records:
        return
    try:
        write(root, records, group)
    except OSError as e:
        diagnostics.warn(
            f"tracking: could not write {len(records)} agents to {root} ({e}); they are stored"
        )
