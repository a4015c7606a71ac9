"""``sweeper status``: per task and study, trials against the target, best value, ETA, and the
``--config`` study files the studies were started with (``sweeper.stages.status`` reads them)."""

from __future__ import annotations

from collections.abc import Sequence

from rich import box
from rich.table import Table

from studies.formatting import duration
from sweeper.show import console
from sweeper.stages.status import MAX_ETA_SECONDS, study_rows


def run_status(storage: str | None, tasks: Sequence[str] = (), as_json: bool = False) -> list[dict]:
    """Per study of the storage (of ``tasks`` only, if given): counts, best value, finals, ETA
    (``study_rows``). Printed as a table on stdout (80 columns hold every study name whole), then
    the study files (``file_lines``), or with ``as_json`` as one JSON list on stdout (each study's
    ``study_files`` whole, their text too); nothing else goes to stdout."""
    rows, label = study_rows(storage, tasks)
    if as_json:
        console.document(rows)
        return rows
    if not rows:
        console.console.print(
            f"no studies{' of ' + ', '.join(tasks) if tasks else ''} in {console.shown(label)}; start one with `sweeper baseline --task TASK` "
            "or `sweeper pipeline --task TASK`"
        )
    else:
        console.data(f"studies in {console.shown(label)}")
        console.table(_table(rows))
        console.data(LEGEND)
        for line in file_lines(rows):
            console.data(line)
    return rows


def file_lines(rows: list[dict]) -> list[str]:
    """The study files of ``rows``: per file (the latest each study recorded), its path, digest and
    keys, then the studies started or last resumed with it; a study that recorded several says how
    many (``--json`` holds every file's text). None where no study was started with ``--config``."""
    by_file: dict[tuple[str, str], list[str]] = {}
    earlier: dict[str, int] = {}
    for r in rows:
        files = r.get("study_files") or []
        if not files:
            continue
        f = files[-1]
        keys = ", ".join(f["keys"]) or "none"
        by_file.setdefault((f["path"], f"sha256 {f['sha256'][:12]}; keys: {keys}"), []).append(
            r["study"]
        )
        if len(files) > 1:
            earlier[r["study"]] = len(files) - 1
    if not by_file:
        return []
    lines = ["study files (--config; `sweeper status --json` has their text):"]
    for (path, about), names in by_file.items():
        lines.append(f"  {console.shown(path, 200)} ({console.shown(about, 400)})")
        lines.append(
            "    "
            + ", ".join(
                console.shown(n)
                + (
                    f" ({earlier[n]} earlier file{'s' if earlier[n] > 1 else ''})"
                    if n in earlier
                    else ""
                )
                for n in names
            )
        )
    return lines


COLUMNS = ("study", "preset", "trials", "run", "fail", "best", "finals", "ETA")
"""``status``'s columns: study ({task}/{method}), budget preset, COMPLETE / target trials, RUNNING,
FAILed (skipped), best value, final agents stored, ETA of the target. At most 76 characters with
the registry's longest study name (``humanoidstandup/outer-nesterov``, 30): the key is never cut
(a paper-row finals study, ``humanoidstandup/outer-nesterov@paper``, 36, makes the table wider)."""
LEGEND = "trials: complete/target, run: running, fail: failed, finals: final agents stored"


def _best(value: float | None) -> str:
    """At most 8 characters below a million: ``-12.345``, ``1,234``, ``123,457``."""
    if value is None:
        return "-"
    return f"{value:.3f}" if abs(value) < 1000 else f"{value:,.0f}"


def _short_eta(row: dict) -> str:
    seconds = row.get("eta_s")
    if row["eta"] in ("done", "?") or seconds is None:
        return row["eta"]
    return duration(seconds, short=True) if seconds < MAX_ETA_SECONDS else ">100y"


def _table(rows: list[dict]) -> Table:
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 1, 0, 0))
    for col in COLUMNS:
        table.add_column(
            col, no_wrap=True, justify="left" if col in ("study", "preset") else "right"
        )
    for r in rows:
        table.add_row(
            console.shown(r["study"]),
            console.shown(r["preset"]),
            f"{r['complete']}/{r['target']}",
            str(r["running"]),
            str(r["failed"]),
            _best(r["best"]),
            str(r["finals"]),
            _short_eta(r),
        )
    return table
