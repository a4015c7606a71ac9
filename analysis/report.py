"""``write_report``: every table and figure of the paper's section 5 and appendices, plus an
offline ``index.html`` that shows them all.

Partial data (no grids yet, a suite with one task, a method without finals, an empty database)
yields what can be computed and a list of what is missing (of a suite only if the storage has
runs of it: a cartpole-only storage lacks nothing of Brax); ``write_report`` never raises. Each
section runs on its own: should one fail unexpectedly, its error is listed in ``missing`` and the
other sections are still written.
"""

from __future__ import annotations

import contextlib
import html
import logging
import os
import re
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from analysis import (
    card,
    coopt,
    finals_kind,
    importance,
    plots,
    safe_text,
    sensitivity,
    stats,
    tables,
)
from analysis import normalise as norm
from analysis.frames import coerce_evaluations, coerce_runs, coerce_trials
from analysis.names import (
    AGGREGATE_SUITES,
    BASELINE,
    GRID_AXES,
    OUTER_METHODS,
    method_label,
    ordered_suites,
    outer_with_data,
    suite_label,
)
from analysis.scores import SuiteScores, all_suite_scores
from studies import paper_finals as PF

log = logging.getLogger(__name__)

FIGURES_DIR = "figures"
_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")


def slug(name: str) -> str:
    """A file-name part made only of ``[A-Za-z0-9_-]`` (names come from shared, untrusted rows)."""
    return _UNSAFE.sub("_", str(name)).strip("_") or "_"


def inside(root: Path, *parts: str) -> Path:
    """``root / parts[0] / ... / parts[-1]``, each part one slugged path component (the last keeps
    its extension), checked to resolve inside ``root``: a name built from shared, untrusted rows
    (a suite such as ``x/../../elsewhere``) can never place a file outside the report folder."""
    *dirs, last = parts
    stem, dot, ext = last.rpartition(".")
    name = f"{slug(stem)}.{slug(ext)}" if dot else slug(last)
    path = root.joinpath(*(slug(d) for d in dirs), name)
    if not path.parent.resolve().is_relative_to(
        root.resolve()
    ):  # a folder linked out of the report
        raise ValueError(f"refusing to write {path} outside the report folder {root}")
    return path


def replace_file(path: Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` as a new file: ``write`` fills a temporary file beside it, which then
    replaces whatever ``path`` was; a link planted at ``path`` is replaced, never followed, so
    nothing outside the report folder is ever written through it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


@dataclass(frozen=True)
class ReportSummary:
    """What ``write_report`` wrote.

    figures / tables: paths of the PNG figures and of the CSV / markdown tables.
    missing: human-readable messages on what could not be computed and why.
    notes: warnings and decisions the reader should know (diverged agents counted as 0,
      degenerate bounds, seed truncation, ...).
    index: the HTML page showing everything.
    """

    out_dir: Path
    index: Path
    figures: tuple[Path, ...]
    tables: tuple[Path, ...]
    missing: tuple[str, ...]
    notes: tuple[str, ...]
    finals: str = (
        "tuned"  # the kind of final agents shown: 'tuned' | 'paper' (analysis.finals_kind)
    )


@dataclass
class _Block:
    kind: str  # 'figure' | 'table' | 'text'
    caption: str
    path: Path | None = None
    frame: pd.DataFrame | None = None
    links: tuple[Path, ...] = ()
    title: str = ""  # a table's short title (its folded summary line)
    open: bool = False  # a table shown unfolded


@dataclass
class _Section:
    title: str
    intro: str = ""
    blocks: list[_Block] = field(default_factory=list)


class _Writer:
    """Accumulates files, messages and the HTML sections while the report is built."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.figures: list[Path] = []
        self.tables: list[Path] = []
        self.missing: list[str] = []
        self.notes: list[str] = []
        self.sections: list[_Section] = []
        self.kind = PF.TUNED  # the kind of final agents shown (analysis.finals_kind)
        self.fallback = False  # the paper's bounds stand in for tasks without sweep agents

    def section(self, title: str, intro: str = "") -> _Section:
        s = _Section(title, intro)
        self.sections.append(s)
        return s

    def figure(
        self, section: _Section, name: str, caption: str, draw: Callable[[Path], Path]
    ) -> None:
        path = inside(self.out_dir, FIGURES_DIR, name)
        replace_file(path, draw)
        self.figures.append(path)
        section.blocks.append(_Block("figure", caption, path=path))

    def table(
        self,
        section: _Section | None,
        stem: str,
        frame: pd.DataFrame,
        caption: str,
        markdown: str | None = None,
        show: pd.DataFrame | None = None,
        title: str = "",
        unfolded: bool = False,
    ) -> None:
        """Write ``frame`` as ``stem``.csv (and ``markdown`` as ``stem``.md) and show it (``show``,
        by default ``frame``) in ``section``; text from the storage made safe first (``safe_text``)."""
        frame, show = safe_text.frame(frame), None if show is None else safe_text.frame(show)
        markdown = None if markdown is None else safe_text.markdown(markdown)
        csv = replace_file(
            inside(self.out_dir, f"{stem}.csv"), lambda p: frame.to_csv(p, index=False)
        )
        self.tables.append(csv)
        links = [csv]
        if markdown is not None:
            md = replace_file(inside(self.out_dir, f"{stem}.md"), lambda p: p.write_text(markdown))
            self.tables.append(md)
            links.append(md)
        if section is not None:
            section.blocks.append(
                _Block(
                    "table",
                    caption,
                    frame=frame if show is None else show,
                    links=tuple(links),
                    title=title or stem.replace("_", " "),
                    open=unfolded,
                )
            )

    def run(self, name: str, step: Callable[[], None]) -> None:
        try:
            step()
        except Exception as exc:  # the report must never raise: record and go on
            log.exception("report section %s failed", name)
            self.missing.append(f"error while making the {name}: {type(exc).__name__}: {exc}")


def write_report(
    runs: pd.DataFrame | None,
    evaluations: pd.DataFrame | None,
    trials: pd.DataFrame | None,
    out_dir: str | Path,
    reference_bounds: Mapping[str, tuple[float, float]] | None = None,
    reps: int = 2000,
    seed: int = 0,
    provenance: card.Provenance | None = None,
    finals_bounds: bool = False,
    finals: str = finals_kind.AUTO,
    fallback_bounds: Mapping[str, tuple[float, float]] | None = None,
) -> ReportSummary:
    """Write the full report into ``out_dir`` and return what was written.

    Files (tables at the top level, figures under ``figures/``):
      index.html                      every figure and table with a caption (offline, no JS/CSS links);
                                      per section its figures first, then its tables, folded
      reproducibility.csv / .md       the reproducibility card (analysis.card): one row per checklist item
      reproducibility_tasks.csv / .md the same items per task (and per task and method)
      wall_time.csv / .md             per task and phase: agents, summed wall seconds, batches
      bounds.csv / .md                normalisation min/max per task and their source
      diverged_finals.csv / .md       final agents per suite and method, how many diverged / failed
      metrics.csv / .md               suite, method, metric, point, lower, upper (95% CIs)
      task_finals.csv / .md           per task (the sanity suite's too) and method: final agents, IQM and
                                      mean of their returns with 95% CIs, raw and normalised
      performance_profiles.csv, sample_efficiency.csv   the data behind those figures
      sensitivity_{method}.csv        per task and grid point: mean, sem, seeds, diverged
      base_hyperparameters.csv / .md  frozen base PPO hyperparameters per task
      outer_hyperparameters.csv / .md optimal grid point per task and outer method
      baseline_sweep.csv              baseline trial values in trial order
      baseline_importances.csv / .md  fANOVA hyperparameter importances per task (long CSV; wide markdown)
      coopt_history.csv               with co-optimisation studies: per task the baseline's and each
                                      co-optimisation's completed trials, best value so far
      coopt_improvement.csv / .md     P(co-optimised finals > frozen-base finals of the method) per task
      figures/aggregates.png, probability_of_improvement.png, task_finals_{suite}.png, performance_profiles.png,
        sample_efficiency.png, sensitivity_{method}.png (suite level),
        sensitivity_{method}_{suite}.png (per task), baseline_sweep_{suite}.png,
        baseline_history_{task}.png (Optuna's optimisation history, freeze marked),
        baseline_importance_{task}.png (Optuna's importance plot), final_curves_{suite}.png,
        coopt_history_{task}.png and coopt_improvement.png (only with co-optimisation studies)

    reps: bootstrap replications per estimate; seed: fixes every bootstrap and the fANOVA forests.
    provenance: what the storage records besides the tables (the studies' attributes, the workers'
      hosts) and the software versions, for the reproducibility card; None: only what the tables
      hold, with the versions installed here.
    finals_bounds: normalise over the final agents' returns and evaluations
      (``normalise.finals_bounds_table``: marl-eval's bounds for ``sweeper export --format
      marl-eval``) instead of every agent's final return; ``reference_bounds`` is then ignored.
    finals: the kind of final agents shown (``analysis.finals_kind.CHOICES``: auto, tuned, paper);
      the other kind's are left out of every section (a note says they are there), so the two
      never share an aggregate, and the report says which kind it shows.
    fallback_bounds: published bounds (``studies.reference.NORMALISATION_BOUNDS``) for the tasks
      without sweep agents to compute their own (a storage of paper-row finals), said so in the
      figures' titles and the bounds' description; ignored with ``reference_bounds`` or
      ``finals_bounds``.
    """
    out = Path(out_dir)
    w = _Writer(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / FIGURES_DIR).mkdir(exist_ok=True)
    except OSError as exc:
        return ReportSummary(out, out / "index.html", (), (), (f"cannot create {out}: {exc}",), ())
    state: dict = {}

    def prepare() -> None:
        every = coerce_runs(runs)
        w.kind, notes = finals_kind.choose(every, finals)
        w.notes.extend(notes)
        state["runs"] = finals_kind.only(every, w.kind)
        state["evaluations"] = coerce_evaluations(evaluations)
        state["trials"] = coerce_trials(trials)
        if not len(state["runs"]):
            w.missing.append("no runs at all: the database is empty")
        elif w.kind == PF.PAPER and not (state["runs"]["phase"] == "final").any():
            w.missing.append(
                "no paper-row final agents in this storage (`sweeper final --task TASK --hparams paper`)"
            )
        fallback = None if reference_bounds is not None else fallback_bounds
        state["bounds"] = (
            norm.finals_bounds_table(state["runs"], state["evaluations"])
            if finals_bounds
            else norm.bounds_table(state["runs"], reference_bounds, fallback)
        )
        w.fallback = (
            not finals_bounds
            and fallback is not None
            and bool((state["bounds"]["source"] == norm.REFERENCE).any())
        )
        state["normalised"] = norm.normalise(state["runs"], state["bounds"])

    w.run("input tables", prepare)
    if "normalised" not in state:
        _write_index(w, reps, seed)
        return _summary(w)
    rn, bounds = state["normalised"], state["bounds"]

    def start_importances() -> (
        None
    ):  # fANOVA, the costliest step, fits in other processes meanwhile
        studies = importance.rebuild_baseline_studies(state["trials"])
        state["importances"] = (studies, importance.PendingImportances(studies, seed))

    w.run("hyperparameter importances", start_importances)
    suites: dict[str, SuiteScores] = {}
    w.run("score matrices", lambda: suites.update(_scores(w, rn)))
    aggregate = w.section("Aggregate performance")
    w.run(
        "aggregate metrics",
        lambda: _aggregate_section(w, aggregate, rn, suites, bounds, reps, seed),
    )
    w.run("per-task finals", lambda: _task_finals_section(w, aggregate, rn, bounds, reps, seed))
    w.run("reproducibility card", lambda: _card_section(w, rn, state["trials"], provenance))
    w.run("normalisation bounds", lambda: _bounds_section(w, rn, bounds))
    w.run("performance profiles", lambda: _profile_section(w, suites, bounds, reps, seed))
    w.run(
        "sample-efficiency curves",
        lambda: _efficiency_section(w, suites, bounds, rn, state["evaluations"], reps, seed),
    )
    points: dict[str, pd.DataFrame] = {}
    w.run("sensitivity plots", lambda: _sensitivity_section(w, rn, bounds, points))
    w.run("hyperparameter tables", lambda: _hyperparameter_section(w, rn, state["trials"], points))
    w.run(
        "baseline sweep plots",
        lambda: _baseline_section(w, rn, state["trials"], seed, state.get("importances")),
    )
    w.run("per-task final curves", lambda: _final_curves_section(w, rn, state["evaluations"]))
    w.run("co-optimisation", lambda: _coopt_section(w, rn, state["trials"], reps, seed))
    _write_index(w, reps, seed)
    return _summary(w)


def _summary(w: _Writer) -> ReportSummary:
    return ReportSummary(
        w.out_dir,
        w.out_dir / "index.html",
        tuple(w.figures),
        tuple(w.tables),
        tuple(w.missing),
        tuple(w.notes),
        w.kind,
    )


# ----------------------------------------------------------------------------- sections


def _card_section(
    w: _Writer, rn: pd.DataFrame, trials: pd.DataFrame, provenance: card.Provenance | None
) -> None:
    prov = (
        provenance
        if provenance is not None
        else card.Provenance(versions=card.installed_versions())
    )
    c = card.reproducibility_card(rn, trials, prov)
    sec = w.section(
        "Reproducibility card",
        f"After the reporting checklist of {card.CITATION}: what was searched "
        "and how, the budgets, the tuning and test seeds, what was selected, where and for how long it ran. "
        "Every value comes from the storage (the studies' recorded attributes, the runs, the workers); what "
        f'it does not record says "{card.NOT_RECORDED}". Software versions are those installed when the '
        "report was made, unless a study recorded its own.",
    )
    w.table(
        sec,
        "reproducibility",
        c.overview,
        "One row per checklist item over every task.",
        markdown=tables.markdown_table(c.overview),
        title="The checklist, over every task",
        unfolded=True,
    )
    w.table(
        sec,
        "reproducibility_tasks",
        c.per_task,
        "The same items per task (scope: task, or task / method).",
        markdown=tables.markdown_table(c.per_task),
        title="Per task and method",
    )
    w.table(
        sec,
        "wall_time",
        c.wall,
        "Agents of one batch train together and each carries the batch's wall time: "
        "agent_seconds sums them per agent, batch_seconds once per batch (told apart by study, created_at and "
        "wall_seconds).",
        markdown=tables.markdown_table(c.wall, floatfmt="{:.1f}"),
        title="Wall time per task and phase",
    )


def _bounds_section(w: _Writer, rn: pd.DataFrame, bounds: pd.DataFrame) -> None:
    sec = w.section("Normalisation bounds", norm.describe_bounds(bounds, w.fallback))
    w.notes.extend(norm.bounds_warnings(bounds, rn))
    w.table(
        sec,
        "bounds",
        bounds,
        "Min/max final return per task used for normalisation "
        "(source: 'observed' over num_agents sweep and final agents, or 'reference': the paper's table).",
        title="Normalisation bounds per task",
        markdown=norm.describe_bounds(bounds, w.fallback)
        + "\n\n"
        + tables.markdown_table(bounds, floatfmt="{:.6g}"),
    )
    diverged = norm.diverged_finals(rn)
    for row in diverged.itertuples(index=False):
        label = f"{suite_label(row.suite)} / {method_label(row.method)}"
        if row.unscored:
            w.notes.append(
                f"{label}: {row.unscored} of {row.agents} final agents never had a finite evaluation; "
                "each counts as its task's minimum (score 0)"
            )
        if row.diverged:
            w.notes.append(
                f"{label}: {row.diverged} of {row.agents} final agents diverged during training; each "
                "is scored by its best finite evaluated parameters"
            )
        if row.failed:
            w.notes.append(f"{label}: {row.failed} final runs failed and are left out")
    total = int(diverged["unscored"].sum()) if len(diverged) else 0
    w.table(
        sec,
        "diverged_finals",
        diverged,
        "Final agents per suite and method: diverged = its training became NaN/inf at some point (it is "
        'scored by its best finite evaluated parameters, the paper\'s "best policy identified"); unscored = '
        f"it never had a finite evaluation, and counts as its task's minimum (normalised 0) in every "
        f"aggregate ({total} in all). Failed runs are left out.",
        markdown=tables.markdown_table(diverged),
        title="Diverged and unscored final agents",
    )


def _present_suites(rn: pd.DataFrame) -> list[str]:
    """The aggregated suites with any run in the storage: the only ones whose gaps are "missing"."""
    present = set(rn["suite"].dropna())
    return [s for s in AGGREGATE_SUITES if s in present]


def _outer(rn: pd.DataFrame) -> tuple[str, ...]:
    """The outer methods compared: the protocol's, and the opt-in ones with runs (``outer_with_data``)."""
    return outer_with_data(rn["method"].dropna().unique())


def _scores(w: _Writer, rn: pd.DataFrame) -> dict[str, SuiteScores]:
    suites = all_suite_scores(
        rn, _present_suites(rn), extra=[m for m in _outer(rn) if m not in OUTER_METHODS]
    )
    for ss in suites.values():
        w.missing.extend(ss.missing)
        w.notes.extend(ss.notes)
        if not ss.empty and len(ss.tasks) == 1:
            w.notes.append(
                f"{suite_label(ss.suite)}: aggregates over a single task ({ss.tasks[0]})"
            )
    return {s: ss for s, ss in suites.items() if not ss.empty}


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _suite_title(w: _Writer, ss: SuiteScores, bounds: pd.DataFrame, short: bool = False) -> str:
    """A suite's figure title: its tasks, the kind and number of final seeds, how they were normalised."""
    label = norm.normalisation_label(bounds, ss.tasks, w.fallback)
    n = len(ss.tasks)
    tasks = _count(n, "task")
    seeds = f"{ss.num_runs} {PF.KIND_LABELS[w.kind]} final seeds"
    if short:
        return f"{suite_label(ss.suite)}: {tasks} × {seeds}\n{label}"
    head = f"{suite_label(ss.suite)}: {tasks} ({', '.join(ss.tasks)}) × {seeds}"
    return f"{head}{', ' if len(head) + len(label) <= 110 else chr(10)}{label}"  # a long one on two lines


def _aggregate_section(
    w: _Writer,
    sec: _Section,
    rn: pd.DataFrame,
    suites: dict[str, SuiteScores],
    bounds: pd.DataFrame,
    reps: int,
    seed: int,
) -> None:
    sec.intro = (
        f"{finals_kind.describe(w.kind)} "
        "Per-suite rliable aggregates of the final agents' min/max normalised scores, and each "
        "method's final agents per task (every task, the sanity suite's included), 95% "
        f"stratified-bootstrap confidence intervals ({reps} replications, seed {seed}). "
        f"{norm.describe_bounds(bounds, w.fallback)} An unscored final agent scores 0 (its task's minimum); the "
        "sanity suite (cartpole) is not aggregated."
    )
    if not _present_suites(rn):
        names = ", ".join(suite_label(s) for s in AGGREGATE_SUITES)
        sec.blocks.append(
            _Block(
                "text",
                f"No run of an aggregated suite ({names}) is in this storage, so there "
                "are no suite aggregates; the final agents of its tasks are in the per-task table "
                "below.",
            )
        )
    agg = stats.aggregates(suites.values(), reps=reps, seed=seed)
    outer = _outer(rn)
    poi = stats.probability_of_improvement(suites.values(), reps=reps, seed=seed, methods=outer)
    for suite, ss in suites.items():
        if BASELINE not in ss.scores:
            w.missing.append(
                f"{suite_label(suite)}: no baseline final agents, so no probability of improvement"
            )
        elif not any(m in ss.scores for m in outer):
            w.missing.append(
                f"{suite_label(suite)}: no outer-method final agents, so no probability of improvement"
            )
    metrics = tables.metrics_table(agg, poi)
    if len(agg):
        order = [s for s in ordered_suites(agg["suite"])]
        w.figure(
            sec,
            "aggregates.png",
            "Aggregate point estimates (median, IQM, mean, optimality gap) per "
            "suite; bars are 95% CIs, ticks the point estimates.",
            lambda p: plots.plot_aggregates(
                agg, order, {s: _suite_title(w, suites[s], bounds) for s in order}, p
            ),
        )
    elif _present_suites(rn):
        w.missing.append("no suite has final agents: no aggregate metrics")
    if len(poi):
        order = [s for s in ordered_suites(poi["suite"])]
        w.figure(
            sec,
            "probability_of_improvement.png",
            "Probability that an outer method's final agent "
            "beats a baseline one on a random task of the suite (P(X > Y) + 0.5 P(X = Y), averaged "
            "over tasks), 95% CIs.",
            lambda p: plots.plot_probability_of_improvement(
                poi, order, {s: _suite_title(w, suites[s], bounds, short=True) for s in order}, p
            ),
        )
    shown = (
        sec if _present_suites(rn) else None
    )  # the file always; the page only where a suite could have some
    w.table(
        shown,
        "metrics",
        metrics,
        "For probability_of_improvement, method is the outer method compared against the baseline.",
        markdown=tables.metrics_markdown(metrics),
        title="All aggregate metrics, with 95% CIs",
    )


def _task_finals_section(
    w: _Writer, sec: _Section, rn: pd.DataFrame, bounds: pd.DataFrame, reps: int, seed: int
) -> None:
    table = stats.task_finals(rn, bounds, reps=reps, seed=seed)
    if not len(table):
        if len(rn):
            how = "--task TASK --hparams paper" if w.kind == PF.PAPER else "--task TASK"
            w.missing.append(
                f"no final agents of any task: no per-task finals (`sweeper final {how}`)"
            )
        return
    for suite in ordered_suites(table["suite"]):
        tasks = table.loc[table["suite"] == suite, "task"].nunique()
        w.figure(
            sec,
            f"task_finals_{suite}.png",
            f"{suite_label(suite)}: IQM of each method's final agents' raw "
            "returns per task (one panel per task, its own scale); bars are 95% CIs, ticks the point estimates "
            "(rliable's plot_interval_estimates).",
            lambda p, suite=suite, tasks=tasks: plots.plot_task_finals(
                table,
                suite,
                f"{PF.KIND_LABELS[w.kind].capitalize()} final agents per task, "
                f"{suite_label(suite)}: {_count(tasks, 'task')}",
                p,
            ),
        )
    wide = tables.task_finals_wide(table)
    w.table(
        sec,
        "task_finals",
        table,
        "Per task and method, its final agents (failed runs left out; an unscored "
        "one counts as the task's minimum): IQM and mean of their final returns with 95% stratified-bootstrap "
        "CIs, raw and normalised by the task's bounds. The CSV is long: suite, task, method, agents, unscored, "
        "scale (raw | normalised), metric (iqm | mean), point, lower, upper.",
        markdown=tables.task_finals_markdown(table),
        show=wide,
        title="Final agents per task and method",
        unfolded=not _present_suites(rn),
    )


def _profile_section(
    w: _Writer, suites: dict[str, SuiteScores], bounds: pd.DataFrame, reps: int, seed: int
) -> None:
    if not suites:
        return
    sec = w.section("Performance profiles")
    prof = stats.performance_profiles(suites.values(), reps=reps, seed=seed)
    order = ordered_suites(prof["suite"])
    w.figure(
        sec,
        "performance_profiles.png",
        "Fraction of final runs (all tasks of the suite) whose normalised "
        "score exceeds τ, with 95% CI bands.",
        lambda p: plots.plot_performance_profiles(
            prof, order, {s: _suite_title(w, suites[s], bounds, short=True) for s in order}, p
        ),
    )
    w.table(None, "performance_profiles", prof, "")


def _efficiency_section(
    w: _Writer,
    suites: dict[str, SuiteScores],
    bounds: pd.DataFrame,
    rn: pd.DataFrame,
    evaluations: pd.DataFrame,
    reps: int,
    seed: int,
) -> None:
    if not suites:
        return
    ev = norm.normalise_evaluations(evaluations, rn, bounds)
    curves, notes = stats.sample_efficiency(suites.values(), ev, reps=reps, seed=seed)
    w.notes.extend(notes)
    for suite in suites:
        if not (curves["suite"] == suite).any():
            w.missing.append(
                f"{suite_label(suite)}: no intermediate evaluations of the final agents, so no "
                "sample-efficiency curve"
            )
    if not len(curves):
        return
    sec = w.section("Sample efficiency")
    order = ordered_suites(curves["suite"])
    w.figure(
        sec,
        "sample_efficiency.png",
        "IQM of the normalised intermediate evaluation return of the final "
        "agents at each evaluation (common axis: evaluation index; x is the mean env step of that "
        "evaluation over the suite's tasks), 95% CI bands.",
        lambda p: plots.plot_sample_efficiency(
            curves, order, {s: _suite_title(w, suites[s], bounds, short=True) for s in order}, p
        ),
    )
    w.table(None, "sample_efficiency", curves, "")


def _sensitivity_section(
    w: _Writer, rn: pd.DataFrame, bounds: pd.DataFrame, points: dict[str, pd.DataFrame]
) -> None:
    sec = w.section(
        "Hyperparameter sensitivity",
        "Phase 'sweep' grid runs of each outer method. A grid point "
        "is the mean normalised final return over its seeds with a finite return; suite panels "
        "average the per-task means (a point is blank unless every task has it). White cells: not "
        "run, or every seed diverged. The star marks the best point.",
    )
    for method in _outer(rn):
        pts = sensitivity.grid_points(rn, method)
        if not len(pts):
            w.missing.append(
                f"no {method_label(method)} grid runs yet: no {method_label(method)} sensitivity plots"
            )
            continue
        points[method] = pts
        w.table(None, f"sensitivity_{method}", pts, "")
        unscored = int(pts["n_unscored"].sum())
        if unscored:
            w.notes.append(
                f"{method_label(method)} grids: {unscored} sweep agents never had a finite evaluation; "
                "their points' trials failed and are blank"
            )
        agg_suites = [s for s in ordered_suites(pts["suite"]) if s in AGGREGATE_SUITES]
        grids = {s: sensitivity.suite_grid(pts, s, method) for s in agg_suites}
        label = norm.normalisation_label(bounds, list(pts["task"].unique()), w.fallback)
        if grids:
            names = {
                f"{suite_label(s)} ({_count(pts[pts['suite'] == s]['task'].nunique(), 'task')})": g
                for s, g in grids.items()
            }
            title = f"{method_label(method)} sensitivity, mean over each suite's tasks ({label})"
            caption = (
                f"{method_label(method)}: mean normalised return across each suite's tasks as a function "
                "of its grid hyperparameters"
                + (", standard error shaded." if len(GRID_AXES[method]) == 1 else ".")
            )
            _sensitivity_figure(w, sec, method, f"sensitivity_{method}.png", names, title, caption)
        for suite in ordered_suites(pts["suite"]):
            sub = pts[pts["suite"] == suite]
            per_task = {t: sub[sub["task"] == t] for t in sorted(sub["task"].unique())}
            title = f"{method_label(method)} sweep per task, {suite_label(suite)} ({label})"
            caption = (
                f"{method_label(method)} grid per task of {suite_label(suite)}: each point's trial value "
                "(mean of its seeds), normalised."
            )
            _sensitivity_figure(
                w, sec, method, f"sensitivity_{method}_{suite}.png", per_task, title, caption
            )
            raw = {t: sensitivity.raw(g) for t, g in per_task.items()}
            _sensitivity_figure(
                w,
                sec,
                method,
                f"sensitivity_{method}_{suite}_raw.png",
                raw,
                f"{method_label(method)} sweep per task, {suite_label(suite)}: mean return of the seeds",
                "The same grids in raw returns, as the paper's appendix figures plot them.",
                "Mean return (seeds)",
            )


def _sensitivity_figure(
    w: _Writer,
    sec: _Section,
    method: str,
    name: str,
    grids: dict[str, pd.DataFrame],
    title: str,
    caption: str,
    value_label: str = plots.NORMALISED,
) -> None:
    if len(GRID_AXES[method]) == 1:
        w.figure(
            sec,
            name,
            caption,
            lambda p: plots.plot_line_sensitivity(grids, method, title, p, value_label),
        )
    else:
        matrices = {k: sensitivity.heatmap(g, method) for k, g in grids.items()}
        w.figure(
            sec,
            name,
            caption,
            lambda p: plots.plot_heatmaps(matrices, method, title, p, value_label),
        )


def _hyperparameter_section(
    w: _Writer, rn: pd.DataFrame, trials: pd.DataFrame, points: dict[str, pd.DataFrame]
) -> None:
    sec = w.section("Hyperparameters")
    base, notes = tables.base_hyperparameters(rn, trials)
    w.notes.extend(notes)
    if not len(base):
        w.missing.append("no outer grids and no baseline sweep runs: no base hyperparameters")
    shown = [c for c in ["task", "suite", *tables.BASE_NAMES, "source"] if c in base.columns]
    w.table(
        sec,
        "base_hyperparameters",
        base,
        "Frozen base PPO hyperparameters per task (those of the outer "
        "grids, or of the best of the first 500 baseline trials while there are no grids); the CSV has "
        "every recorded setting.",
        markdown=tables.markdown_table(base[shown]),
        show=base[shown],
        title="Frozen base PPO hyperparameters per task",
    )
    optimal = tables.optimal_outer(points, tables.base_values(rn))
    if w.kind == PF.TUNED:  # paper-row finals do not use the grids' optima, by design
        w.notes.extend(tables.final_configuration_notes(rn, optimal))
    w.table(
        sec,
        "outer_hyperparameters",
        optimal,
        "Optimal grid point per task and outer method: the best "
        "trial value (mean final return of the point's seeds, what `sweeper final` selects by); "
        "improvement_pct against the base's value in the baseline sweep; effective_lr = σ / (1 - μ) for "
        "Nesterov; n_diverged seeds diverged during training (scored by their best earlier parameters).",
        markdown=tables.outer_markdown(optimal) + "\n" + tables.markdown_table(optimal),
        title="Optimal grid point per task and outer method",
    )


def _failed_trial_notes(trials: pd.DataFrame) -> list[str]:
    """Per study: how many FAILed trials the targets skipped (``--trials`` counts COMPLETE ones)."""
    tr = coerce_trials(trials)
    failed = tr[tr["state"] == "FAIL"].groupby("study_name").size()
    return [
        f"{name}: {n} failed trial{'s' if n > 1 else ''} skipped (targets count completed trials)"
        for name, n in failed.items()
    ]


def _baseline_section(
    w: _Writer,
    rn: pd.DataFrame,
    trials: pd.DataFrame,
    seed: int = 0,
    started: tuple[dict, importance.PendingImportances] | None = None,
) -> None:
    """``started``: the rebuilt studies and their importances under way (``write_report``); None:
    rebuilt and computed here."""
    w.notes.extend(_failed_trial_notes(trials))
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
    studies, pending = started if started is not None else (None, None)
    if pending is None:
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
        sec.blocks.append(_Block("text", f"{task}: no hyperparameter importance chart: {reason}."))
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
            lambda p, tasks=tasks, suite=suite: plots.plot_baseline_sweep(
                sweep, tasks, f"Baseline PPO sweep performance, {suite_label(suite)}", p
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
                    lambda p, task=task, values=values: plots.plot_param_importances(
                        studies[task].study,
                        dict(zip(values["param"], values["importance"])),
                        f"Hyperparameter importances (fANOVA), {task}/baseline",
                        p,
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
    w: _Writer, sec: _Section, task: str, rebuilt: importance.Rebuilt, recorded: int | None
) -> None:
    freeze = importance.freeze_of(rebuilt.study, recorded)
    source = "recorded by its grids" if freeze.recorded else "the default: no grid recorded one"
    if freeze.cutoff is None:
        title = (
            f"Optimisation history, {task}/baseline ({rebuilt.complete} completed trials; freeze at "
            f"{freeze.freeze_at} not reached)"
        )
        where = f"the freeze at {freeze.freeze_at} completed trials ({source}) is not reached yet"
    else:
        title = (
            f"Optimisation history, {task}/baseline ({rebuilt.complete} completed trials)\nfrozen base: "
            f"#{freeze.base.number}, best of the first {freeze.freeze_at} (up to #{freeze.cutoff})"
        )
        where = (
            f"the dashed line is the freeze after the first {freeze.freeze_at} completed trials (up to "
            f"#{freeze.cutoff}; --freeze-at {freeze.freeze_at}, {source}), the star the frozen base (trial "
            f"#{freeze.base.number})"
        )
    base = freeze.base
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


def _final_curves_section(w: _Writer, rn: pd.DataFrame, evaluations: pd.DataFrame) -> None:
    curves = sensitivity.final_curves(rn, evaluations)
    if not len(curves):
        w.missing.append("no intermediate evaluations of final agents: no per-task final curves")
        return
    sec = w.section("Individual task performance")
    for suite in ordered_suites(curves["suite"]):
        tasks = sorted(curves.loc[curves["suite"] == suite, "task"].unique())
        w.figure(
            sec,
            f"final_curves_{suite}.png",
            f"Final agents of {suite_label(suite)}: mean raw evaluation "
            "return over seeds, ± 1 standard deviation shaded.",
            lambda p, tasks=tasks, suite=suite: plots.plot_final_curves(
                curves,
                tasks,
                f"Individual task performance, {suite_label(suite)}: mean over "
                f"{PF.KIND_LABELS[w.kind]} final seeds, ± 1 std shaded",
                p,
            ),
        )


def _coopt_section(
    w: _Writer, rn: pd.DataFrame, trials: pd.DataFrame, reps: int, seed: int
) -> None:
    """Only where the storage has co-optimisation studies (``sweeper coopt``) or their agents."""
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
        shown = ", ".join(f"{method_label(m)} {n}" for m, n in counts.items())
        w.figure(
            sec,
            f"coopt_history_{task}.png",
            f"{task}: best trial value so far (the mean return of a trial's "
            f"agents) against completed trials, the baseline study beside each co-optimisation study "
            f"({shown} completed trials); dots are the trials.",
            lambda p, task=task: plots.plot_coopt_history(
                history, task, f"{task}: baseline TPE and co-optimisation TPE, best value so far", p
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


# ----------------------------------------------------------------------------- HTML

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1320px; margin: 0 auto; padding: 0 1.2em 3em;
  color: #222; line-height: 1.4; }
h1 { margin: 0.6em 0 0.2em; } h2 { border-bottom: 1px solid #bbb; margin: 1.8em 0 0.5em; padding-bottom: 0.1em; }
.lede { color: #444; margin: 0.2em 0 0.8em; }
nav ol { display: flex; flex-wrap: wrap; gap: 0.3em 1.2em; list-style: none; padding: 0.5em 0.8em; margin: 0;
  background: #f4f4f4; border-radius: 4px; }
.status { margin: 0.8em 0; } .status h2 { font-size: 1.05em; border: none; margin: 0.6em 0 0.2em; }
.missing li { color: #8a3b00; } .missing { margin: 0.2em 0; }
.intro { max-width: 75em; }
.figures { display: flex; flex-wrap: wrap; gap: 0 1.5em; align-items: flex-start; }
figure { margin: 0.6em 0 1.2em; max-width: 100%; } figure img { width: 100%; height: auto; border: 1px solid #ddd; }
figcaption, .caption { font-size: 0.92em; color: #444; margin: 0.3em 0; max-width: 75em; }
details { margin: 0.5em 0; border: 1px solid #ddd; border-radius: 4px; padding: 0.3em 0.7em; background: #fcfcfc; }
summary { cursor: pointer; font-weight: 600; } summary .rows { font-weight: normal; color: #666; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; vertical-align: top; } th { background: #f0f0f0; }
table.text td, table.text th { text-align: left; } table.text td:last-child { color: #555; }
table.text td:nth-child(-n+2) { white-space: nowrap; }
"""


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _anchor(title: str, taken: set[str]) -> str:
    base = slug(title.lower().replace(" ", "-")) or "section"
    name, k = base, 2
    while name in taken:
        name, k = f"{base}-{k}", k + 1
    taken.add(name)
    return name


def _table_html(frame: pd.DataFrame) -> str:
    texty = any(isinstance(v, str) and len(v) > 40 for col in frame.columns for v in frame[col])
    table = frame.to_html(
        index=False, na_rep="", float_format=_fmt, border=0, classes="text" if texty else None
    )
    return table.replace(' border="0"', "")  # an obsolete attribute in HTML5


FIGURE_SCALE = (
    0.75  # figures are shown at this fraction of their pixel size (sharp, and two fit side by side)
)


def _png_size(path: Path) -> tuple[int, int] | None:
    """A PNG's pixel width and height, from its header (None if it is no PNG)."""
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return None
    if len(head) < 24 or not head.startswith(b"\x89PNG\r\n\x1a\n"):
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _block_html(w: _Writer, b: _Block) -> str:
    if b.kind == "figure" and b.path is not None:
        rel = html.escape(b.path.relative_to(w.out_dir).as_posix())
        cap = html.escape(b.caption)
        size = _png_size(b.path)
        if size is None:
            return f"<figure><a href='{rel}'><img src='{rel}' alt='{cap}'></a><figcaption>{cap}</figcaption></figure>"
        width, height = (round(v * FIGURE_SCALE) for v in size)
        return (
            f"<figure style='width: {width}px'><a href='{rel}'><img src='{rel}' alt='{cap}' width='{width}' "
            f"height='{height}'></a><figcaption>{cap}</figcaption></figure>"
        )
    if b.kind == "table" and b.frame is not None:
        links = ", ".join(
            f"<a href='{html.escape(p.name)}'>{html.escape(p.name)}</a>" for p in b.links
        )
        rows = f"{len(b.frame)} row{'' if len(b.frame) == 1 else 's'}"
        body = (
            f"<div class='scroll'>{_table_html(b.frame)}</div>"
            if len(b.frame)
            else "<p><em>empty</em></p>"
        )
        caption = f"{html.escape(b.caption)} " if b.caption else ""
        return (
            f"<details{' open' if b.open else ''}><summary>{html.escape(b.title)} <span class='rows'>({rows})"
            f"</span></summary><p class='caption'>{caption}Files: {links}.</p>{body}</details>"
        )
    if b.kind == "text":
        return f"<p>{html.escape(b.caption)}</p>"
    return ""


def _write_index(w: _Writer, reps: int, seed: int) -> None:
    """index.html: a contents bar, what is missing, the notes (folded), then each section with its
    figures first and its tables folded (``<details>``); images by relative path, no scripts."""
    taken: set[str] = set()
    anchors = [_anchor(s.title, taken) for s in w.sections]
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>Outer-PPO report</title><style>{_CSS}</style></head><body>",
        "<header><h1>Outer-PPO sweep report</h1>",
        f"<p class='lede'>{len(w.figures)} figures, {len(w.tables)} tables; bootstrap: {reps} replications, seed "
        f"{seed}. Figures first (click one for full size), tables folded below them; every table is also a CSV / "
        f"markdown file next to this page. {html.escape(finals_kind.describe(w.kind))}</p>",
    ]
    contents = "".join(
        f"<li><a href='#{a}'>{html.escape(s.title)}</a></li>" for a, s in zip(anchors, w.sections)
    )
    parts.append(f"<nav aria-label='Contents'><ol>{contents}</ol></nav></header>")
    parts.append("<div class='status'><h2>Missing</h2>")
    if w.missing:
        parts.append(
            "<ul class='missing'>"
            + "".join(f"<li>{html.escape(m)}</li>" for m in w.missing)
            + "</ul>"
        )
    else:
        parts.append("<p>Nothing: every section could be computed.</p>")
    if w.notes:
        parts.append(
            f"<details class='notes'><summary>Notes <span class='rows'>({len(w.notes)})</span></summary>"
            "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in w.notes) + "</ul></details>"
        )
    parts.append("</div>")
    order = {"figure": 0, "text": 1, "table": 2}
    for a, s in zip(anchors, w.sections):
        parts.append(f"<section id='{a}'><h2>{html.escape(s.title)}</h2>")
        if s.intro:
            parts.append(f"<p class='intro'>{html.escape(s.intro)}</p>")
        blocks = sorted(
            s.blocks, key=lambda b: order.get(b.kind, 3)
        )  # stable: figures, then text, then tables
        figures = [_block_html(w, b) for b in blocks if b.kind == "figure"]
        if figures:
            parts.append("<div class='figures'>" + "".join(figures) + "</div>")
        parts.extend(_block_html(w, b) for b in blocks if b.kind != "figure")
        parts.append("</section>")
    parts.append("</body></html>")
    try:
        text = safe_text.page("\n".join(parts))  # names from the storage: no raw control characters
        replace_file(w.out_dir / "index.html", lambda p: p.write_text(text, encoding="utf-8"))
    except OSError as exc:
        w.missing.append(f"cannot write index.html: {exc}")
