"""``sweeper status``: per task and study, trials against the target, best value, ETA
(``sweeper.stages.status`` reads them)."""

from __future__ import annotations

from collections.abc import Sequence

from rich import box
from rich.table import Table

from studies.formatting import duration
from sweeper.show import console
from sweeper.stages.status import MAX_ETA_SECONDS, study_rows


def run_status(storage: str | None, tasks: Sequence[str] = (), as_json: bool = False) -> list[dict]:
    """Per study of the storage (of ``tasks`` only, if given): counts, best value, finals, ETA
    (``study_rows``). Printed as a table on stdout (80 columns hold every study name whole), or with
    ``as_json`` as one JSON list on stdout; nothing else goes to stdout."""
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
    return rows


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
