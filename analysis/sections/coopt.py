"""The co-optimisation section, only with co-optimisation studies or their agents: per task the
best trial value so far of the baseline and each co-optimisation study, and the probability that
a co-optimised final agent beats one of the same method on the frozen base."""

from __future__ import annotations

from functools import partial

from analysis import coopt, plots, tables
from analysis.context import ReportContext
from analysis.names import method_label
from analysis.writer import Writer


def build(ctx: ReportContext, w: Writer) -> None:
    """Only where the storage has co-optimisation studies (``sweeper coopt``) or their agents."""
    rn, trials, reps, seed = ctx.normalised, ctx.trials, ctx.reps, ctx.seed
    tasks = coopt.coopt_tasks(trials, rn)
    if not tasks:
        return
    sec = w.section(
        "Co-optimisation",
        "Base and outer hyperparameters tuned together (`sweeper coopt METHOD`: "
        "one TPE study over the baseline's space and the method's grid axes as intervals, with the "
        "baseline's trials, seeds and sampler), against the paper's protocol (the outer method's grid "
        "on the base frozen from the baseline). Per task: the best trial value so far of the baseline "
        "study and of each co-optimisation study against completed trials, and the probability that a "
        "co-optimised final agent beats a final agent of the same method on the frozen base "
        f"(rliable's, over the final agents' normalised scores; 95% stratified-bootstrap CIs, {reps} "
        f"replications, seed {seed}).",
    )
    history = coopt.best_so_far(trials)
    if len(history):
        w.table(None, "coopt_history", history, "")
    for task in tasks:
        if not (history["task"] == task).any():
            w.missing.append(
                f"{task}: no completed co-optimisation trials, so no co-optimisation history"
            )
            continue
        counts = history[history["task"] == task].groupby("method").size()
        counted = ", ".join(f"{method_label(m)} {n}" for m, n in counts.items())
        w.figure(
            sec,
            f"coopt_history_{task}.png",
            f"{task}: best trial value so far (the mean return of a trial's "
            f"agents) against completed trials, the baseline study beside each co-optimisation study "
            f"({counted} completed trials); dots are the trials.",
            partial(
                plots.plot_coopt_history,
                history,
                task,
                f"{task}: baseline TPE and co-optimisation TPE, best value so far",
            ),
        )
    w.missing.extend(coopt.missing_finals(trials, rn))
    table, missing = coopt.improvement(rn, reps, seed)
    w.missing.extend(missing)
    if not len(table):
        return
    w.figure(
        sec,
        "coopt_improvement.png",
        "Probability that a co-optimised method's final agent beats a final agent "
        "of the same method on the frozen base (P(X > Y) + 0.5 P(X = Y) over the task's final agents), 95% "
        "CIs; above 0.5 the co-optimisation is better.",
        lambda p: plots.plot_coopt_improvement(
            table,
            "Co-optimised against frozen base: probability of improvement; dashed line: none (0.5)",
            p,
        ),
    )
    shown = table.assign(
        method=table["method"].map(method_label), against=table["against"].map(method_label)
    )
    w.table(
        sec,
        "coopt_improvement",
        table,
        "Per task and co-optimised method: P(co-optimised final agent > "
        "frozen-base final agent of the same method) with its 95% CI; seeds: final agents per method compared "
        "(both truncated to the fewer).",
        markdown=tables.markdown_table(shown, floatfmt="{:.3f}"),
        show=shown,
        title="Probability of improvement of the co-optimisation per task",
        unfolded=True,
    )
