"""Analysis of sweep results: the paper's section 5 (aggregates, probability of improvement,
performance profiles, sample efficiency, sensitivity) and its appendix tables and figures.

Pure pandas / numpy / rliable / matplotlib: no JAX, no SQL; Optuna only in memory (the baseline
studies rebuilt from the ``trials`` frame, ``analysis.importance``). The tables come in as
DataFrames (``runs``, ``evaluations``, ``trials``: the results schema of docs/DESIGN.md, coerced
by ``analysis.frames``; missing columns are added empty and empty tables are fine everywhere);
``write_report`` turns them into figures, CSV / markdown tables and an offline ``index.html``.

Statistics stay apart from plotting: ``normalise``, ``scores``, ``stats``, ``sensitivity``,
``importance``, ``tables`` and ``card`` compute; ``plots`` draws one figure per function;
``report`` runs the ``sections`` (one module each) on a ``context.ReportContext`` through a
``writer.Writer`` and ``page`` writes the HTML. The inputs' columns and each module's role are
described in docs/decisions/analysis.md.
"""

# (the function ``normalise.normalise`` is not re-exported: it would shadow its module)
from analysis.normalise import bounds_table
from analysis.report import ReportSummary, write_report
from analysis.scores import SuiteScores, all_suite_scores, suite_scores
from analysis.stats import (
    aggregates,
    performance_profiles,
    probability_of_improvement,
    sample_efficiency,
)

__all__ = [
    "ReportSummary",
    "SuiteScores",
    "aggregates",
    "all_suite_scores",
    "bounds_table",
    "performance_profiles",
    "probability_of_improvement",
    "sample_efficiency",
    "suite_scores",
    "write_report",
]
