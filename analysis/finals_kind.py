"""Which kind of final agents a report shows: a storage's tuned finals or its paper-row finals
(``sweeper final --hparams paper``, studies ``{task}/{method}@paper``: ``studies.paper_finals``).

The two kinds share methods and seeds, so one aggregate over both would count a method's agents
twice over two configurations. A report therefore shows one kind (``choose``): its final agents
are those of that kind (``only``), the other kind's are left out of every section, and the
report says which kind it shows and that the other one is there (``notes``).
"""

from __future__ import annotations

import pandas as pd

from analysis.frames import coerce_runs
from studies import paper_finals as PF

AUTO = "auto"
CHOICES: tuple[str, ...] = PF.SHOWN
"""``sweeper report --finals``: auto (the storage's tuned finals, or its paper-row finals where it
holds only those) | tuned | paper."""


def kinds(runs: pd.DataFrame | None) -> pd.Series:
    """The kind of finals of each row (``studies.paper_finals.kind_of`` of its study name; rows
    of other phases get a kind too, which nothing reads)."""
    df = coerce_runs(runs)
    return df["study_name"].map(PF.kind_of).astype(object)


def present(runs: pd.DataFrame | None) -> dict[str, pd.DataFrame]:
    """The final agents of each kind the storage holds: kind -> their rows (kinds without any left out)."""
    df = coerce_runs(runs)
    finals = df[df["phase"] == "final"]
    kind = kinds(finals)
    return {k: finals[kind == k] for k in PF.KINDS if (kind == k).any()}


def choose(runs: pd.DataFrame | None, wanted: str = AUTO) -> tuple[str, list[str]]:
    """The kind a report shows for ``wanted`` (``CHOICES``), and the notes that say what it
    leaves out. ValueError (one line, naming the allowed) for another ``wanted``."""
    if wanted not in CHOICES:
        raise ValueError(f"--finals {wanted!r} is not allowed; allowed: {' | '.join(CHOICES)}")
    have = present(runs)
    kind = wanted if wanted != AUTO else (PF.PAPER if list(have) == [PF.PAPER] else PF.TUNED)
    notes = []
    for other, rows in have.items():
        if other != kind:
            tasks = sorted(rows["task"].dropna().unique())
            notes.append(
                f"this storage also holds {PF.KIND_LABELS[other]} finals ({len(rows)} agents of "
                f"{', '.join(tasks)}); they are left out of this report, which never mixes the two kinds: "
                f"`sweeper report --finals {other}` shows them"
            )
    return kind, notes


def only(runs: pd.DataFrame | None, kind: str) -> pd.DataFrame:
    """``runs`` (coerced) less the final agents of the other kind: every phase 'final' row left is of ``kind``."""
    df = coerce_runs(runs)
    return df[(df["phase"] != "final") | (kinds(df) == kind)].reset_index(drop=True)


def describe(kind: str) -> str:
    """One sentence on the kind of finals shown, for the report."""
    if kind == PF.PAPER:
        return (
            "Final agents: paper-row finals (`sweeper final --hparams paper`, studies {task}/{method}@paper): "
            "each method at the paper's published base row plus its published optimum (studies/reference.py), "
            "not tuned in this storage."
        )
    return (
        "Final agents: tuned finals (studies {task}/{method}): each method's configuration chosen by this "
        "storage's own baseline study and grids."
    )
