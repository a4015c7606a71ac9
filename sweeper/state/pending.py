"""Trained results that could not be written to the storage, kept in local files until they are.

When a database stays unreachable past the write retries, a worker saves the rows of the job it
finished (with the leases they belong to and the worker id that held them) as JSON under
``$SWEEPER_PENDING`` (default ``~/.local/share/sweeper/pending``), in a folder per storage (a hash
of ``db.storage.storage_identity``: an SQLite file's real path, a server's user, host, port and
database, so two projects whose URLs read the same never share it). The next sweep command on that storage stores them
(:func:`replay`) before it reclaims anything: if the leases are still the old worker's running
leases, the rows are written and the trials healed from them; if another worker has meanwhile
reclaimed the work, the file is moved to ``discarded/`` and that work is trained again.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import tempfile
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import db
from sweeper import diagnostics, trackers

ENV_VAR = "SWEEPER_PENDING"


def folder(url: str) -> Path:
    root = os.environ.get(ENV_VAR, "").strip() or os.path.join(
        os.path.expanduser("~"), ".local", "share", "sweeper", "pending"
    )
    tag = hashlib.sha256(db.storage.storage_identity(url).encode()).hexdigest()[:16]
    return Path(root) / tag


def _record_dict(r: db.RunRecord) -> dict[str, Any]:
    return {
        "study_name": r.study_name,
        "trial_number": r.trial_number,
        "task": r.task,
        "suite": r.suite,
        "method": r.method,
        "phase": r.phase,
        "seed": r.seed,
        "hyperparameters": r.hyperparameters,
        "total_timesteps": r.total_timesteps,
        "final_return": db.results.finite_or_none(r.final_return),
        "status": r.status,
        "wall_seconds": r.wall_seconds,
        "created_at": (r.created_at or dt.datetime.now(dt.UTC)).isoformat(),
        "evaluations": [[s, db.results.finite_or_none(m)] for s, m in r.evaluations],
        "diverged_step": r.diverged_step,
    }


def save(
    url: str, owner: str, keys: Sequence[db.leases.LeaseKey], records: Sequence[db.RunRecord]
) -> Path:
    """Write one pending job atomically (temporary file, then rename); returns its path."""
    where = folder(url)
    where.mkdir(parents=True, exist_ok=True)
    body = {
        "owner": owner,
        "keys": [list(k) for k in keys],
        "records": [_record_dict(r) for r in records],
    }
    fd, tmp = tempfile.mkstemp(dir=where, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(body, f)
    path = where / f"{owner}-{uuid.uuid4().hex[:8]}.json"
    os.replace(tmp, path)
    return path


def _load(path: Path) -> tuple[str, list[db.leases.LeaseKey], list[db.RunRecord]]:
    body = json.loads(path.read_text())
    keys = [(str(s), str(k), int(i)) for s, k, i in body["keys"]]
    records = []
    for r in body["records"]:
        r = dict(
            r,
            created_at=dt.datetime.fromisoformat(r["created_at"]),
            evaluations=tuple((int(s), m) for s, m in r["evaluations"]),
        )
        records.append(db.RunRecord(**r))
    return str(body["owner"]), keys, records


def replay(url: str, store: db.LeaseStore) -> list[db.leases.LeaseKey]:
    """Store every pending job of this storage that still holds its leases; returns their keys."""
    where = folder(url)
    if not where.is_dir():
        return []
    stored: list[db.leases.LeaseKey] = []
    for path in sorted(where.glob("*.json")):
        try:
            owner, keys, records = _load(path)
        except (OSError, ValueError, KeyError, TypeError) as e:
            diagnostics.warn(f"{path} is not a readable pending-results file ({e}); left as it is")
            continue
        if store.commit(keys, owner, records):
            stored += keys
            path.unlink()
            trackers.track(records)
            diagnostics.emit(f"stored {len(records)} pending agents from {path}")
        else:
            gone = where / "discarded"
            gone.mkdir(exist_ok=True)
            os.replace(path, gone / path.name)
            diagnostics.warn(
                f"{path}: its work was reclaimed by another worker meanwhile; moved to {gone}"
            )
    return stored
