"""The baseline sweep's section: per suite the trial values, per task Optuna's optimisation
history with the freeze marked and the fANOVA importances (``ctx.importances``)."""

from __future__ import annotations

from functools import partial

import pandas as pd

from analysis import importance, plots, sensitivity, tables
from analysis.context import ReportContext
from analysis.frames import coerce_trials
from analysis.names import ordered_suites, suite_label
from analysis.writer import Section, Writer


def failed_trial_notes(trials: pd.DataFrame) -> list[str]:
    """Per study: how many FAILed trials the targets skipped (``--trials`` counts COMPLETE ones)."""
    tr = coerce_trials(trials)
    failed = tr[tr["state"] == "FAIL"].groupby("study_name").size()
    return [
        f"{name}: {n} failed trial{'s' if n > 1 else ''} skipped (targets count completed trials)"
        for name, n in failed.items()
    ]


def build(ctx: ReportContext, w: Writer) -> None:
    rn, trials, seed = ctx.normalised, ctx.trials, ctx.seed
    w.notes.extend(failed_trial_notes(trials))
    sweep = sensitivity.baseline_sweep(trials, rn)
    if not len(sweep):
        w.missing.append("no completed baseline trials: no baseline sweep plots")
        return
    sec = w.section(
        "Baseline sweep",
        "Per task, the baseline TPE trials: Optuna's optimisation history with the "
        "freeze marked (the grids' base is the best of the first --freeze-at completed trials), and "
        f"fANOVA hyperparameter importances (Optuna's FanovaImportanceEvaluator, seed {seed}, on the "
        "completed trials; they sum to 1 per task), from the studies rebuilt in memory from the trials.",
    )
    w.table(None, "baseline_sweep", sweep, "")
    if ctx.importances is not None:
        studies, pending = ctx.importances.studies, ctx.importances.pending
    else:  # their start failed: rebuilt and computed here
        studies = importance.rebuild_baseline_studies(trials)
        pending = importance.PendingImportances(studies, seed, workers=1)
    table, skipped = pending.result()
    freezes = importance.freeze_points(trials)
    suite_of = dict(zip(sweep["task"], sweep["suite"].fillna("unknown")))
    for task in sorted(set(suite_of) - set(studies)):
        w.missing.append(
            f"{task}: no Optuna baseline trials to rebuild its study from (only sweep runs), so no "
            "optimisation history and no hyperparameter importances"
        )
    for task, reason in skipped.items():
        w.missing.append(f"{task}: {reason}, so no hyperparameter importances")
        w.text(sec, f"{task}: no hyperparameter importance chart: {reason}.")
    for task, rebuilt in studies.items():
        if rebuilt.dropped and rebuilt.complete:  # none kept: the importances' missing line says so
            w.notes.append(
                f"{task}/baseline: {rebuilt.dropped} completed trials without parameters of the search "
                "space are left out of the optimisation history and the importances"
            )
    for suite in ordered_suites(sweep["suite"].fillna("unknown")):
        tasks = sorted(t for t, s in suite_of.items() if s == suite)
        w.figure(
            sec,
            f"baseline_sweep_{suite}.png",
            f"Baseline sweep of {suite_label(suite)}: each point is one "
            "trial's value (the mean return of its agents), the line the best so far.",
            partial(
                plots.plot_baseline_sweep,
                sweep,
                tasks,
                f"Baseline PPO sweep performance, {suite_label(suite)}",
            ),
        )
        for task in tasks:
            if task in studies and studies[task].complete:
                _history_figure(w, sec, task, studies[task], freezes.get(task))
            values = table[table["task"] == task]
            if len(values):
                w.figure(
                    sec,
                    f"baseline_importance_{task}.png",
                    f"{task}: fANOVA importance of each searched "
                    f"hyperparameter for the baseline trial value ({int(values['n_trials'].iloc[0])} completed "
                    "trials; powers of two are searched as their exponents, log2_*).",
                    partial(
                        plots.plot_param_importances,
                        studies[task].study,
                        dict(zip(values["param"], values["importance"])),
                        f"Hyperparameter importances (fANOVA), {task}/baseline",
                    ),
                )
    if len(table):
        table = table.assign(suite=table["task"].map(suite_of))[
            ["task", "suite", *importance.IMPORTANCE_COLUMNS[1:]]
        ]
        wide = table.pivot_table(
            index="task", columns="param", values="importance", aggfunc="first"
        )
        wide = wide.reindex(
            columns=[p for p in importance.DISTRIBUTIONS if p in wide.columns]
        ).reset_index()
        wide.columns.name = None
        w.table(
            sec,
            "baseline_importances",
            table,
            "fANOVA importance of each searched hyperparameter per task "
            f"(Optuna's FanovaImportanceEvaluator, seed {seed}; each row of the shown table sums to 1). The CSV "
            "is long: task, param (Optuna's name), hyperparameter, scale, importance, rank, n_trials.",
            markdown=tables.markdown_table(wide, floatfmt="{:.3f}"),
            show=wide,
            title="fANOVA hyperparameter importances per task",
        )


def _history_figure(
    w: Writer, sec: Section, task: str, rebuilt: importance.Rebuilt, recorded: int | None
) -> None:
    """Optuna's optimisation history of one task's baseline study, the freeze and its base marked."""
    freeze = importance.freeze_of(rebuilt.study, recorded)
    source = "recorded by its grids" if freeze.recorded else "the default: no grid recorded one"
    base = freeze.base
    if freeze.cutoff is None or base is None:
        title = (
            f"Optimisation history, {task}/baseline ({rebuilt.complete} completed trials; freeze at "
            f"{freeze.freeze_at} not reached)"
        )
        where = f"the freeze at {freeze.freeze_at} completed trials ({source}) is not reached yet"
    else:
        title = (
            f"Optimisation history, {task}/baseline ({rebuilt.complete} completed trials)\nfrozen base: "
            f"#{base.number}, best of the first {freeze.freeze_at} (up to #{freeze.cutoff})"
        )
        where = (
            f"the dashed line is the freeze after the first {freeze.freeze_at} completed trials (up to "
            f"#{freeze.cutoff}; --freeze-at {freeze.freeze_at}, {source}), the star the frozen base (trial "
            f"#{base.number})"
        )
    w.figure(
        sec,
        f"baseline_history_{task}.png",
        f"{task}: Optuna's optimisation history of the baseline trials "
        f"(objective value and best value so far by trial number); {where}.",
        lambda p: plots.plot_optimization_history(
            rebuilt.study,
            title,
            p,
            freeze.freeze_at,
            freeze.cutoff,
            base.number if base is not None else None,
            base.value if base is not None else None,
            f"freeze (--freeze-at {freeze.freeze_at})",
        ),
    )
