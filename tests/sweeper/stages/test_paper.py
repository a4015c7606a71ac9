"""``sweeper final --hparams paper``: finals at the paper's published rows, in studies of their own
(``{task}/{method}@paper``), with the tuned finals' machinery (seeds, leases, resumption, ``--json``,
the Python API, pricing) and a report that shows one kind of finals and names its bounds. Trains
with the instant fake trainer at the smoke preset.

``paper``: a storage with paper-row finals of hopper (3 seeds per method). ``mixed``: a storage with
tuned finals of breakout (3 baseline trials, 4 baseline final seeds) and paper-row finals of
breakout (3 seeds per method) beside them."""

import json

import optuna
import pandas as pd
import pytest

import db
from studies import paper_finals as PF
from studies import reference
from studies import search_space as S
from tests.sweeper.conftest import invoke, with_sets

pytestmark = pytest.mark.xdist_group("paper-finals")

SMOKE = ("--preset", "smoke", "--quiet")


def _fake(mp):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train

    for name, f in (("train", fake_train), ("capacity", fake_capacity), ("prepare", fake_prepare)):
        mp.setattr(runner, name, f)


@pytest.fixture
def fake(monkeypatch):
    _fake(monkeypatch)


def doc_of(output: str) -> dict:
    """The JSON document at the end of a command's output (its stderr lines come first)."""
    lines = output.splitlines()
    return json.loads("\n".join(lines[lines.index("{") :]))


def runs(url, **kw):
    with db.ResultsDB.open(url, create=False) as r:
        return r.runs_frame(**kw)


def final(url, *args):
    return invoke("final", "--hparams", "paper", "--storage", url, *args)


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('paper') / 'sweeps.db'}"
    with pytest.MonkeyPatch.context() as mp:
        _fake(mp)
        code, out = final(url, "--task", "hopper", "--seeds", "3", *SMOKE, "--json")
    assert code == 0, out
    return url, doc_of(out)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('mixed') / 'sweeps.db'}"
    steps = [
        with_sets("baseline", "--task", "breakout", "--trials", "3", "--storage", url, *SMOKE),
        [
            "final",
            "--task",
            "breakout",
            "--method",
            "baseline",
            "--trials",
            "3",
            "--seeds",
            "4",
            "--storage",
            url,
            "--quiet",
        ],
        [
            "final",
            "--task",
            "breakout",
            "--hparams",
            "paper",
            "--seeds",
            "3",
            "--storage",
            url,
            *SMOKE,
        ],
    ]
    with pytest.MonkeyPatch.context() as mp:
        _fake(mp)
        for args in steps:
            code, out = invoke(*args)
            assert code == 0, (args, out)
    return url


def test_seeds_studies_and_configuration_are_the_paper_rows(paper):
    from sweeper.commands.train import plan_train

    url, doc = paper
    df = runs(url, phase="final")
    assert len(df) == 3 * 4 and set(df["phase"]) == {"final"}
    for method in reference.METHODS:
        rows = df[df["method"] == method]
        assert set(rows["study_name"]) == {f"hopper/{method}@paper"}
        assert sorted(rows["seed"]) == [S.FINAL_SEED_START + i for i in range(3)]
        want = plan_train(
            "hopper", method, "smoke", hparams="paper", record=False
        ).cfg.hyperparameters()
        assert all(hp == want for hp in rows["hyperparameters"]), method
        paper_values = reference.paper_hparams("hopper", method)
        assert {k: rows["hyperparameters"].iloc[0][k] for k in paper_values} == pytest.approx(
            paper_values
        )
        study = optuna.load_study(study_name=f"hopper/{method}@paper", storage=url)
        assert study.user_attrs["kind"] == "paper" and study.user_attrs["preset"] == "smoke"
        assert study.user_attrs["final_config"]["hyperparameters"] == want and not study.trials
    assert doc["hparams"] == "paper" and doc["seeds"] == [S.FINAL_SEED_START + i for i in range(3)]
    assert list(doc["tasks"]) == ["hopper"] and doc["methods"] == doc["tasks"]["hopper"]
    assert {m: (r["study"], r["added"], r["stored"]) for m, r in doc["methods"].items()} == {
        m: (f"hopper/{m}@paper", 3, 3) for m in reference.METHODS
    }
    from sweeper.commands.status import study_rows

    rows, _ = study_rows(url)
    assert {r["study"]: r["finals"] for r in rows} == {
        f"hopper/{m}@paper": 3 for m in reference.METHODS
    }


@pytest.mark.integration
def test_a_second_command_adds_nothing_and_more_seeds_only_the_difference(paper, tmp_path, fake):
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert final(url, "--task", "maze", "--method", "outer-lr", "--seeds", "2", *SMOKE)[0] == 0
    code, out = final(
        url, "--task", "maze", "--method", "outer-lr", "--seeds", "2", *SMOKE, "--json"
    )
    assert code == 0, out
    assert doc_of(out)["methods"]["outer-lr"] == {
        **doc_of(out)["methods"]["outer-lr"],
        "added": 0,
        "stored": 2,
    }
    code, out = final(
        url, "--task", "maze", "--method", "outer-lr", "--seeds", "5", *SMOKE, "--json"
    )
    assert code == 0 and doc_of(out)["methods"]["outer-lr"]["added"] == 3
    assert sorted(runs(url)["seed"]) == [S.FINAL_SEED_START + i for i in range(5)]
    # the study records its preset: a top-up at another budget is refused
    code, msg = final(
        url,
        "--task",
        "maze",
        "--method",
        "outer-lr",
        "--seeds",
        "6",
        "--preset",
        "quick",
        "--quiet",
    )
    assert code == 2 and "preset" in msg and "\n" not in msg.strip() and len(runs(url)) == 5


@pytest.mark.integration
def test_a_suite_trains_every_task_in_one_command_and_the_api_does_the_same(tmp_path, fake):
    import sweeper.api as sw

    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = final(
        url, "--task", "jumanji", "--method", "biased-init", "--seeds", "2", *SMOKE, "--json"
    )
    assert code == 0, out
    doc = doc_of(out)
    assert list(doc["tasks"]) == list(PF.tasks_of("jumanji")) and "methods" not in doc
    df = runs(url)
    assert sorted(set(df["study_name"])) == sorted(
        f"{t}/biased-init@paper" for t in PF.tasks_of("jumanji")
    )
    assert df.groupby("task").size().to_dict() == {t: 2 for t in PF.tasks_of("jumanji")}
    again = sw.final(
        "jumanji", method="biased-init", seeds=2, preset="smoke", storage=url, hparams="paper"
    )
    assert all(
        r["biased-init"]["added"] == 0 and r["biased-init"]["stored"] == 2
        for r in again["tasks"].values()
    )
    with pytest.raises(sw.ArgumentError, match="preset=None"):
        sw.final("maze", method="outer-lr", seeds=2, storage=url, hparams="paper")
    with pytest.raises(sw.ArgumentError, match="--trials"):
        sw.final("maze", seeds=2, trials=3, preset="smoke", storage=url, hparams="paper")


@pytest.mark.parametrize(
    "args, words",
    [
        (("--task", "cartpole"), "no row for it"),
        (("--task", "pong"), "allowed: a paper task"),
        (("--task", "hopper", "--method", "outer-adam"), "publishes no row"),
        (("--task", "hopper", "--method", "coopt-outer-lr"), "publishes no row"),
        (("--task", "hopper", "--trials", "3"), "--trials 3 is not allowed with --hparams paper"),
        (("--task", "hopper", "--allow-partial"), "--allow-partial is not allowed"),
        (("--task", "hopper", "--seeds", "0"), "--seeds 0"),
        (("--task", "hopper", "--preset", "huge"), "huge"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, args, words):
    path = tmp_path / "never.db"
    code, msg = final(f"sqlite:///{path}", *args)
    assert code == 2 and words in msg and len(msg.strip().splitlines()) == 1, msg
    assert not path.exists()


def test_a_suite_without_hparams_paper_and_an_unknown_hparams_are_refused(tmp_path):
    path = tmp_path / "never.db"
    for args, words in (
        (("--task", "brax"), "only --hparams paper"),
        (("--task", "hopper", "--hparams", "best"), "--hparams 'best' is not allowed"),
    ):
        code, msg = invoke("final", "--storage", f"sqlite:///{path}", *args)
        assert code == 2 and words in msg and len(msg.strip().splitlines()) == 1, msg
    assert not path.exists()


def test_paper_finals_never_mix_with_the_tuned_ones(mixed, fake):
    df = runs(mixed, phase="final")
    tuned, paper = (
        df[df["study_name"] == "breakout/baseline"],
        df[df["study_name"] == "breakout/baseline@paper"],
    )
    assert (
        len(tuned) == 4 and len(paper) == 3 and set(tuned["seed"]) > set(paper["seed"])
    )  # the same seeds
    assert tuned["hyperparameters"].iloc[0] != paper["hyperparameters"].iloc[0]
    # each command's summary counts its own kind only
    code, out = invoke(
        "final",
        "--task",
        "breakout",
        "--method",
        "baseline",
        "--trials",
        "3",
        "--seeds",
        "4",
        "--storage",
        mixed,
        "--quiet",
        "--json",
    )
    assert code == 0 and doc_of(out)["methods"]["baseline"] == {
        **doc_of(out)["methods"]["baseline"],
        "added": 0,
        "stored": 4,
    }
    code, out = final(
        mixed, "--task", "breakout", "--method", "baseline", "--seeds", "3", *SMOKE, "--json"
    )
    assert code == 0 and doc_of(out)["methods"]["baseline"]["stored"] == 3


@pytest.mark.integration
def test_the_report_shows_one_kind_and_says_which(mixed, tmp_path):
    code, out = invoke(
        "report", "--storage", mixed, "--out", str(tmp_path / "auto"), "--reps", "20", "--json"
    )
    assert code == 0, out
    auto = doc_of(out)
    assert auto["finals"] == "tuned"
    assert any(
        "paper-row finals (12 agents of breakout)" in n and "--finals paper" in n
        for n in auto["notes"]
    )
    table = pd.read_csv(tmp_path / "auto" / "task_finals.csv")
    assert set(table["method"]) == {"baseline"} and set(table["agents"]) == {4}
    code, out = invoke(
        "report",
        "--storage",
        mixed,
        "--out",
        str(tmp_path / "paper"),
        "--reps",
        "20",
        "--finals",
        "paper",
        "--json",
    )
    assert code == 0, out
    doc = doc_of(out)
    assert doc["finals"] == "paper" and any(
        "tuned finals (4 agents of breakout)" in n for n in doc["notes"]
    )
    table = pd.read_csv(tmp_path / "paper" / "task_finals.csv")
    assert set(table["method"]) == set(reference.METHODS) and set(table["agents"]) == {3}
    page = (tmp_path / "paper" / "index.html").read_text()
    assert "Final agents: paper-row finals" in page
    # breakout has sweep agents here: its own observed bounds, not the paper's
    assert (
        pd.read_csv(tmp_path / "paper" / "bounds.csv").set_index("task").at["breakout", "source"]
        == "observed"
    )
    code, msg = invoke(
        "report", "--storage", mixed, "--out", str(tmp_path / "x"), "--finals", "both"
    )
    assert code == 2 and "auto | tuned | paper" in msg and len(msg.strip().splitlines()) == 1


@pytest.mark.integration
def test_a_storage_of_paper_rows_alone_is_normalised_by_the_paper_bounds_and_says_so(
    paper, tmp_path
):
    url, _ = paper
    code, out = invoke("report", "--storage", url, "--out", str(tmp_path), "--reps", "20", "--json")
    assert code == 0, out
    doc = doc_of(out)
    assert doc["finals"] == "paper"
    names = {p.rsplit("/", 1)[1] for p in doc["figures"]}
    assert {"aggregates.png", "probability_of_improvement.png", "task_finals_brax.png"} <= names
    bounds = pd.read_csv(tmp_path / "bounds.csv").set_index("task")
    assert bounds.at["hopper", "source"] == "reference"
    assert (
        bounds.at["hopper", "min"],
        bounds.at["hopper", "max"],
    ) == reference.NORMALISATION_BOUNDS["hopper"]
    text = (tmp_path / "bounds.md").read_text()
    assert (
        "no sweep agents" in text and "Minimum and maximum returns used for normalization" in text
    )
    page = (tmp_path / "index.html").read_text()
    assert "paper-row finals" in page and "NORMALISATION_BOUNDS" in page
    metrics = pd.read_csv(tmp_path / "metrics.csv")
    assert {"median", "iqm", "mean", "optimality_gap", "probability_of_improvement"} <= set(
        metrics["metric"]
    )
    hopper = runs(url)
    lo, hi = reference.NORMALISATION_BOUNDS["hopper"]
    mean = metrics[(metrics["method"] == "baseline") & (metrics["metric"] == "mean")][
        "point"
    ].item()
    got = hopper[hopper["method"] == "baseline"]["final_return"]
    assert mean == pytest.approx(((got - lo) / (hi - lo)).mean())


@pytest.mark.integration
def test_export_and_import_keep_the_paper_studies_and_marl_eval_exports_one_kind(mixed, tmp_path):
    out = tmp_path / "shared.db"
    assert invoke("export", str(out), "--storage", mixed)[0] == 0
    other = f"sqlite:///{tmp_path / 'other.db'}"
    assert invoke("import", str(out), "--storage", other)[0] == 0
    assert invoke("import", str(out), "--storage", other)[0] == 0  # twice adds nothing
    a, b = runs(mixed, phase="final"), runs(other, phase="final")
    assert sorted(zip(a["study_name"], a["seed"])) == sorted(zip(b["study_name"], b["seed"]))
    for kind, agents in (("paper", 12), ("tuned", 4)):
        path = tmp_path / f"{kind}.json"
        code, msg = invoke(
            "export",
            str(path),
            "--format",
            "marl-eval",
            "--finals",
            kind,
            "--storage",
            mixed,
            "--json",
        )
        assert code == 0 and doc_of(msg)["final_agents"] == agents, msg
    code, msg = invoke(
        "export", str(tmp_path / "auto.json"), "--format", "marl-eval", "--storage", mixed, "--json"
    )
    assert (
        code == 0 and doc_of(msg)["final_agents"] == 4
    )  # auto: the tuned ones, and a note on the others
    assert any("paper-row finals" in n for n in doc_of(msg)["notes"])
    code, msg = invoke("export", str(tmp_path / "x.db"), "--finals", "paper", "--storage", mixed)
    assert code == 2 and "--format marl-eval" in msg


@pytest.mark.integration
def test_a_plain_optuna_study_under_a_paper_name_is_refused_on_import(tmp_path):
    from sweeper.state import merge

    src = optuna.create_study(
        study_name="hopper/baseline@paper",
        direction="maximize",
        storage=f"sqlite:///{tmp_path / 'src.db'}",
    )
    src.add_trial(optuna.trial.create_trial(value=1.0))
    dst = optuna.storages.RDBStorage(f"sqlite:///{tmp_path / 'dst.db'}")
    assert merge.plan(src, dst).action == "conflict"


def test_final_without_preset_prices_the_paper_rows_first(monkeypatch, tmp_path, fake):
    from sweeper.commands import budget
    from sweeper.execution.calibrations import Calibration

    seen = []

    def calibration(task, sets, **kw):
        seen.append((task, dict(sets)))
        return Calibration(
            task,
            "host",
            "cpu x1",
            compile_seconds=20.0,
            train_rate=10_000.0,
            episode_cost=0.01,
            agents=4,
            timesteps=4096,
        )

    monkeypatch.setattr(budget, "calibration_for", calibration)
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, msg = final(url, "--task", "brax", "--seeds", "64", "--quiet")  # the paper budget: weeks
    assert (
        code == 2
        and "--yes" in msg
        and "preset paper" in msg
        and len(msg.strip().splitlines()) == 1
    ), msg
    assert seen[0] == (
        "ant",
        {
            k: reference.PAPER_BASE["ant"][k]
            for k in ("num_envs", "rollout_length", "num_epochs", "num_minibatches")
        },
    )
    assert (
        len(seen) == 1 and "at least (1 of 6 tasks priced)" in msg
    )  # the first task passes the hour alone
    assert not (tmp_path / "s.db").exists()  # refused: nothing stored, no file made


def test_plan_prices_the_paper_rows_per_task(cli, monkeypatch, tmp_path):
    from sweeper.cost import calibration as C
    from sweeper.execution import calibrations as store

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    row = {
        "device": "cpu x1",
        "compile_seconds": 20.0,
        "train_rate": 10_000.0,
        "episode_cost": 0.01,
        "agents": 4,
        "timesteps": 4096,
        "agent_bytes": 10 * 2**20,
        "budget_bytes": 20 * 2**20,
        "budget": "test",
        "low_compile_seconds": 12.0,
        "low_train_rate": 6_000.0,
    }
    shapes = ("num_envs", "rollout_length", "num_epochs", "num_minibatches")
    path = store.cache_file()
    path.parent.mkdir(parents=True)
    path.write_text(
        json.dumps(
            {
                store.key_of(t, {k: reference.PAPER_BASE[t][k] for k in shapes}): row
                for t in PF.tasks_of("jumanji")
            }
        )
    )
    monkeypatch.setattr(
        C, "_measure", lambda task, sets: pytest.fail("the cached calibration was not used")
    )
    code, out = cli(
        "plan",
        "--task",
        "maze",
        "--hparams",
        "paper",
        "--preset",
        "paper",
        "--seeds",
        "8",
        "--workers",
        "1",
        "--json",
    )
    assert code == 0, out
    doc = doc_of(out)
    stage = doc["tasks"]["maze"]["stages"][0]
    assert (
        doc["agents"] == stage["agents"] == 4 * 8 and stage["jobs"] == 8 and stage["programs"] == 1
    )
    assert stage["env_steps"] == 32 * 10_000_000 and doc["methods"] == list(reference.METHODS)
    code, out = cli(
        "plan", "--task", "jumanji", "--hparams", "paper", "--method", "outer-lr", "--json"
    )
    assert code == 0, out
    doc = doc_of(out)
    assert (
        list(doc["tasks"]) == list(PF.tasks_of("jumanji")) and doc["agents"] == 4 * 64
    )  # --seeds: final's 64
    assert doc["wall_seconds"] > sum(q["stages"][0]["wall_seconds"] for q in doc["tasks"].values())
    for args in (
        ["--task", "cartpole"],
        ["--task", "maze", "--trials", "3"],
        ["--task", "maze", "--with", "outer-adam"],
        ["--task", "maze", "--method", "outer-adam"],
    ):
        code, msg = cli("plan", "--hparams", "paper", *args)
        assert code == 2 and len(msg.strip().splitlines()) == 1, (args, msg)
    code, msg = cli("plan", "--task", "maze", "--method", "outer-lr")
    assert code == 2 and "--hparams paper" in msg


def test_concurrent_commands_and_workers_train_each_task_and_seed_once(postgres):
    from tests.sweeper.workers import finish, rows, spawn

    pg = postgres.create_database()
    args = [
        "final",
        "--task",
        "jumanji",
        "--hparams",
        "paper",
        "--method",
        "outer-lr",
        "--seeds",
        "6",
        *SMOKE,
        "--storage",
        pg,
    ]
    results = finish(
        [
            spawn(*args, FAKE_TRAIN_SECONDS=0.3),
            spawn(*args, "--workers", "2", FAKE_TRAIN_SECONDS=0.3),
        ]
    )
    assert all(code == 0 for code, _ in results), results
    df = rows(pg, phase="final")
    assert len(df) == 4 * 6 and not df.duplicated(["study_name", "seed"]).any()
    assert df.groupby("study_name")["seed"].apply(sorted).to_dict() == {
        f"{t}/outer-lr@paper": [S.FINAL_SEED_START + i for i in range(6)]
        for t in PF.tasks_of("jumanji")
    }
    assert (
        df["hyperparameters"].map(json.dumps).groupby(df["task"]).nunique().max() == 1
    )  # one configuration each
