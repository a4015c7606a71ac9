"""One storage URL for both Optuna's studies and the per-agent results tables.

``sqlite:///PATH`` (default ``data/sweeps.db``, one process at a time: Optuna warns that SQLite
is unsafe for parallel writers), ``postgresql://...`` for many machines. A bad URL, an unwritable
path, a file that is not a database or an unreachable server is a :class:`UsageError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import optuna
from sqlalchemy.exc import SQLAlchemyError

import db
from sweeper.errors import UsageError

optuna.logging.set_verbosity(optuna.logging.WARNING)


@dataclass
class Storage:
    url: str
    results: db.ResultsDB
    optuna: optuna.storages.BaseStorage

    def close(self) -> None:
        self.results.close()

    def __enter__(self) -> "Storage":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_storage(url: str | None, create: bool = True) -> Storage:
    """Open (and with ``create`` make) the storage; raises UsageError with a one-line message."""
    try:
        results = db.ResultsDB.open(url, create=create)
    except db.StorageError as e:
        raise UsageError(f"storage: {e}") from None
    resolved = results.url
    kwargs = {"connect_args": {"timeout": 60}} if resolved.startswith("sqlite") else {}
    try:
        storage = optuna.storages.RDBStorage(resolved, engine_kwargs=kwargs)
    except (SQLAlchemyError, ValueError, RuntimeError) as e:
        results.close()
        raise UsageError(f"storage {results.label}: Optuna cannot use it: {' '.join(str(e).split())[:300]}") from None
    return Storage(resolved, results, storage)


def study_names(storage: Storage) -> list[str]:
    return sorted(s.study_name for s in optuna.get_all_study_summaries(storage.optuna, include_best_trial=False))
