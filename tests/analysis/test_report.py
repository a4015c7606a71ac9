import re
from html.parser import HTMLParser

import pandas as pd
import pytest

from analysis.report import write_report
from tests.analysis.synthetic import Spec, make_dataset

# tests that use these module fixtures are left out of the fast tier (tests/conftest.py)
WHOLE_RUN_FIXTURES = {"full"}

REPS = 200
PNG = b"\x89PNG\r\n\x1a\n"
SUITE_FIGURES = [
    "aggregates.png",
    "probability_of_improvement.png",
    "performance_profiles.png",
    "sample_efficiency.png",
    "sensitivity_outer-lr.png",
    "sensitivity_outer-nesterov.png",
    "sensitivity_biased-init.png",
]
PER_TASK = [
    "sensitivity_outer-lr_{}.png",
    "sensitivity_outer-nesterov_{}.png",
    "sensitivity_biased-init_{}.png",
    "sensitivity_outer-lr_{}_raw.png",
    "sensitivity_outer-nesterov_{}_raw.png",
    "sensitivity_biased-init_{}_raw.png",
    "baseline_sweep_{}.png",
    "final_curves_{}.png",
    "task_finals_{}.png",
]
PER_BASELINE_TASK = ["baseline_history_{}.png", "baseline_importance_{}.png"]
TABLES = [
    "bounds.csv",
    "bounds.md",
    "diverged_finals.csv",
    "metrics.csv",
    "metrics.md",
    "task_finals.csv",
    "task_finals.md",
    "base_hyperparameters.csv",
    "base_hyperparameters.md",
    "outer_hyperparameters.csv",
    "outer_hyperparameters.md",
    "baseline_importances.csv",
    "baseline_importances.md",
    "reproducibility.csv",
    "reproducibility.md",
    "reproducibility_tasks.csv",
    "reproducibility_tasks.md",
    "wall_time.csv",
    "wall_time.md",
]
VOID = {"img", "meta", "br", "hr", "link", "input", "source", "wbr"}


class _Page(HTMLParser):
    """Checks that every element is closed in order, and records per section what it shows."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.sections: list[
            tuple[str, list[str]]
        ] = []  # (id, ['figure' | 'details' | 'details-open'])
        self.images: list[dict] = []
        self.tables_outside_details = 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self.sections.append((a.get("id", ""), []))
        if tag in ("figure", "details") and self.sections and "section" in self.stack:
            self.sections[-1][1].append(tag + ("-open" if tag == "details" and "open" in a else ""))
        if tag == "img":
            self.images.append(a)
        if tag == "table" and "details" not in self.stack:
            self.tables_outside_details += 1
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
        else:
            self.stack.pop()


def _no_errors(summary):
    assert not [m for m in summary.missing if m.startswith("error")], summary.missing


# 20 baseline trials per task: the fewest that get an importance chart (analysis.importance.MIN_TRIALS)
FULL = Spec(
    suites={"brax": ("ant", "hopper"), "minatar": ("breakout", "freeway"), "sanity": ("cartpole",)},
    baseline_trials=20,
)


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    runs, evaluations, trials = make_dataset(FULL)
    # one final agent that never had a finite evaluation (it must count as 0 and be reported), and
    # one that diverged late (it keeps its score and is reported as diverged)
    idx = runs.index[
        (runs["phase"] == "final") & (runs["task"] == "ant") & (runs["method"] == "outer-lr")
    ]
    runs.loc[idx[0], ["final_return", "status"]] = [None, "diverged"]
    runs.loc[idx[1], "status"] = "diverged"
    out = tmp_path_factory.mktemp("report")
    return write_report(runs, evaluations, trials, out, reps=REPS, seed=0), out


def test_full_report_writes_every_figure_as_a_png(full):
    summary, out = full
    expected = SUITE_FIGURES + [
        p.format(s) for p in PER_TASK for s in ("brax", "minatar", "sanity")
    ]
    expected += [
        p.format(t)
        for p in PER_BASELINE_TASK
        for t in ("ant", "hopper", "breakout", "freeway", "cartpole")
    ]
    for name in expected:
        path = out / "figures" / name
        assert path in summary.figures, name
        data = path.read_bytes()
        assert len(data) > 0 and data.startswith(PNG), name
    assert len(summary.figures) == len(expected)
    for name in TABLES:
        assert (out / name) in summary.tables and (out / name).stat().st_size > 0
    _no_errors(summary)
    assert summary.missing == ()  # Jumanji was never run: nothing of it is "missing"


def test_full_report_metrics_csv(full):
    _, out = full
    metrics = pd.read_csv(out / "metrics.csv")
    assert list(metrics.columns) == ["suite", "method", "metric", "point", "lower", "upper"]
    assert set(metrics["suite"]) == {"brax", "minatar"}  # sanity is not aggregated
    assert set(metrics["metric"]) == {
        "median",
        "iqm",
        "mean",
        "optimality_gap",
        "probability_of_improvement",
    }
    poi = metrics[metrics["metric"] == "probability_of_improvement"]
    assert sorted(poi["method"]) == sorted(["outer-lr", "outer-nesterov", "biased-init"] * 2)
    assert (
        (metrics["lower"] <= metrics["point"] + 1e-9)
        & (metrics["point"] <= metrics["upper"] + 1e-9)
    ).all()


def test_diverged_and_unscored_final_agents_are_reported(full):
    summary, out = full
    assert any(
        "Brax / Outer-LR: 1 of 16 final agents never had a finite evaluation" in n
        for n in summary.notes
    )
    assert any(
        "Brax / Outer-LR: 2 of 16 final agents diverged during training" in n for n in summary.notes
    )
    diverged = pd.read_csv(out / "diverged_finals.csv").set_index(["suite", "method"])
    assert diverged.loc[("brax", "outer-lr"), ["diverged", "unscored"]].tolist() == [2, 1]


def test_index_html_shows_everything_offline(full):
    summary, out = full
    page = (out / "index.html").read_text()
    for fig in summary.figures:
        assert f"src='figures/{fig.name}'" in page
    assert not re.search(r"(src|href)=['\"]https?:", page) and "<script" not in page
    assert "normalised to task min/max over all agents" in page or "min/max final return" in page
    assert "<table" in page and "Jumanji" not in page
    assert "Final agents per task and method" in page and "task_finals.csv" in page


def test_index_html_is_well_formed_and_shows_figures_before_folded_tables(full):
    summary, out = full
    page = _Page()
    page.feed((out / "index.html").read_text())
    page.close()
    assert not page.errors and page.stack == [], (page.errors, page.stack)
    ids = [i for i, _ in page.sections]
    assert ids[:3] == ["aggregate-performance", "reproducibility-card", "normalisation-bounds"]
    assert len(ids) == len(set(ids)) == 9
    for sid, kinds in page.sections:
        shown = [k.split("-")[0] for k in kinds]
        assert shown == sorted(shown, key=lambda k: k != "figure"), (
            sid,
            kinds,
        )  # every figure before any table
    assert page.tables_outside_details == 0
    # the card's checklist is the only table shown unfolded
    assert [sid for sid, kinds in page.sections if "details-open" in kinds] == [
        "reproducibility-card"
    ]
    assert len(page.images) == len(summary.figures)
    for img in page.images:
        src = img["src"]
        assert not re.match(r"^([a-z]+:|/)", src) and (out / src).is_file(), src
        assert int(img["width"]) > 0 and int(img["height"]) > 0 and img["alt"]


def test_the_card_of_the_report_comes_from_the_tables(full):
    _, out = full
    card = pd.read_csv(out / "reproducibility.csv")
    assert list(card.columns) == ["item", "scope", "value", "source"]
    values = card.set_index(["item", "scope"])["value"]
    assert values[("tasks", "all")].startswith(
        "5 tasks: ant, hopper (brax); breakout, freeway (minatar)"
    )
    assert (
        values[("test seeds", "all")]
        == "8 seeds in 50,000..50,007; disjoint from every tuning seed"
    )
    assert values[("hosts", "all")] == "not recorded"  # no provenance given: nothing is invented
    runs, _, _ = make_dataset(FULL)
    wall = pd.read_csv(out / "wall_time.csv")
    assert wall.groupby("phase")["agents"].sum().to_dict() == runs.groupby("phase").size().to_dict()
    assert wall["agent_seconds"].sum() == pytest.approx(runs["wall_seconds"].sum())


@pytest.mark.integration
@pytest.mark.parametrize(
    "case", ["empty", "baseline_sweep_only", "baseline_finals_only", "single_task_suite"]
)
def test_partial_data_reports_what_is_missing(case, tmp_path):
    if case == "empty":
        runs, evaluations, trials = pd.DataFrame(), pd.DataFrame(), pd.DataFrame()
    elif case == "baseline_sweep_only":
        runs, evaluations, trials = make_dataset(
            Spec(grid_methods=(), final_methods=(), baseline_trials=3)
        )
    elif case == "baseline_finals_only":
        runs, evaluations, trials = make_dataset(
            Spec(grid_methods=(), final_methods=("baseline",), baseline_trials=2, final_seeds=3)
        )
    else:
        runs, evaluations, trials = make_dataset(
            Spec(
                suites={"jumanji": ("snake",)},
                baseline_trials=2,
                final_seeds=3,
                sigmas=(1.0, 1.5),
                nesterov_sigmas=(0.5,),
                nesterov_mus=(0.1, 0.5),
                bias_alphas=(0.1,),
                bias_mus=(0.0,),
            )
        )
    summary = write_report(runs, evaluations, trials, tmp_path, reps=50)
    _no_errors(summary)
    assert summary.missing
    assert (tmp_path / "index.html").exists() and (tmp_path / "metrics.csv").exists()
    page = (tmp_path / "index.html").read_text()
    for message in summary.missing:
        assert message.replace("'", "&#x27;") in page
    if case == "empty":
        assert summary.figures == () and "no runs at all: the database is empty" in summary.missing
    if (
        case == "baseline_sweep_only"
    ):  # 3 trials per task: a history, but no importance chart (20 needed)
        assert {p.name for p in summary.figures} == {
            "baseline_sweep_brax.png",
            "baseline_sweep_minatar.png",
            *(f"baseline_history_{t}.png" for t in ("ant", "hopper", "breakout", "freeway")),
        }
        assert any("no Outer-LR grid runs yet" in m for m in summary.missing)
        assert any(
            m.startswith("ant: 3 completed baseline trials") and "at least 20 needed" in m
            for m in summary.missing
        )
        assert "ant: no hyperparameter importance chart: 3 completed baseline trials" in page
        # the suites are present without finals: that is missing; Jumanji was never run: it is not
        assert "Brax: no final agents for any method yet" in summary.missing
        assert "no suite has final agents: no aggregate metrics" in summary.missing
        assert not any("Jumanji" in m for m in summary.missing)
    if case == "baseline_finals_only":
        assert any("no outer-method final agents" in m for m in summary.missing)
        assert (tmp_path / "figures" / "aggregates.png").exists()
    if case == "single_task_suite":
        assert any("single task" in n for n in summary.notes)
        assert (tmp_path / "figures" / "probability_of_improvement.png").exists()


def test_failed_trials_skipped_are_noted_per_study():
    from analysis.report import _failed_trial_notes

    trials = pd.DataFrame(
        {
            "study_name": ["ant/baseline"] * 3 + ["ant/outer-lr"],
            "number": [0, 1, 2, 0],
            "value": [1.0, None, None, 2.0],
            "state": ["COMPLETE", "FAIL", "FAIL", "COMPLETE"],
        }
    )
    assert _failed_trial_notes(trials) == [
        "ant/baseline: 2 failed trials skipped (targets count completed trials)"
    ]


def test_the_per_task_table_covers_every_task_with_raw_and_normalised_intervals(full):
    summary, out = full
    table = pd.read_csv(out / "task_finals.csv")
    assert list(table.columns) == [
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
    ]
    assert (out / "task_finals.csv") in summary.tables and (
        out / "task_finals.md"
    ) in summary.tables
    pairs = table[["task", "method"]].drop_duplicates()
    assert sorted(pairs["task"].unique()) == [
        "ant",
        "breakout",
        "cartpole",
        "freeway",
        "hopper",
    ]  # sanity's too
    assert (
        len(pairs) == 5 * 4 and len(table) == 5 * 4 * 4
    )  # (raw, normalised) x (iqm, mean) per pair
    assert table["agents"].eq(8).all()
    assert (
        (table["lower"] <= table["point"] + 1e-9) & (table["point"] <= table["upper"] + 1e-9)
    ).all()
    assert (table["upper"] > table["lower"]).all()  # 8 agents that differ: real intervals
    # against a hand computation: IQM of 8 = mean of the middle 4; the unscored ant agent counts as the min
    runs, _, _ = make_dataset(FULL)
    bounds = pd.read_csv(out / "bounds.csv").set_index("task")
    idx = runs.index[
        (runs["phase"] == "final") & (runs["task"] == "ant") & (runs["method"] == "outer-lr")
    ]
    runs.loc[idx[0], "final_return"] = None  # as the fixture
    for task, method in (("cartpole", "baseline"), ("ant", "outer-lr")):
        values = runs[
            (runs["phase"] == "final") & (runs["task"] == task) & (runs["method"] == method)
        ]["final_return"]
        values = values.fillna(bounds.at[task, "min"]).sort_values().to_numpy()
        got = table[(table["task"] == task) & (table["method"] == method)].set_index(
            ["scale", "metric"]
        )["point"]
        assert got[("raw", "iqm")] == pytest.approx(values[2:6].mean())
        assert got[("raw", "mean")] == pytest.approx(values.mean())
        lo, hi = bounds.at[task, "min"], bounds.at[task, "max"]
        assert got[("normalised", "mean")] == pytest.approx((values.mean() - lo) / (hi - lo))
    ant = table[(table["task"] == "ant") & (table["method"] == "outer-lr")]
    assert ant["unscored"].eq(1).all()
    # the normalised aggregates of a one-task suite are its task's normalised row: check via metrics.csv
    metrics = pd.read_csv(out / "metrics.csv")
    assert "sanity" not in set(metrics["suite"])
    md = (out / "task_finals.md").read_text()
    assert "### Sanity check (CartPole)" in md and "| cartpole | PPO (baseline) | 8 |" in md
    assert "8 (1 unscored)" in md


@pytest.mark.integration
def test_a_sanity_only_storage_reports_its_finals_and_nothing_missing_of_absent_suites(tmp_path):
    runs, evaluations, trials = make_dataset(
        Spec(suites={"sanity": ("cartpole",)}, baseline_trials=20, final_seeds=4)
    )
    summary = write_report(runs, evaluations, trials, tmp_path, reps=50)
    _no_errors(summary)
    assert (
        summary.missing == ()
    )  # no Brax / Jumanji / MinAtar lines, no "no suite has final agents"
    assert (tmp_path / "figures" / "task_finals_sanity.png").read_bytes().startswith(PNG)
    assert not (tmp_path / "figures" / "aggregates.png").exists()
    table = pd.read_csv(tmp_path / "task_finals.csv")
    assert set(table["task"]) == {"cartpole"} and table["method"].nunique() == 4
    # a one-task report has the probability of improvement too: per task, each outer method
    poi = pd.read_csv(tmp_path / "task_improvement.csv")
    assert set(poi["task"]) == {"cartpole"} and len(poi) == 3
    assert poi["point"].between(0, 1).all() and (poi["lower"] <= poi["upper"]).all()
    assert "Probability of improvement per task" in (tmp_path / "index.html").read_text()
    page = _Page()
    page.feed((tmp_path / "index.html").read_text())
    page.close()
    assert not page.errors
    # with no aggregated suite the per-task table is the result: shown unfolded, with a word on why
    assert "details-open" in dict(page.sections)["aggregate-performance"]
    assert "No run of an aggregated suite" in (tmp_path / "index.html").read_text()


@pytest.mark.integration
def test_finals_bounds_normalise_over_the_final_agents_only(tmp_path):
    runs, evaluations, trials = make_dataset(
        Spec(suites={"minatar": ("breakout", "freeway")}, baseline_trials=3, final_seeds=4)
    )
    summary = write_report(
        runs, evaluations, trials, tmp_path / "finals", reps=50, finals_bounds=True
    )
    _no_errors(summary)
    bounds = pd.read_csv(tmp_path / "finals" / "bounds.csv").set_index("task")
    finals = runs[runs["phase"] == "final"]
    for task in ("breakout", "freeway"):
        ids = finals.loc[finals["task"] == task, "id"]
        values = pd.concat(
            [
                finals.loc[finals["task"] == task, "final_return"],
                evaluations.loc[evaluations["run_id"].isin(ids), "mean_return"],
            ]
        ).dropna()
        assert bounds.at[task, "source"] == "finals"
        assert (bounds.at[task, "min"], bounds.at[task, "max"]) == pytest.approx(
            (values.min(), values.max())
        )
    default = write_report(runs, evaluations, trials, tmp_path / "data", reps=50)
    a, b = (
        pd.read_csv(tmp_path / d / "metrics.csv").set_index(["suite", "method", "metric"])["point"]
        for d in ("finals", "data")
    )
    assert not a.round(6).equals(b.round(6))  # the sweep agents widen the default bounds
    assert "marl-eval" in (tmp_path / "finals" / "index.html").read_text() and default.figures


@pytest.mark.integration
def test_opt_in_methods_with_runs_join_the_comparisons(tmp_path):
    """Outer-Adam's grid and finals (every task) join the aggregates, the probability of improvement,
    the sensitivity figures and the optimal-point table; Outer-RMSProp's finals on one task only are
    named and left out of the aggregates."""
    runs, evaluations, trials = make_dataset(Spec())
    base = runs[(runs["phase"] == "final") & (runs["method"] == "baseline")]
    extra, next_id = [], int(runs["id"].max()) + 1
    for (task, suite), group in base.groupby(["task", "suite"]):  # noqa: B007
        template = group.iloc[0].to_dict()
        for lr in (1e-3, 5e-3):
            for b1 in (0.1, 0.9):
                for k in range(4):
                    extra.append(
                        {
                            **template,
                            "id": next_id,
                            "method": "outer-adam",
                            "phase": "sweep",
                            "study_name": f"{task}/outer-adam",
                            "seed": 20000 + k,
                            "hyperparameters": {
                                **template["hyperparameters"],
                                "adam_lr": lr,
                                "adam_b1": b1,
                            },
                            "final_return": float(group["final_return"].mean()) * (1 + lr * 10 * b1)
                            + k,
                        }
                    )
                    next_id += 1
        for i, row in enumerate(group.itertuples()):  # noqa: B007
            extra.append(
                {
                    **template,
                    "id": next_id,
                    "method": "outer-adam",
                    "seed": row.seed,
                    "hyperparameters": {
                        **template["hyperparameters"],
                        "adam_lr": 5e-3,
                        "adam_b1": 0.9,
                    },
                    "final_return": float(row.final_return) + 1.0,
                }
            )
            next_id += 1
            if task == "ant":
                extra.append(
                    {
                        **template,
                        "id": next_id,
                        "method": "outer-rmsprop",
                        "seed": row.seed,
                        "final_return": float(row.final_return),
                    }
                )
                next_id += 1
    runs = pd.concat([runs, pd.DataFrame(extra)], ignore_index=True)
    summary = write_report(runs, evaluations, trials, tmp_path, reps=50, seed=0)
    _no_errors(summary)
    figures = {p.name for p in summary.figures}
    assert {
        "sensitivity_outer-adam.png",
        "sensitivity_outer-adam_brax.png",
        "sensitivity_outer-adam_minatar.png",
        "sensitivity_outer-adam_brax_raw.png",
    } <= figures
    assert not any("rmsprop" in name for name in figures)
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    poi = metrics[metrics["metric"] == "probability_of_improvement"]
    for suite in ("brax", "minatar"):
        assert sorted(poi[poi["suite"] == suite]["method"]) == sorted(
            ["outer-lr", "outer-nesterov", "biased-init", "outer-adam"]
        )
    iqm = metrics[metrics["metric"] == "iqm"]
    assert set(iqm["method"]) == {
        "baseline",
        "outer-lr",
        "outer-nesterov",
        "biased-init",
        "outer-adam",
    }
    optimal = pd.read_csv(tmp_path / "outer_hyperparameters.csv")
    adam = optimal[optimal["method"] == "outer-adam"]
    assert len(adam) == 4 and set(adam["adam_lr"]) == {5e-3} and set(adam["adam_b1"]) == {0.9}
    assert (
        "Brax: Outer-RMSProp has fewer than 8 final agents on hopper (of the 2 tasks compared); it is not in "
        "the Brax aggregates" in summary.missing
    )
    assert "no Outer-RMSProp grid runs yet: no Outer-RMSProp sensitivity plots" in summary.missing


@pytest.mark.integration
def test_text_from_the_storage_is_written_safely_into_every_report_file(tmp_path):
    """A ``<script>`` and terminal escape sequences in a task, a method and a hyperparameter value
    (a storage written by hand, or an older import): no report file holds the tag or a raw control
    character (the markdown and CSV files strip tags; index.html escapes them)."""
    runs, evaluations, trials = make_dataset(
        Spec(suites={"sanity": ("cartpole",)}, baseline_trials=20, final_seeds=4)
    )
    evil = "<script>alert(1)</script>\x1b[31m\x07"
    runs["hyperparameters"] = [{**hp, "adv_norm": "batch" + evil} for hp in runs["hyperparameters"]]
    first = runs.index[runs["phase"] == "final"][0]
    runs.loc[first, ["task", "method"]] = ["cartpole" + evil, "baseline" + evil]
    write_report(runs, evaluations, trials, tmp_path, reps=50)
    files = [p for p in tmp_path.iterdir() if p.suffix in (".csv", ".md", ".html")]
    assert {
        "reproducibility_tasks.md",
        "reproducibility_tasks.csv",
        "base_hyperparameters.csv",
        "index.html",
    } <= {p.name for p in files}
    assert "batch" in (tmp_path / "base_hyperparameters.csv").read_text()
    for path in files:
        text = path.read_text()
        assert not re.search(r"[\x00-\x09\x0b-\x1f\x7f-\x9f]", text), path.name
        assert "<script" not in text.lower(), path.name


DANGEROUS_LINKS = ("javascript:alert(1)", "data:text/html,<b>x</b>", "VBScript:msgbox(1)")
FORMULAS = ('=HYPERLINK("http://x.test","y")', "+cmd|'/c calc'!A0", "@SUM(1+1)", "-2+3")


@pytest.mark.integration
def test_links_and_formulas_from_the_storage_are_dead_in_every_report_file(tmp_path):
    """A task, a method and a hyperparameter value holding a markdown link to a ``javascript:``,
    ``data:`` or ``vbscript:`` address, and spreadsheet formulas: no markdown file holds a link,
    no href or src of index.html has such a scheme, and every CSV text cell that a spreadsheet
    would run starts with ``'`` (numbers stay numbers)."""
    import csv

    runs, evaluations, trials = make_dataset(
        Spec(suites={"sanity": ("cartpole",)}, baseline_trials=20, final_seeds=4)
    )
    links = " ".join(
        f"[x{i}]({url}) <{url}>\n[r{i}]: {url}" for i, url in enumerate(DANGEROUS_LINKS)
    )
    hps = list(runs["hyperparameters"])
    runs["hyperparameters"] = [
        {**hp, "adv_norm": (FORMULAS[i % len(FORMULAS)] if i % 2 else links)}
        for i, hp in enumerate(hps)
    ]
    first = runs.index[runs["phase"] == "final"][0]
    runs.loc[first, ["task", "method"]] = [FORMULAS[0], links]
    write_report(runs, evaluations, trials, tmp_path, reps=50)
    files = [p for p in tmp_path.iterdir() if p.suffix in (".csv", ".md", ".html")]
    scheme = re.compile(r"^\s*(javascript|data|vbscript):", re.IGNORECASE)
    formulas = shown = 0
    for path in files:
        text = path.read_text()
        if path.suffix == ".md":
            assert not re.search(r"\]\s*[(:]", text), (path.name, text)
            shown += "]\\(javascript:alert(1))" in text  # as text
        elif path.suffix == ".html":
            targets = re.findall(r"""(?:href|src)\s*=\s*['"]([^'"]*)['"]""", text, re.IGNORECASE)
            assert not [t for t in targets if scheme.match(t)], path.name
        else:
            for row in csv.reader(path.open(newline="")):
                for value in row:
                    if value.startswith(("=", "+", "@", "\t", "\r")):
                        raise AssertionError(f"{path.name}: a formula cell {value!r}")
                    if value.startswith("-"):
                        float(value)  # a number, as it was
                    formulas += value.startswith("'") and value[1:] in FORMULAS
    assert (
        shown >= 1 and formulas >= 1
    )  # the links and formulas reached the files, each made harmless
    assert "'=HYPERLINK(" in (tmp_path / "reproducibility_tasks.csv").read_text()  # the task
