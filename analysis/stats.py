"""rliable statistics on ``SuiteScores``: aggregates, probability of improvement, performance
profiles and sample-efficiency curves, each with 95% stratified-bootstrap confidence intervals.

Shapes follow rliable: a score matrix is (num_runs x num_tasks); a sample-efficiency array is
(num_runs x num_tasks x num_evals). The intervals are ``bootstrap.interval_estimate``'s, so every
statistic is written for a leading replication axis, (B x num_runs x num_tasks [x ...]) -> (B x
k), as rliable's ``metrics`` define it (the IQM as scipy's trim_mean, the probability of
improvement as one Mann-Whitney U statistic per task); the tests check them against rliable's.

Reproducibility: ``bootstrap.seeded`` seeds NumPy's global RNG (which rliable draws from) from
(seed, suite, method, purpose) and restores its state afterwards, so results depend neither on
which other suites or methods are present nor on anything run before.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from analysis.bootstrap import interval_estimate
from analysis.frames import coerce_runs
from analysis.names import BASELINE, OUTER_METHODS, ordered_methods, ordered_suites, suite_label
from analysis.scores import SuiteScores

METRIC_NAMES: tuple[str, ...] = ("median", "iqm", "mean", "optimality_gap")
POI = "probability_of_improvement"
ESTIMATE_COLUMNS: tuple[str, ...] = ("suite", "method", "metric", "point", "lower", "upper")
DEFAULT_TAUS = np.linspace(0.0, 1.0, 101)


def iqm_along(values: np.ndarray, axis: int) -> np.ndarray:
    """Interquartile mean along ``axis``: the mean of the sorted entries without the lowest and
    highest int(0.25 * n) of the n along it (scipy's trim_mean with proportiontocut 0.25);
    ``axis`` is removed from the shape."""
    ordered = np.sort(np.asarray(values, dtype=float), axis=axis)
    n = ordered.shape[axis]
    cut = int(0.25 * n)
    return np.take(ordered, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def iqm(scores: np.ndarray) -> float:
    """``metrics.aggregate_iqm``: the IQM over all runs and tasks of a (num_runs x num_tasks) matrix."""
    return float(iqm_along(np.asarray(scores, dtype=float).ravel(), axis=0))


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(B x nx x T), (B x ny x T) -> (B x 1): per task P(X > Y) + 0.5 P(X = Y) over all pairs of
    runs, averaged over tasks. That is the Mann-Whitney U statistic over nx * ny: the sum of the
    x runs' midranks among all nx + ny scores of the task, less nx (nx + 1) / 2 (one sort per
    replication and task, not nx * ny comparisons)."""
    b, nx, ny = x.shape[0], x.shape[1], y.shape[1]
    n = nx + ny
    both = (
        np.concatenate([x.reshape(b, nx, -1), y.reshape(b, ny, -1)], axis=1)
        .transpose(0, 2, 1)
        .copy()
    )
    order = np.argsort(both, axis=2)  # (B x T x n); the order within ties does not matter
    ordered = np.take_along_axis(both, order, axis=2)
    positions = np.arange(n)
    starts = np.ones(ordered.shape, dtype=bool)
    starts[..., 1:] = ordered[..., 1:] != ordered[..., :-1]
    first = np.maximum.accumulate(
        np.where(starts, positions, 0), axis=2
    )  # a tie group's first position
    ends = np.ones(ordered.shape, dtype=bool)
    ends[..., :-1] = starts[..., 1:]
    last = np.minimum.accumulate(np.where(ends, positions, n)[..., ::-1], axis=2)[..., ::-1]
    midranks = (first + last) / 2.0 + 1.0
    u = np.where(order < nx, midranks, 0.0).sum(axis=2) - nx * (nx + 1) / 2.0
    return (u / (nx * ny)).mean(axis=1, keepdims=True)


def _exceeding(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """(B x runs x tasks), ascending (m,) thresholds -> (B x m): the fraction of each replication's
    scores above each threshold. A score v exceeds the first searchsorted(taus, v) thresholds,
    so a histogram of that count per replication, summed from the top, gives every fraction at
    once (NaN exceeds none)."""
    flat = scores.reshape(scores.shape[0], -1)
    b, n, m = flat.shape[0], flat.shape[1], len(taus)
    above = np.where(
        np.isnan(flat), 0, np.searchsorted(taus, flat, side="left")
    )  # thresholds below v
    hist = np.bincount(
        (above + (m + 1) * np.arange(b)[:, None]).ravel(), minlength=b * (m + 1)
    ).reshape(b, m + 1)
    at_least = np.cumsum(hist[:, ::-1], axis=1)[
        :, ::-1
    ]  # [:, j]: scores exceeding at least j thresholds
    return at_least[:, 1:] / n


def improvement_probability(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """``metrics.probability_of_improvement`` of two (num_runs x num_tasks) matrices."""
    x, y = (np.asarray(s, dtype=float)[None] for s in (scores_x, scores_y))
    return float(_improvement(x, y)[0, 0])


def _all_aggregates(scores: np.ndarray) -> np.ndarray:
    """(B x num_runs x num_tasks) -> (B x 4): median and mean of the task means, IQM over all
    scores, optimality gap (gamma = 1), as rliable's ``metrics`` define them."""
    flat = scores.reshape(scores.shape[0], -1)
    task_means = scores.mean(axis=1)
    return np.stack(
        [
            np.median(task_means, axis=1),
            iqm_along(flat, axis=1),
            task_means.mean(axis=1),
            1.0 - np.minimum(flat, 1.0).mean(axis=1),
        ],
        axis=1,
    )


def aggregates(suites: Iterable[SuiteScores], reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Median, IQM, mean and optimality gap (gamma = 1) per suite and method.

    Returns DataFrame[suite, method, metric, point, lower, upper]; empty suites are skipped.
    """
    rows = []
    for ss in suites:
        if ss.empty:
            continue
        for method, scores in ss.scores.items():
            est = interval_estimate(
                scores, _all_aggregates, reps, seed, ss.suite, method, "aggregates"
            )
            for i, name in enumerate(METRIC_NAMES):
                rows.append((ss.suite, method, name, est.point[i], est.lower[i], est.upper[i]))
    return pd.DataFrame(rows, columns=list(ESTIMATE_COLUMNS))


def probability_of_improvement(
    suites: Iterable[SuiteScores],
    reps: int = 2000,
    seed: int = 0,
    baseline: str = BASELINE,
    methods: Iterable[str] = OUTER_METHODS,
) -> pd.DataFrame:
    """P(method > baseline) per suite and outer method, averaged over tasks (rliable's definition:
    P(X > Y) + 0.5 P(X = Y) per task, from the Mann-Whitney U statistic), with bootstrap CIs
    resampling each method's runs independently within tasks.

    Returns DataFrame[suite, method, metric, point, lower, upper] with metric
    'probability_of_improvement'; ``method`` is the outer method compared against ``baseline``.
    """
    methods = tuple(methods)
    rows = []
    for ss in suites:
        if ss.empty or baseline not in ss.scores:
            continue
        for method in methods:
            if method not in ss.scores:
                continue
            point, lower, upper = improvement_interval(
                ss.scores[method], ss.scores[baseline], reps, seed, ss.suite, method
            )
            rows.append((ss.suite, method, POI, point, lower, upper))
    return pd.DataFrame(rows, columns=list(ESTIMATE_COLUMNS))


def improvement_interval(
    scores_x: np.ndarray, scores_y: np.ndarray, reps: int, seed: int, *keys: str
) -> tuple[float, float, float]:
    """(point, lower, upper) of P(X > Y) for one pair of (num_runs x num_tasks) score matrices, as
    ``probability_of_improvement`` estimates it per suite; ``keys`` seed its bootstrap."""
    est = interval_estimate((scores_x, scores_y), _improvement, reps, seed, *keys, POI)
    return float(est.point[0]), float(est.lower[0]), float(est.upper[0])


def performance_profiles(
    suites: Iterable[SuiteScores], taus: np.ndarray = DEFAULT_TAUS, reps: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """Score distributions: the fraction of (run, task) scores above each threshold tau.

    Same as ``rly.create_performance_profile`` with ``use_score_distribution=True`` (which cannot
    be seeded, and evaluates thresholds one by one), computed for all taus in one vectorised call.
    Returns DataFrame[suite, method, tau, point, lower, upper].
    """
    taus = np.asarray(taus, dtype=float)
    order = np.argsort(taus, kind="stable")
    ascending = taus[order]

    def profile(
        scores: np.ndarray,
    ) -> np.ndarray:  # (B x runs x tasks) -> (B x taus), in the given order
        out = np.empty((scores.shape[0], len(taus)))
        out[:, order] = _exceeding(scores, ascending)
        return out

    frames = []
    for ss in suites:
        if ss.empty:
            continue
        for method, scores in ss.scores.items():
            est = interval_estimate(scores, profile, reps, seed, ss.suite, method, "profile")
            frames.append(
                pd.DataFrame(
                    {
                        "suite": ss.suite,
                        "method": method,
                        "tau": taus,
                        "point": est.point,
                        "lower": est.lower,
                        "upper": est.upper,
                    }
                )
            )
    if not frames:
        return pd.DataFrame(columns=["suite", "method", "tau", "point", "lower", "upper"])
    return pd.concat(frames, ignore_index=True)


def evaluation_arrays(
    ss: SuiteScores, normalised_evaluations: pd.DataFrame
) -> tuple[dict[str, np.ndarray], np.ndarray, list[str]]:
    """Per method a (num_runs x num_tasks x num_evals) array of normalised intermediate returns of
    the agents in ``ss``, the mean env step of each evaluation index, and notes.
    ``normalised_evaluations``: ``normalise.normalise_evaluations`` output (run_id, step, task,
    normalised).

    Common axis: the evaluation index 1..K. Tasks of a suite train with different batch sizes,
    so their evaluation steps differ slightly; the x value of index k is the mean step at that
    index over every agent of the suite. K is the smallest per-task number of evaluations (a note
    says so if tasks differ); an agent lacking an evaluation below K counts it as 0 (the task
    minimum, as a diverged agent).
    """
    notes: list[str] = []
    ev = normalised_evaluations
    all_ids = (
        np.concatenate([ids.ravel() for ids in ss.run_ids.values()]) if ss.run_ids else np.array([])
    )
    ev = ev[ev["run_id"].isin(list(all_ids))].sort_values(["run_id", "step"])
    if not len(ev):
        return {}, np.array([]), notes
    ev = ev.assign(index=ev.groupby("run_id").cumcount())
    per_run = ev.groupby("run_id")["index"].max() + 1
    task_of = ev.groupby("run_id")["task"].first()
    per_task = per_run.groupby(task_of).max()
    k = int(per_task.min())
    if per_task.max() != k:
        notes.append(
            f"tasks have {k} to {int(per_task.max())} intermediate evaluations; the curve "
            f"uses the first {k} of each"
        )
    ev = ev[ev["index"] < k]
    values = ev.pivot(index="run_id", columns="index", values="normalised")
    values = values.reindex(columns=range(k))
    steps = ev.groupby("index")["step"].mean().reindex(range(k)).to_numpy(dtype=float)
    arrays = {}
    lacking = 0
    for method, ids in ss.run_ids.items():
        flat = values.reindex(list(ids.ravel())).to_numpy(dtype=float)
        lacking += int(np.isnan(flat).sum())
        arrays[method] = np.nan_to_num(flat, nan=0.0).reshape(ids.shape + (k,))
    if lacking:
        notes.append(
            f"{lacking} intermediate evaluations of final agents are missing (or have no "
            "normalisation bounds) and count as 0"
        )
    return arrays, steps, notes


def sample_efficiency(
    suites: Iterable[SuiteScores],
    normalised_evaluations: pd.DataFrame,
    reps: int = 2000,
    seed: int = 0,
) -> tuple[pd.DataFrame, list[str]]:
    """IQM of the normalised intermediate evaluation return vs env step, per suite and method.

    The agents are those of the score matrices (same tasks, same truncation). Returns
    (DataFrame[suite, method, eval_index, step, point, lower, upper], notes).
    """
    frames, notes = [], []

    def iqm_per_eval(arr: np.ndarray) -> np.ndarray:  # (B x runs x tasks x K) -> (B x K)
        b, n_runs, n_tasks, k = arr.shape
        return iqm_along(arr.reshape(b, n_runs * n_tasks, k), axis=1)

    for ss in suites:
        if ss.empty:
            continue
        arrays, steps, suite_notes = evaluation_arrays(ss, normalised_evaluations)
        notes += [f"{suite_label(ss.suite)} sample efficiency: {n}" for n in suite_notes]
        for method, arr in arrays.items():
            est = interval_estimate(arr, iqm_per_eval, reps, seed, ss.suite, method, "efficiency")
            frames.append(
                pd.DataFrame(
                    {
                        "suite": ss.suite,
                        "method": method,
                        "eval_index": np.arange(1, len(steps) + 1),
                        "step": steps,
                        "point": est.point,
                        "lower": est.lower,
                        "upper": est.upper,
                    }
                )
            )
    columns = ["suite", "method", "eval_index", "step", "point", "lower", "upper"]
    if not frames:
        return pd.DataFrame(columns=columns), notes
    return pd.concat(frames, ignore_index=True), notes


TASK_FINALS_COLUMNS: tuple[str, ...] = (
    "suite",
    "task",
    "method",
    "agents",
    "unscored",
    "scale",
    "metric",
    "point",
    "lower",
    "upper",
)
TASK_METRICS: tuple[str, ...] = ("iqm", "mean")
SCALES: tuple[str, ...] = ("raw", "normalised")


def _iqm_and_mean(scores: np.ndarray) -> np.ndarray:
    """(B x num_agents x 1) -> (B x 2): IQM and mean of each replication's agents."""
    flat = scores.reshape(scores.shape[0], -1)
    return np.stack([iqm_along(flat, axis=1), flat.mean(axis=1)], axis=1)


def task_finals(
    normalised_runs: pd.DataFrame, bounds: pd.DataFrame, reps: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """Per task and method, the IQM and mean of its final agents' returns, with 95% stratified-
    bootstrap CIs (rliable's, one (num_agents x 1) score matrix each), raw and normalised.

    Every task with final agents is covered, the sanity suite's included, and every final agent
    of a task and method that did not fail (no truncation to a common number of seeds: each
    estimate stands alone). An unscored final agent (no finite evaluation ever) counts as the
    task's minimum (``bounds``' min; normalised 0), as in the aggregates. The normalised rows are
    the raw ones mapped through the task's bounds, ``(x - min) / (max - min)`` (IQM, mean and
    bootstrap percentiles all commute with that map; degenerate bounds give 0, unknown ones NaN).

    Args:
        normalised_runs: ``normalise.normalise`` output (any phases; only 'final' rows are used).
        bounds: ``normalise.bounds_table`` (or ``finals_bounds_table``) output.

    Returns:
        DataFrame[suite, task, method, agents, unscored, scale ('raw' | 'normalised'), metric
        ('iqm' | 'mean'), point, lower, upper], ordered by suite, task, method, scale, metric.
    """
    df = coerce_runs(normalised_runs)
    finals = df[
        (df["phase"] == "final") & ~df["failed"] & df["task"].notna() & df["method"].notna()
    ]
    by_task = bounds.set_index("task") if len(bounds) else pd.DataFrame(columns=["min", "max"])
    rows = []
    suites = finals["suite"].where(finals["suite"].notna(), "unknown")
    for suite in ordered_suites(suites):
        of_suite = finals[suites == suite]
        for task in sorted(of_suite["task"].unique()):
            of_task = of_suite[of_suite["task"] == task]
            lo = float(by_task.at[task, "min"]) if task in by_task.index else np.nan
            hi = float(by_task.at[task, "max"]) if task in by_task.index else np.nan
            for method in ordered_methods(of_task["method"]):
                group = of_task[of_task["method"] == method]
                raw = group["final_return"].to_numpy(dtype=float)
                unscored = int(np.isnan(raw).sum())
                raw = np.where(np.isnan(raw), lo, raw)
                if np.isfinite(raw).all():
                    est = interval_estimate(
                        raw.reshape(-1, 1),
                        _iqm_and_mean,
                        reps,
                        seed,
                        str(suite),
                        str(task),
                        method,
                        "task-finals",
                    )
                    point, lower, upper = est.point, est.lower, est.upper
                else:  # no bounds to count an unscored agent by: nothing to estimate
                    point = lower = upper = np.full(len(TASK_METRICS), np.nan)
                span = hi - lo
                for scale in SCALES:
                    for i, metric in enumerate(TASK_METRICS):
                        values = np.array([point[i], lower[i], upper[i]])
                        if scale == "normalised":
                            values = (
                                (values - lo) / span
                                if span > 0
                                else (
                                    np.zeros(3)
                                    if span == 0 and np.isfinite(values).all()
                                    else np.full(3, np.nan)
                                )
                            )
                        rows.append(
                            (
                                suite,
                                task,
                                method,
                                len(group),
                                unscored,
                                scale,
                                metric,
                                *map(float, values),
                            )
                        )
    return pd.DataFrame(rows, columns=list(TASK_FINALS_COLUMNS))
