"""Analysis of sweep results: the paper's section 5 (aggregates, probability of improvement,
performance profiles, sample efficiency, sensitivity) and its appendix tables and figures.

Pure pandas / numpy / rliable / matplotlib: no JAX, no SQL. Optuna is used only in memory: the
baseline studies are rebuilt from the ``trials`` frame for its importances (fANOVA) and its plots
(``analysis.importance``). The tables come in as DataFrames (the CLI loads them from the results
database); ``write_report`` turns them into figures, CSV / markdown tables and an offline
``index.html``.

Inputs
------
``runs``: one row per trained agent (the results schema of docs/DESIGN.md), columns
    ``id, study_name, trial_number, task, suite, method, phase, seed, hyperparameters (dict or
    JSON string), total_timesteps, final_return (float; NaN/None if diverged), status ('ok' |
    'diverged' | 'failed'), wall_seconds, created_at``.
    method: a method of the registry (``studies.methods.METHODS``); phase: 'sweep' | 'final' |
    'adhoc'; suite: a suite of ``studies.tasks.SUITE_REGISTRY``. Grid runs of an outer method have
    phase 'sweep', method = that method and hyperparameters holding outer_lr, outer_momentum,
    bias_lr, bias_momentum. Baseline sweep runs have method 'baseline', phase 'sweep',
    study_name '{task}/baseline' and their trial_number.
``evaluations``: the intermediate evaluations, columns ``run_id, step, mean_return``.
``trials``: Optuna trials, columns ``study_name, task, method, number, value, state, params,
    freeze_at`` (state 'COMPLETE' | 'FAIL' | 'RUNNING' | 'PRUNED'; params: the trial's Optuna
    parameters, a dict or JSON string, e.g. ``{"log2_num_envs": 6, "actor_lr": 3e-4}``;
    freeze_at: on baseline trials, the ``--freeze-at`` its task's grids were based at, else
    empty); may be empty.
``reference_bounds``: optional dict task -> (min, max), the paper's published normalisation bounds
    (``studies.reference.NORMALISATION_BOUNDS``); without it, bounds are observed, or with
    ``fallback_bounds`` published for the tasks without sweep agents.

Missing columns are added empty; empty tables are fine everywhere (``analysis.frames``).

Modules (statistics separate from plotting)
-------------------------------------------
finals_kind  which kind of final agents a report shows: tuned or paper-row (never both)
normalise    per-task min/max bounds and normalised scores; diverged final agents count as 0
scores       rliable score matrices (num_runs x num_tasks) per suite and method
stats        aggregates, probability of improvement, profiles, sample efficiency (95% CIs)
sensitivity  grid-point means for the sensitivity plots; baseline sweep; per-task final curves
importance   baseline studies rebuilt in memory, fANOVA importances, the freeze point
tables       base and optimal outer hyperparameters, metrics table, markdown
card         the reproducibility card (Eimer et al. 2023's checklist) from the tables and the studies' records
plots        one function per figure
report       ``write_report``: everything above into a directory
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
