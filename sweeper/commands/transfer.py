"""``sweeper export`` / ``sweeper import``: one SQLite file with the Optuna studies and results.

``sweeper export --format marl-eval out.json`` writes the final agents instead, as the JSON that
marl-eval (and Stoix) reads for rliable (``analysis.marl_eval``); it is not importable. Either
format is written to a temporary file and moved into place.

A shared file is untrusted input, and an import is all-or-nothing: the file is copied and read from
the copy (every run checked as a ``RunRecord``); its studies are locked in the destination from the
plan to the commit; each study is matched with the destination's by identity
(``sweeper.state.merge``); runs and trials must vouch for each other; only then is anything
written, in one transaction. Bad files exit with code 2 and a one-line message; the destination is
left as it was. The steps in full: docs/decisions/sweeper.md and docs/guide/import-checks.md.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from pathlib import Path

import optuna

import db
from studies.paper_finals import SHOWN
from studies.tasks import TASKS
from sweeper.errors import UsageError
from sweeper.show import console
from sweeper.state import merge as study_merge
from sweeper.state.leases import process_alive, sqlite_file_lock
from sweeper.state.storage import open_storage, study_names

OPTUNA_TABLES = {"studies", "trials", "version_info"}
TASK_SUITES = {name: t.suite for name, t in TASKS.items()}


def _one_line(e: BaseException, limit: int = 240) -> str:
    return db.storage.one_line(f"{type(e).__name__}: {e}", limit)


def _load_studies(url: str) -> list[optuna.Study]:
    """Every study of the SQLite storage ``url`` (a snapshot), or UsageError if Optuna cannot read it."""
    try:
        storage = optuna.storages.RDBStorage(url)
        studies = [
            optuna.load_study(study_name=name, storage=storage)
            for name in optuna.get_all_study_names(storage)
        ]
        for (
            study
        ) in studies:  # read every trial now, before the storage is opened (the study keeps them)
            study.get_trials(deepcopy=False)
        return studies
    except Exception as e:
        raise UsageError(f"its Optuna studies cannot be read ({_one_line(e)})") from None


def run_import(path: str, storage: str | None, as_json: bool = False) -> dict:
    """Merge the file ``path`` into ``storage``; the summary on stdout (``as_json``: one JSON
    document), and returned as a dict."""
    source = Path(path).absolute()
    if not source.is_file():
        raise UsageError(
            f"import file {console.shown(source)!r} does not exist; allowed: an SQLite file made by "
            "`sweeper export` or an Optuna SQLite storage"
        )
    with tempfile.TemporaryDirectory(prefix="sweeper-import-") as tmp:
        snap = Path(tmp) / "snapshot.db"
        try:
            db.transfer.copy_untouched(source, snap)
            tables = db.transfer.tables_of(snap)
            has_optuna, has_runs = OPTUNA_TABLES <= tables, "runs" in tables
            if not (has_optuna or has_runs):
                raise UsageError(
                    f"import {source.name}: it has neither Optuna's tables nor the results tables; "
                    "allowed: a file made by `sweeper export` or an Optuna SQLite storage"
                )
            runs = db.transfer.validate_source(snap, TASK_SUITES) if has_runs else []
        except db.StorageError as e:
            raise UsageError(f"import: {e}") from None
        except UsageError as e:
            raise UsageError(
                str(e) if str(e).startswith("import") else f"import {source.name}: {e}"
            ) from None
        src_url = f"sqlite:///{snap}"
        studies = _load_studies(src_url) if has_optuna else []
        with (
            open_storage(storage) as st,
            sqlite_file_lock(st.url, st.inode),
            contextlib.ExitStack() as locked,
        ):
            try:  # from the plan to the commit: no sweep numbers a trial of these studies meanwhile
                locked.enter_context(st.leases.study_locks(s.study_name for s in studies))
            except db.StorageError as e:
                raise UsageError(f"import: {e}") from None
            plans = []
            for study in studies:
                try:
                    plans.append(study_merge.plan(study, st.optuna))
                except ValueError as e:
                    raise UsageError(
                        f"import {source.name}: study {console.shown(study.study_name)}: {console.shown(e, 300)}; "
                        "nothing was imported"
                    ) from None
                except Exception as e:
                    raise UsageError(
                        f"import {source.name}: study {console.shown(study.study_name)} cannot be read "
                        f"({_one_line(e)})"
                    ) from None
            conflicts = [p for p in plans if p.action == "conflict"]
            if conflicts:
                raise UsageError(
                    f"import {source.name}: "
                    + "; ".join(
                        f"study {console.shown(p.name)} in the file is not yours: {p.reason}"
                        for p in conflicts[:3]
                    )
                    + "; nothing was imported (import it into another --storage)"
                )
            try:
                study_merge.check_runs(studies, plans, runs, has_optuna)
                study_merge.check_space(plans)
            except ValueError as e:
                raise UsageError(
                    f"import {source.name}: {console.shown(e, 400)}; nothing was imported"
                ) from None
            copies = study_merge.copies(plans)
            try:
                summary = db.import_results(
                    str(snap), st.results, copies, study_merge.left_out(plans)
                )
            except db.StorageError as e:
                raise UsageError(f"import: {e}") from None
    created = sum(p.action == "create" for p in plans)
    merged = sum(p.action == "merge" for p in plans)
    same = sum(p.action == "same" for p in plans)
    added_trials = sum(len(c.trial_numbers or ()) for c in copies)
    unfinished = sum(len(c.as_failed) for c in copies)
    doc = {
        "file": str(source),
        "studies": {"new": created, "completed": merged, "present": same},
        "trials_added": added_trials,
        "trials_unfinished": unfinished,
        "results_tables": not summary.missing_results_tables,
        "runs": {
            "added": summary.added,
            "present": summary.skipped,
            "checked": len(runs),
            "left_out": summary.left_out,
        },
    }
    if as_json:
        console.document(doc)
        return doc
    console.data(
        f"studies: {created} new, {merged} completed ({added_trials} trials added in all), {same} already present"
    )
    if unfinished:
        console.line(
            f"{unfinished} of the trials added were unfinished in the file (RUNNING or WAITING): imported as FAIL, "
            f"without their {summary.left_out} runs; they are not work to do here"
        )
    if summary.missing_results_tables:
        console.line(
            "this file has no results tables (a plain Optuna storage): per-agent rows are missing, so "
            "normalisation, finals and sensitivity reports for its studies need their runs"
        )
    else:
        console.data(
            f"runs added: {summary.added}; already present: {summary.skipped} (of {len(runs)} checked)"
        )
    return doc


_PARTIAL = re.compile(r"\.partial-(\d+)$")


def _clean_partials(out: Path) -> None:
    """Remove what exports killed before they finished left next to ``out``."""
    for stale in out.parent.glob(f".{out.name}.partial-*"):
        m = _PARTIAL.search(stale.name)
        if m and not process_alive(int(m.group(1)), None):
            stale.unlink(missing_ok=True)


EXPORT_FORMATS: tuple[str, ...] = ("sqlite", "marl-eval")
"""``sweeper export --format``: sqlite (Optuna studies + results tables, to import elsewhere) or
marl-eval (the final agents as marl-eval's JSON, ``analysis.marl_eval``)."""


def _write_marl_eval(
    st, tasks: list[str], partial: Path, target: Path, finals: str = "auto"
) -> tuple[int, list[str]]:
    """Write the final agents of ``tasks`` (all when empty) of one kind (``finals``: auto, tuned or
    paper, as ``report --finals``: ``analysis.finals_kind``; the two kinds share seeds, which
    marl-eval names agents by) as marl-eval JSON to ``target``, through ``partial`` and
    ``os.replace``; returns (agents written, notes). UsageError when there are none."""
    from analysis import finals_kind, marl_eval

    runs = st.results.runs_frame(phase="final")
    if tasks:
        runs = runs[runs["task"].isin(tasks)]
    kind, kind_notes = finals_kind.choose(runs, finals)
    runs = marl_eval.final_runs(finals_kind.only(runs, kind))
    if runs.empty:
        where = f" of --task {', '.join(map(console.shown, tasks))}" if tasks else ""
        what = "paper-row final runs" if kind == "paper" else "final runs"
        raise UsageError(
            f"no {what}{where} to export; allowed: a storage with final agents "
            "(`sweeper final --task TASK`, or with --hparams paper) (nothing was written)"
        )
    evaluations = st.results.evaluations_frame(runs["id"].tolist())
    try:
        data = marl_eval.marl_eval_data(runs, evaluations)
    except ValueError as e:
        raise UsageError(
            f"export --format marl-eval: {console.shown(e, 300)} (nothing was written)"
        ) from None
    with partial.open("w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(partial, target)
    return marl_eval.count_agents(data), [*kind_notes, *marl_eval.notes(data)]


def run_export(
    out: str,
    tasks: list[str],
    storage: str | None,
    while_running: bool = False,
    fmt: str = "sqlite",
    as_json: bool = False,
    finals: str = "auto",
) -> dict:
    """Write the new file ``out``; the summary on stdout (``as_json``: one JSON document), and
    returned as a dict. ``finals``: the kind of final agents of a marl-eval export."""
    if fmt not in EXPORT_FORMATS:
        raise UsageError(
            f"--format {console.shown(fmt)!r} is not allowed; allowed: {', '.join(EXPORT_FORMATS)}"
        )
    if finals not in SHOWN:
        raise UsageError(
            f"--finals {console.shown(finals)!r} is not allowed; allowed: {' | '.join(SHOWN)}"
        )
    if finals != "auto" and fmt != "marl-eval":
        raise UsageError(
            f"--finals {finals} is not allowed with --format {fmt}, which exports every study and run; "
            "allowed: --finals with --format marl-eval"
        )
    target = Path(out).absolute()
    if target.exists():
        raise UsageError(
            f"export file {console.shown(target)!r} already exists; allowed: a new file path (nothing was written)"
        )
    if not target.parent.is_dir() or not os.access(target.parent, os.W_OK):
        raise UsageError(
            f"export file {console.shown(target)!r}: directory {console.shown(target.parent)!r} does not exist or is not writable"
        )
    _clean_partials(target)
    partial = target.parent / f".{target.name}.partial-{os.getpid()}"
    with (
        open_storage(storage, create=False) as live,
        tempfile.TemporaryDirectory(prefix="sweeper-export-") as tmp,
    ):
        if live.is_sqlite:  # a consistent copy, however many workers are writing
            live_path = db.storage.sqlite_path(db.storage.parse_url(live.url))
            assert live_path is not None, "open_storage(create=False) refuses in-memory SQLite"
            snap = db.transfer.snapshot(live_path, Path(tmp) / "snap.db")
            source = open_storage(f"sqlite:///{snap}", create=False)
        else:
            busy = sum(
                lease.state == "running"
                for name in study_names(live)
                for kind in ("trial", "grid", "final")
                for lease in live.leases.leases(name, kind)
            )
            if busy and not while_running:
                raise UsageError(
                    f"{busy} trials, grid points or final seeds are being trained now, and an export of a "
                    "PostgreSQL storage is not a snapshot: stop the workers first, or pass --while-running "
                    "to export what is finished (nothing was written)"
                )
            source = live
        with source as st:
            known = {n.split("/")[0] for n in study_names(st)} | set(
                st.results.runs_frame()["task"].unique()
            )
            unknown = [t for t in tasks if t not in known]
            if unknown:
                raise UsageError(
                    f"--task {', '.join(map(console.shown, unknown))}: not in this storage; allowed: "
                    f"{', '.join(sorted(map(console.shown, known))) or 'none'}"
                )
            if fmt == "marl-eval":
                try:
                    n_agents, notes = _write_marl_eval(st, tasks, partial, target, finals)
                finally:
                    partial.unlink(missing_ok=True)
                doc = {
                    "file": str(target),
                    "format": fmt,
                    "final_agents": n_agents,
                    "notes": list(notes),
                }
                lines = [
                    f"exported {n_agents} final agents to {console.shown(target)} (marl-eval JSON, metric "
                    "episode_return: one mean per evaluation; marl-eval normalises each task over this file, "
                    "as `sweeper report --bounds finals` does)",
                    *(f"  note: {console.shown(n, 400)}" for n in notes),
                ]
            else:
                names = [n for n in study_names(st) if not tasks or n.split("/")[0] in tasks]
                try:
                    optuna.storages.RDBStorage(
                        f"sqlite:///{partial}"
                    ).engine.dispose()  # Optuna's tables, empty
                    n_runs = db.export_results(
                        st.results, str(partial), tasks or None, studies=names
                    )
                    os.replace(partial, target)
                finally:
                    partial.unlink(missing_ok=True)
                doc = {"file": str(target), "format": fmt, "studies": names, "runs": n_runs}
                lines = [
                    f"exported {len(names)} studies and {n_runs} runs to {console.shown(target)}"
                ]
    if as_json:
        console.document(doc)
        return doc
    for line in lines:
        console.data(line)
    return doc
