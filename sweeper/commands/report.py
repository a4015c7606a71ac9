"""``sweeper report``: the paper's analysis of a storage (``sweeper.stages.reporting`` writes
it), and a summary of what was written."""

from __future__ import annotations

import os

from sweeper.show import console
from sweeper.stages.reporting import BOUNDS as BOUNDS
from sweeper.stages.reporting import FINALS as FINALS
from sweeper.stages.reporting import TRIAL_COLUMNS as TRIAL_COLUMNS
from sweeper.stages.reporting import load_studies as load_studies
from sweeper.stages.reporting import make_report
from sweeper.stages.reporting import trials_frame as trials_frame


def summary_document(summary, label: str) -> dict:
    """``report --json``: ``storage`` (its label), ``out_dir``, ``index`` (the HTML page),
    ``figures`` and ``tables`` (paths), ``missing`` (what could not be computed, and why) and
    ``notes`` (what the reader should know)."""
    return {
        "storage": label,
        "finals": summary.finals,
        "out_dir": str(summary.out_dir),
        "index": str(summary.index),
        "figures": [str(p) for p in summary.figures],
        "tables": [str(p) for p in summary.tables],
        "missing": list(summary.missing),
        "notes": list(summary.notes),
    }


def run_report(
    storage: str | None,
    out: str,
    bounds: str,
    reps: int,
    seed: int,
    as_json: bool = False,
    finals: str = "auto",
) -> None:
    """The command: a spinner on stderr, the summary of what was written on stdout (with
    ``as_json`` instead ``summary_document`` as one JSON document)."""
    with (
        console.data_to_stderr(as_json),
        console.console.status(f"computing the report ({reps} bootstrap repetitions)"),
    ):
        summary, label = make_report(storage, out, bounds, reps, seed, finals)
    if as_json:
        console.document(summary_document(summary, label))
        return
    out = os.path.abspath(out)
    kind = "paper-row" if summary.finals == "paper" else "tuned"
    console.data(
        f"report of {console.shown(label)}: {len(summary.figures)} figures, {len(summary.tables)} tables in "
        f"{console.shown(out)} ({kind} finals)"
    )
    for line in summary.missing:
        console.data(f"  missing: {console.shown(line, limit=400)}")
    console.data(f"open {console.shown(os.path.join(out, 'index.html'))}")
