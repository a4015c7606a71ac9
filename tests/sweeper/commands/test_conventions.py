"""CLI conventions (issue 25, items 1 and 2): ``--version``, typer's shell completion, data on
stdout and diagnostics on stderr, ``--json`` on every command that reports, tables that keep
their key whole at 80 columns, and no silent weeks: without ``--preset`` a run priced over an hour
asks on a terminal and is refused off one unless ``--yes``.

The sweeps here train with the instant fake trainer; the calibration that prices them is a cached
row written by the test (``_seed_calibration``), never a measurement."""

import subprocess
import sys
from importlib import metadata

import pytest

from tests.sweeper.conftest import invoke


def test_version_names_the_package_and_its_engines():
    code, out = invoke("--version")
    assert code == 0
    assert out.startswith(
        f"sweeper {metadata.version('outer-ppo-sweeper')} (jax {metadata.version('jax')}, "
        f"optuna {metadata.version('optuna')}"
    )


@pytest.mark.integration
def test_shell_completion_script_is_offered():
    import os

    # typer detects the shell from the parent process (sh under CI, which it refuses): name bash
    env = {**os.environ, "SHELL": "/bin/bash", "_TYPER_COMPLETE_TEST_DISABLE_SHELL_DETECTION": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "sweeper.commands.app", "--show-completion", "bash"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert done.returncode == 0 and "complete" in done.stdout and "_completion" in done.stdout, (
        done.stderr
    )


@pytest.mark.integration
def test_status_by_task_and_as_json_on_stdout(tmp_path):
    import json

    from tests.sweeper.conftest import with_sets

    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sweeper.commands.app",
            "status",
            "--storage",
            url,
            "--task",
            "cartpole",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)  # data on stdout, one document
    assert [(r["study"], r["complete"], r["target"]) for r in rows] == [("cartpole/baseline", 2, 2)]
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sweeper.commands.app",
            "status",
            "--storage",
            url,
            "--task",
            "hopper",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0 and json.loads(done.stdout) == []
    code, out = invoke("status", "--storage", url, "--task", "nope")
    assert code == 2 and "unknown task 'nope'" in out


# -- data on stdout, diagnostics on stderr, --json everywhere -----------------------------------

import json  # noqa: E402

import pytest  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from sweeper.commands.app import app  # noqa: E402
from tests.sweeper.conftest import with_sets  # noqa: E402

# tests that use these module fixtures are left out of the fast tier (tests/conftest.py)
WHOLE_RUN_FIXTURES = {"pipeline_run"}


def _run(*args, input=None, columns=80):
    """The CLI in this process with stdout and stderr apart: (exit code, stdout, stderr); a
    UsageError as 2 (``main`` turns it into one line on stderr)."""
    from sweeper.errors import UsageError

    result = CliRunner().invoke(app, list(args), input=input, env={"COLUMNS": str(columns)})
    if isinstance(result.exception, UsageError):
        return 2, result.stdout, str(result.exception)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture
def fake(monkeypatch):
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)
    monkeypatch.setattr(runner, "prepare", fake_prepare)


def test_tasks_table_on_stdout_and_as_json():
    code, out, err = _run("tasks")
    assert code == 0 and err == ""
    assert "CartPole-v1" in out and "humanoidstandup" in out
    code, out, err = _run("tasks", "--json")
    rows = json.loads(out)
    assert code == 0 and err == ""
    assert [r["task"] for r in rows][:2] == ["cartpole", "asterix"] and len(rows) == 15
    maze = next(r for r in rows if r["task"] == "maze")
    assert maze["encoder"] == "maze_channels" and any("degenerate" in n for n in maze["notes"])


def test_train_results_on_stdout_progress_on_stderr_json_and_out_file(fake, tmp_path):
    args = with_sets(
        "train",
        "--task",
        "cartpole",
        "--preset",
        "smoke",
        "--seeds",
        "2",
        "--seed",
        "7",
        "--no-record",
        "--quiet",
    )
    code, out, err = _run(*args)
    assert code == 0, err
    assert "final absolute returns" in out and "mean" in out and "env steps/s" in out
    assert "training 2 agent(s)" in err and "final absolute returns" not in err
    file = tmp_path / "r.json"
    code, out, err = _run(*args, "--json", "--out", str(file))
    assert code == 0, err
    doc = json.loads(out)  # one document, nothing else on stdout
    assert (
        doc["seeds"] == [7, 8] and len(doc["final_returns"]) == 2 and "training 2 agent(s)" in err
    )
    assert json.loads(file.read_text()) == doc
    code, _, err = _run(*args, "--out", str(tmp_path / "no" / "r.json"))
    assert code == 2 and err.startswith("--out ")


@pytest.fixture(scope="module")
def pipeline_run(tmp_path_factory):
    """A quick-preset cartpole pipeline (grids of 8, 4 and 4 points) with the instant trainer:
    (storage URL, its stdout, its stderr)."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_prepare, fake_train

    url = f"sqlite:///{tmp_path_factory.mktemp('conventions') / 's.db'}"
    with pytest.MonkeyPatch.context() as mp:
        for name, f in (
            ("train", fake_train),
            ("capacity", fake_capacity),
            ("prepare", fake_prepare),
        ):
            mp.setattr(runner, name, f)
        code, out, err = _run(
            *with_sets(
                "pipeline",
                "--task",
                "cartpole",
                "--preset",
                "quick",
                "--trials",
                "3",
                "--freeze-at",
                "2",
                "--seeds",
                "2",
                "--storage",
                url,
                "--quiet",
            )
        )
    assert code == 0, err
    return url, out, err


def test_pipeline_ends_with_a_readable_summary_on_stdout(pipeline_run):
    _, out, err = pipeline_run
    lines = out.splitlines()
    assert lines[0].startswith("cartpole: pipeline complete (preset quick, freeze at 2); storage ")
    assert "  cartpole/baseline: 3/3 complete trials, 3 new; best value " in lines[1]
    assert "  cartpole/outer-lr: 8/8 complete points, 8 new; best value " in lines[2]
    assert "  cartpole/biased-init: 4/4 complete points, 4 new; best value " in lines[4]
    assert lines[5] == "  cartpole finals, seeds 1000000..1000001:"
    assert [line.split()[:3] for line in lines[6:]] == [
        [m, "2", "added,"] for m in ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    ]
    assert "{" not in out  # no Python dict
    assert "storage: " in err and "pipeline complete" not in err


@pytest.mark.integration
def test_pipeline_json_says_what_each_stage_did(pipeline_run, fake):
    url, _, _ = pipeline_run
    code, out, err = _run(
        *with_sets(
            "pipeline",
            "--task",
            "cartpole",
            "--preset",
            "quick",
            "--trials",
            "3",
            "--freeze-at",
            "2",
            "--seeds",
            "3",
            "--storage",
            url,
            "--quiet",
            "--json",
        )
    )
    assert code == 0, err
    doc = json.loads(out)
    stages = doc["stages"]
    assert list(stages) == ["baseline", "outer-lr", "outer-nesterov", "biased-init", "finals"]
    assert (
        stages["baseline"]["complete"],
        stages["baseline"]["target"],
        stages["baseline"]["new"],
    ) == (3, 3, 0)
    assert stages["outer-nesterov"]["complete"] == 4 and isinstance(
        stages["outer-lr"]["best_value"], float
    )
    assert "outer_lr" in stages["outer-lr"]["best_params"]
    finals = stages["finals"]
    assert finals["seeds"] == [
        1_000_000,
        1_000_001,
        1_000_002,
    ]  # a third seed per method, this time
    assert {m: (f["added"], f["stored"]) for m, f in finals["methods"].items()} == {
        m: (1, 3) for m in ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    }
    assert doc["preset"] == "quick" and doc["task"] == "cartpole"


@pytest.mark.integration
@pytest.mark.parametrize(
    "args",
    [
        with_sets("baseline", "--task", "cartpole", "--preset", "quick", "--trials", "3"),
        with_sets("coopt", "outer-lr", "--task", "cartpole", "--preset", "quick", "--trials", "1"),
        ["grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2"],
        ["final", "--task", "cartpole", "--method", "outer-lr", "--seeds", "2", "--trials", "3"],
    ],
)
def test_each_sweep_command_ends_with_one_json_document_on_stdout(
    pipeline_run, fake, args, tmp_path
):
    import shutil

    shared, _, _ = pipeline_run
    copy = tmp_path / "s.db"  # the module's storage stays as the other tests count it
    shutil.copyfile(shared.removeprefix("sqlite:///"), copy)
    code, out, err = _run(*args, "--storage", f"sqlite:///{copy}", "--json")
    assert code == 0, err
    doc = json.loads(out)  # one document, nothing else on stdout
    assert "storage: " in err
    if args[0] == "final":
        assert doc["seeds"] == [1_000_000, 1_000_001] and doc["methods"]["outer-lr"]["stored"] >= 2
    else:
        assert {
            "study",
            "complete",
            "target",
            "new",
            "failed",
            "best_value",
            "best_trial",
            "best_params",
        } <= set(doc)
        assert doc["complete"] == doc["target"]


@pytest.mark.integration
def test_status_table_on_stdout(pipeline_run):
    url, _, _ = pipeline_run
    code, out, err = _run("status", "--storage", url)
    assert code == 0 and err == ""
    assert "cartpole/outer-nesterov" in out and "4/4" in out
    code, out, err = _run("status", "--storage", url, "--json")
    assert code == 0 and {r["study"]: r["eta_s"] for r in json.loads(out)}["cartpole/outer-lr"] == 0


@pytest.mark.integration
def test_report_summary_on_stdout_and_as_json(pipeline_run, tmp_path):
    url, _, _ = pipeline_run
    code, out, err = _run(
        "report", "--storage", url, "--out", str(tmp_path / "rep"), "--reps", "10", "--json"
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["out_dir"] == str(tmp_path / "rep") and doc["index"].endswith("index.html")
    assert doc["figures"] and all(p.endswith(".png") for p in doc["figures"])
    assert any(p.endswith("metrics.csv") for p in doc["tables"])
    assert isinstance(doc["missing"], list) and isinstance(doc["notes"], list)
    code, out, err = _run(
        "report", "--storage", url, "--out", str(tmp_path / "rep"), "--reps", "10"
    )
    assert code == 0, err
    assert (
        out.startswith(f"report of {doc['storage']}: {len(doc['figures'])} figures")
        and "report of" not in err
    )
    assert out.rstrip().endswith("index.html")


@pytest.mark.integration
def test_export_and_import_summaries_on_stdout_and_as_json(pipeline_run, tmp_path):
    from db import ResultsDB

    url, _, _ = pipeline_run
    with ResultsDB.open(
        url
    ) as rdb:  # 3 trials and 16 points of 4 agents, 2 or 3 finals per method (test order)
        n = rdb.count_runs()
    assert n in (3 * 4 + 16 * 4 + 4 * 2, 3 * 4 + 16 * 4 + 4 * 3)
    code, out, err = _run("export", str(tmp_path / "a.db"), "--storage", url, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["format"] == "sqlite" and doc["runs"] == n
    assert doc["studies"] == [
        "cartpole/baseline",
        "cartpole/biased-init",
        "cartpole/outer-lr",
        "cartpole/outer-nesterov",
    ]
    code, out, err = _run("export", str(tmp_path / "b.db"), "--storage", url)
    assert (
        code == 0
        and out.startswith(f"exported 4 studies and {n} runs to ")
        and "exported" not in err
    )
    code, out, err = _run(
        "export", str(tmp_path / "m.json"), "--storage", url, "--format", "marl-eval", "--json"
    )
    assert code == 0, err
    assert json.loads(out)["final_agents"] == n - 3 * 4 - 16 * 4
    into = f"sqlite:///{tmp_path / 'into.db'}"
    code, out, err = _run("import", str(tmp_path / "a.db"), "--storage", into, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["studies"] == {"new": 4, "completed": 0, "present": 0} and doc["runs"]["added"] == n
    code, out, err = _run(
        "import", str(tmp_path / "a.db"), "--storage", into
    )  # twice: nothing added
    assert code == 0 and out.splitlines() == [
        "studies: 0 new, 0 completed (0 trials added in all), 4 already present",
        f"runs added: 0; already present: {n} (of {n} checked)",
    ]


def test_plan_table_on_stdout_notes_on_stderr(monkeypatch, tmp_path):
    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    code, out, err = _run("plan", "--task", "cartpole", "--preset", "quick")
    assert code == 0, err
    assert "estimated wall time with --workers 1" in out and "biased-init" in out
    assert "calibration (cpu x1" in err and "note: " in err and "estimated wall time" not in err
    code, out, _ = _run("plan", "--task", "cartpole", "--preset", "quick", "--json")
    assert code == 0 and json.loads(out)["trials"] == 3


# -- tables that keep their key whole at 80 columns ---------------------------------------------


def _fits(out: str, keys) -> None:
    """``out`` (a table) is at most 80 characters wide, cuts nothing, and shows every key whole."""
    lines = out.splitlines()
    assert max(len(line) for line in lines) <= 80, out
    assert "…" not in out, out
    for key in keys:
        assert any(key in line.split() for line in lines), (key, out)


@pytest.mark.integration
def test_status_at_80_columns_shows_the_longest_study_names_whole(tmp_path):
    import optuna
    from optuna.distributions import FloatDistribution

    from sweeper.state.storage import open_storage

    url = f"sqlite:///{tmp_path / 'wide.db'}"
    names = [
        "humanoidstandup/outer-nesterov",
        "humanoidstandup/baseline",
        "space_invaders/biased-init",
    ]
    with open_storage(url) as st:
        for name in names:
            study = optuna.create_study(study_name=name, storage=st.optuna, direction="maximize")
            study.set_user_attr("preset", "paper")
            study.set_user_attr("target", 600)
            x = {"x": FloatDistribution(0, 1)}
            for v in (-123456.789, 987654.321):
                study.add_trial(
                    optuna.trial.create_trial(params={"x": 0.5}, distributions=x, value=v)
                )
            study.add_trial(optuna.trial.create_trial(state=optuna.trial.TrialState.FAIL))
    code, out, err = _run("status", "--storage", url, columns=80)
    assert code == 0, err
    assert out.startswith("studies in ")
    _fits(out.split("\n", 1)[1], names)  # the table and its legend, below the storage's path
    row = next(
        line for line in out.splitlines() if line.startswith("humanoidstandup/outer-nesterov ")
    )
    assert row.split()[1:6] == ["paper", "2/600", "0", "1", "987,654"]


def test_train_and_plan_tables_fit_80_columns(fake, monkeypatch, tmp_path):
    code, out, err = _run(
        "train",
        "--task",
        "humanoidstandup",
        "--method",
        "outer-nesterov",
        "--preset",
        "smoke",
        "--seeds",
        "3",
        "--seed",
        "1000000",
        "--no-record",
        "--quiet",
    )
    assert code == 0, err
    _fits(
        out.split("4,096 steps per agent")[0], ["1000000", "1000002"]
    )  # the table, above its throughput line
    _seed_calibration(monkeypatch, tmp_path, "humanoidstandup")
    code, out, err = _run("plan", "--task", "humanoidstandup", "--preset", "paper")
    assert code == 0, err
    _fits(
        out.split("estimated wall time")[0], ["baseline", "outer-nesterov", "biased-init", "finals"]
    )


def test_tasks_fit_80_columns():
    code, out, _ = _run("tasks", columns=80)
    assert code == 0
    _fits(out, ["humanoidstandup", "space_invaders", "rubiks_cube"])


# -- no silent weeks ----------------------------------------------------------------------------


def _seed_calibration(monkeypatch, tmp_path, task, train_rate=1_000.0):
    """A cached calibration of ``task`` (``train_rate`` env steps/s, 20 s per compile) in a private
    cache, on 2 cores whatever this machine has, that the sweep commands price with (not the fake
    trainer's instant one, tests/sweeper/conftest.py); measuring one fails the test."""
    import os

    from sweeper.commands import budget
    from sweeper.cost import budget as pricing
    from sweeper.cost import calibration as C
    from sweeper.execution import calibrations as store

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    row = {
        "device": "cpu x1",
        "compile_seconds": 20.0,
        "train_rate": train_rate,
        "episode_cost": 0.01,
        "agents": 4,
        "timesteps": 4096,
        "agent_bytes": 2**20,
        "budget_bytes": 2**30,
        "budget": "test",
        "low_compile_seconds": 12.0,
        "low_train_rate": train_rate / 2,
    }
    path = store.cache_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({store.key_of(task, {}): row}))
    monkeypatch.setattr(C, "_measure", lambda task, sets: pytest.fail("a calibration was measured"))
    monkeypatch.setattr(budget, "calibration_for", C.calibration_for)
    monkeypatch.setattr(pricing, "calibration_for", C.calibration_for)


def _trials(url, name="cartpole/baseline"):
    import optuna

    try:
        study = optuna.load_study(study_name=name, storage=url)
    except KeyError:
        return 0
    return sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.get_trials())


@pytest.mark.integration
def test_without_preset_a_long_run_is_refused_off_a_terminal(fake, monkeypatch, tmp_path):
    # 1e7 steps at 1,000 steps/s on 2 cores: 20,000 s per 4-agent trial
    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    url = f"sqlite:///{tmp_path / 's.db'}"
    for args, estimate in (
        (["pipeline", "--task", "cartpole"], " days "),
        (["baseline", "--task", "cartpole", "--trials", "2"], " h "),
    ):
        code, out, err = _run(*args, "--storage", url, "--quiet")
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and out == ""
        assert f"`{args[0]} --task cartpole` trains at preset paper (the default): about " in err
        assert estimate in err and "pass --yes to start it anyway" in err
    assert _trials(url) == 0  # nothing trained
    # 8 agents x 1e7 steps / (1,000 steps/s x 2 cores) + 8 x 3,840 evaluation episodes x 10 ms / 2
    # + 2 compiles of 20 s + 2 x 0.5 s per job + 8 s to start: 40,202.6 s
    assert (
        "about 11 h 10 min on this machine"
        in _run("baseline", "--task", "cartpole", "--trials", "2", "--storage", url)[2]
    )


@pytest.mark.integration
def test_yes_starts_it_and_an_explicit_preset_is_priced_too(fake, monkeypatch, tmp_path):
    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, _, err = _run(
        "baseline", "--task", "cartpole", "--trials", "2", "--storage", url, "--quiet", "--yes"
    )
    assert code == 0 and _trials(url) == 2, err  # at the paper's budget, with the instant trainer
    code, _, err = _run(
        "baseline", "--task", "cartpole", "--trials", "2", "--storage", url, "--quiet"
    )
    assert code == 0, err  # nothing is left to train: nothing to ask about
    args = ("baseline", "--task", "cartpole", "--trials", "3", "--storage", url, "--quiet")
    assert _run(*args)[0] == 2  # one is
    code, _, err = _run(*args, "--preset", "paper")  # named, the budget is priced all the same
    assert code == 2 and _trials(url) == 2
    assert (
        "`baseline --task cartpole` trains at --preset paper: about 5 h 35 min on this machine, "
        "as `sweeper plan` prices it; pass --yes to start it anyway, or try it small: --trials 3"
        in err
    )
    code, _, err = _run(*args, "--preset", "paper", "--yes")
    assert code == 0 and _trials(url) == 3, err
    # a grid inherits the baseline study's preset: named with --preset, it is priced as well
    grid = ("grid", "outer-lr", "--task", "cartpole", "--freeze-at", "3", "--storage", url)
    code, _, err = _run(*grid, "--quiet", "--preset", "paper")
    assert code == 2 and "`grid outer-lr --task cartpole` trains at --preset paper: " in err
    assert "a storage whose baseline runs at preset quick or demo" in err
    code, _, err = _run(*grid, "--quiet", "--preset", "paper", "--yes")
    assert code == 0 and _trials(url, "cartpole/outer-lr") == 40, err


@pytest.mark.integration
def test_grid_and_final_without_preset_price_the_inherited_one(fake, monkeypatch, tmp_path):
    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert (
        _run(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--storage",
            url,
            "--quiet",
            "--preset",
            "paper",
            "--yes",
        )[0]
        == 0
    )
    code, _, err = _run(
        "grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"
    )
    assert (
        code == 2
        and "`grid outer-lr --task cartpole` trains at preset paper (the baseline study's): about "
        in err
        and "--yes" in err
    )
    assert _trials(url, "cartpole/outer-lr") == 0
    code, _, err = _run(
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--trials",
        "2",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 2 and "`final --task cartpole` trains at preset paper" in err and "--yes" in err
    code, out, err = _run(
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--seeds",
        "2",
        "--trials",
        "2",
        "--storage",
        url,
        "--quiet",
        "--yes",
    )
    assert code == 0 and "baseline  2 added, 2 stored" in out, err


@pytest.mark.integration
def test_a_small_study_goes_on_without_measuring_anything(fake, monkeypatch, tmp_path):
    """The existing tests' case: grids and finals on a smoke baseline, no --preset. A slow machine
    (``budget.SLOW``) prices them under an hour, so no calibration is read or measured."""
    from sweeper.commands import budget

    monkeypatch.setattr(
        budget, "calibration_for", lambda *a, **k: pytest.fail("a calibration was needed")
    )
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert (
        _run(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--storage",
            url,
            "--quiet",
            "--preset",
            "smoke",
        )[0]
        == 0
    )
    code, _, err = _run(
        "grid", "biased-init", "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"
    )
    assert code == 0 and _trials(url, "cartpole/biased-init") == 100, err  # the largest grid
    code, out, err = _run(
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--trials",
        "2",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0 and "baseline  64 added" in out, err  # 64 seeds


@pytest.mark.integration
def test_what_the_slow_machine_cannot_clear_this_one_may(fake, monkeypatch, tmp_path):
    # a quick-preset grid: 8 points x 4 agents x 300k steps, hours on budget.SLOW, seconds here
    from sweeper.commands import budget
    from sweeper.cost import calibration as C

    _seed_calibration(monkeypatch, tmp_path, "cartpole", train_rate=1_000_000.0)
    read = []
    monkeypatch.setattr(
        budget, "calibration_for", lambda *a, **k: read.append(a) or C.calibration_for(*a, **k)
    )
    url = f"sqlite:///{tmp_path / 's.db'}"
    assert (
        _run(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--storage",
            url,
            "--quiet",
            "--preset",
            "quick",
        )[0]
        == 0
    )
    code, _, err = _run(
        "grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"
    )
    assert code == 0 and _trials(url, "cartpole/outer-lr") == 8, err
    assert read == [
        ("cartpole", {})
    ]  # the cached calibration priced it (the slow machine could not clear it)


@pytest.mark.integration
def test_on_a_terminal_it_asks(fake, monkeypatch, tmp_path):
    from sweeper.commands import budget

    _seed_calibration(monkeypatch, tmp_path, "cartpole")
    monkeypatch.setattr(budget, "interactive", lambda: True)
    url = f"sqlite:///{tmp_path / 's.db'}"
    args = ("baseline", "--task", "cartpole", "--trials", "2", "--storage", url, "--quiet")
    code, _, err = _run(*args, input="n\n")
    assert (
        code == 1
        and "about 11 h 10 min" in err
        and "Start it? [y/N]" in err
        and "not started" in err
    )
    assert _trials(url) == 0
    code, _, err = _run(*args, input="y\n")
    assert code == 0 and _trials(url) == 2, err


def test_a_pipeline_with_an_opt_in_method_prices_its_grid_and_finals_too(tmp_path):
    from sweeper.cost import budget
    from sweeper.state.storage import open_storage

    with open_storage(f"sqlite:///{tmp_path / 's.db'}") as st:
        plain = budget.for_tuning(
            st, "pipeline --task cartpole", "cartpole", "paper", {}, 10, grids=True, seeds=2
        )
        more = budget.for_tuning(
            st,
            "pipeline --task cartpole",
            "cartpole",
            "paper",
            {},
            10,
            grids=True,
            seeds=2,
            extra=("outer-adam",),
        )
    assert [m for m, _ in plain.left.grids] == ["outer-lr", "outer-nesterov", "biased-init"]
    assert more.left.grids == (*plain.left.grids, ("outer-adam", 1.0))
    assert (plain.left.finals, more.left.finals) == (
        1.0,
        1.25,
    )  # 5 methods' finals, of the protocol's 4
    with open_storage(f"sqlite:///{tmp_path / 's.db'}") as st:
        co = budget.for_tuning(
            st,
            "pipeline --task cartpole",
            "cartpole",
            "paper",
            {},
            10,
            grids=True,
            seeds=2,
            extra=("coopt-outer-lr",),
        )
    assert (
        co.left.trials == 2 * plain.left.trials == 20 and co.left.grids == plain.left.grids
    )  # TPE twice
