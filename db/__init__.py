"""Per-agent results storage: the only package that speaks SQL (docs/DESIGN.md, "Results schema").

The results tables (``runs``, ``evaluations``, ``schema_meta``) live next to Optuna's tables in
the same database. Everything crosses this package's boundary as plain Python data.
"""

from db.leases import LeaseRow, LeaseStore, WorkerRow
from db.models import METHODS, PHASES, SCHEMA_VERSION, STATUSES
from db.results import ResultsDB, RunRecord
from db.storage import StorageError, resolve_url
from db.transfer import ImportSummary, export_results, import_results

__all__ = [
    "METHODS",
    "PHASES",
    "SCHEMA_VERSION",
    "STATUSES",
    "ImportSummary",
    "LeaseRow",
    "LeaseStore",
    "WorkerRow",
    "ResultsDB",
    "RunRecord",
    "StorageError",
    "export_results",
    "import_results",
    "resolve_url",
]
