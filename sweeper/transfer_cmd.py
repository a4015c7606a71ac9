"""``sweeper export`` / ``sweeper import``: one SQLite file with the Optuna studies and results."""

from __future__ import annotations

import os
import tempfile

import optuna

import db
from sweeper import progress as P
from sweeper.errors import UsageError
from sweeper.storage import open_storage, study_names


def run_export(out: str, tasks: list[str], storage: str | None) -> None:
    out = os.path.abspath(out)
    if os.path.exists(out):
        raise UsageError(f"export file {out!r} already exists; allowed: a new file path (nothing was written)")
    parent = os.path.dirname(out)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        raise UsageError(f"export file {out!r}: directory {parent!r} does not exist or is not writable")
    with open_storage(storage, create=False) as st:
        names = [n for n in study_names(st) if not tasks or n.split("/")[0] in tasks]
        known = {n.split("/")[0] for n in study_names(st)} | set(st.results.runs_frame()["task"].unique())
        unknown = [t for t in tasks if t not in known]
        if unknown:
            raise UsageError(f"--task {', '.join(unknown)}: not in this storage; allowed: {', '.join(sorted(known)) or 'none'}")
        fd, tmp = tempfile.mkstemp(suffix=".db", dir=parent)
        os.close(fd)
        os.unlink(tmp)
        try:
            dst_url = f"sqlite:///{tmp}"
            for name in names:
                optuna.copy_study(from_study_name=name, from_storage=st.optuna, to_storage=dst_url)
            n_runs = db.export_results(st.results, tmp, tasks or None)
            os.replace(tmp, out)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    P.console.print(f"exported {len(names)} studies and {n_runs} runs to {out}")


def run_import(path: str, storage: str | None) -> None:
    path = os.path.abspath(path)
    if not os.path.isfile(path):
        raise UsageError(f"import file {path!r} does not exist; allowed: an SQLite file made by `sweeper export` or an Optuna SQLite storage")
    try:
        src_results = db.ResultsDB.open(path, create=False)
        src_results.close()
    except db.StorageError as e:
        if "not an SQLite" in str(e) or "not a database" in str(e).lower():
            raise UsageError(f"import: {e}") from None
    src_url = f"sqlite:///{path}"
    try:
        src_names = [s.study_name for s in optuna.get_all_study_summaries(src_url, include_best_trial=False)]
    except Exception as e:  # noqa: BLE001 - any failure to read it as Optuna storage is a user error
        raise UsageError(f"import {path!r}: not a readable Optuna/sweeper SQLite file ({' '.join(str(e).split())[:200]})") from None
    with open_storage(storage) as st:
        have = set(study_names(st))
        copied, skipped = [], []
        for name in src_names:
            if name in have:
                skipped.append(name)
                continue
            optuna.copy_study(from_study_name=name, from_storage=src_url, to_storage=st.optuna)
            copied.append(name)
        try:
            summary = db.import_results(path, st.results)
        except db.StorageError as e:
            raise UsageError(f"import: {e}") from None
    P.console.print(f"studies copied: {len(copied)}; already present (kept as they are): {len(skipped)}")
    if summary.missing_results_tables:
        P.console.print("this file has no results tables (a plain Optuna storage): per-agent rows are missing, so "
                        "normalisation, finals and sensitivity reports for its studies need their runs")
    else:
        P.console.print(f"runs added: {summary.added}; already present: {summary.skipped}")
