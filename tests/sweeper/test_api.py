"""``sweeper.api``: train in a fresh process without printing, overrides checked as ``--set``,
runs / studies / report of a smoke pipeline (the instant fake trainer), and the warning when JAX
started before the API could set up its devices."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import optuna
import pytest

import sweeper.api as sw
from tests.sweeper.conftest import TINY_SETS, invoke, with_sets
from tests.sweeper.workers import REPO

# tests that use these module fixtures are left out of the fast tier (tests/conftest.py)
WHOLE_RUN_FIXTURES = {"pipeline"}

TINY = {s.split("=")[0]: int(s.split("=")[1]) for s in TINY_SETS}


def _python(code: str, env: dict | None = None, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), **(env or {})}
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


@pytest.fixture
def fake(monkeypatch):
    """The instant fake trainer in this process; the list of batches it was asked to train."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_train

    calls = []

    def train(configs, seeds, *args, **kwargs):
        calls.append(list(seeds))
        return fake_train(configs, seeds, *args, **kwargs)

    monkeypatch.setattr(runner, "train", train)
    return calls


@pytest.mark.integration
def test_train_in_a_fresh_process_returns_returns_and_curves_and_prints_nothing(tmp_path):
    out = tmp_path / "out.json"
    code = (
        "import json, sys\n"
        "import sweeper.api\n"
        "r = sweeper.api.train('cartpole', preset='smoke', seeds=2)\n"
        "import jax\n"
        "json.dump({'final_returns': r.final_returns, 'status': r.status, 'seeds': r.seeds,\n"
        "           'columns': list(r.curves.columns), 'dtypes': [str(t) for t in r.curves.dtypes],\n"
        "           'curves': r.curves.to_dict('list'), 'num_evals': r.hyperparameters['num_evals'],\n"
        "           'total': r.total_timesteps, 'devices': r.devices, 'jax': len(jax.local_devices())},\n"
        f"          open({str(out)!r}, 'w'))\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "" and done.stderr == ""  # nothing printed: no bar, no table, no warning
    d = json.loads(out.read_text())
    assert d["seeds"] == [0, 1] and len(d["final_returns"]) == 2
    assert all(math.isfinite(r) for r in d["final_returns"]) and set(d["status"]) <= {
        "ok",
        "diverged",
    }
    assert d["columns"] == ["seed", "step", "mean_return"] and d["dtypes"] == [
        "int64",
        "int64",
        "float64",
    ]
    curves = d["curves"]
    evals = d["num_evals"]  # smoke: 2 evaluations of 2048 steps each
    assert len(curves["seed"]) == 2 * evals  # one row per evaluation per agent
    assert curves["seed"] == [0] * evals + [1] * evals
    assert (
        curves["step"][:evals] == curves["step"][evals:] and curves["step"][evals - 1] == d["total"]
    )
    assert all(math.isfinite(r) for r in curves["mean_return"])
    assert d["devices"] == d["jax"] == 1  # the tests' one pinned core (SWEEPER_XLA_CPU_DEVICES=1)


@pytest.mark.integration
def test_progress_is_a_bar_on_stderr_only_when_asked():
    code = (
        "from tests.sweeper import fake_trainer\n"
        "fake_trainer.install()\n"
        "import sweeper.api as sw\n"
        "sw.train('cartpole', preset='smoke', seeds=2, overrides={'hidden_size': 8}, progress=True)\n"
        "sw.train('cartpole', preset='smoke', seeds=2, overrides={'hidden_size': 8})\n"
    )
    done = _python(code)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""
    assert done.stderr.count("training") == 1 and "2/2" in done.stderr  # one bar: the first call's


def test_overrides_are_applied_and_recorded(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    r = sw.train(
        "cartpole",
        method="outer-lr",
        preset="smoke",
        seeds=3,
        seed=7,
        storage=url,
        record=True,
        overrides={**TINY, "gamma": "0.9", "outer_lr": 1.5, "adv_norm": "minibatch"},
    )
    assert fake == [[7, 8, 9]]
    hp = r.hyperparameters
    assert (hp["gamma"], hp["outer_lr"], hp["adv_norm"], hp["hidden_size"]) == (
        0.9,
        1.5,
        "minibatch",
        8,
    )
    assert (r.task, r.method, r.seeds, hp["preset"]) == ("cartpole", "outer-lr", [7, 8, 9], "smoke")
    assert r.curves.groupby("seed").size().to_dict() == {7: 2, 8: 2, 9: 2}
    # the fake's returns grow linearly to the final return: the last evaluation of each agent is it
    last = r.curves.sort_values("step").groupby("seed")["mean_return"].last()
    assert list(last) == pytest.approx(r.final_returns)
    assert r.recorded_in is not None and str(tmp_path / "s.db") in r.recorded_in
    stored = sw.runs(url, phase="adhoc")
    assert sorted(stored.seed) == [7, 8, 9] and set(stored.method) == {"outer-lr"}
    assert stored.final_return.tolist() == pytest.approx(r.final_returns)
    assert all(h["gamma"] == 0.9 and h["outer_lr"] == 1.5 for h in stored.hyperparameters)


@pytest.mark.parametrize(
    "kwargs,cli_args",
    [
        ({"overrides": {"bogus": 1}}, ["--set", "bogus=1"]),
        ({"overrides": {"gamma": 1.5}}, ["--set", "gamma=1.5"]),
        ({"overrides": {"num_envs": 0}}, ["--set", "num_envs=0"]),
        ({"overrides": {"backend": "spring"}}, ["--set", "backend=spring"]),
        ({"overrides": {"bias_lr": 0.5}}, ["--set", "bias_lr=0.5"]),
        ({"overrides": {"outer_momentum": 1}}, ["--set", "outer_momentum=1"]),
        ({"overrides": {"gamma": "high"}}, ["--set", "gamma=high"]),
        ({"seeds": 0}, ["--seeds", "0"]),
        ({"seed": -1}, ["--seed", "-1"]),
        ({"method": "sgd"}, ["--method", "sgd"]),
        (
            {"method": "coopt-outer-lr"},
            ["--method", "coopt-outer-lr"],
        ),  # a study's best trial: `final` trains it
        ({"preset": "huge"}, ["--preset", "huge"]),
        ({"hparams": "tuned"}, ["--hparams", "tuned"]),
        ({"timesteps": 0}, ["--timesteps", "0"]),
    ],
)
def test_bad_arguments_raise_the_clis_message_and_train_nothing(fake, tmp_path, kwargs, cli_args):
    from sweeper.errors import UsageError

    url = f"sqlite:///{tmp_path / 'never.db'}"
    with pytest.raises(ValueError) as api:
        sw.train("cartpole", storage=url, record=True, **kwargs)
    code, cli = invoke("train", "--task", "cartpole", "--storage", url, *cli_args)
    assert code == 2
    assert isinstance(api.value, sw.ArgumentError) and isinstance(
        api.value, UsageError
    )  # both catch it
    assert str(api.value) == cli and "\n" not in cli
    assert fake == [] and not (tmp_path / "never.db").exists()


def test_bad_arguments_of_the_api_itself(fake, tmp_path):
    with pytest.raises(sw.ArgumentError, match="unknown task 'pong'; allowed: cartpole"):
        sw.train("pong")
    with pytest.raises(sw.ArgumentError, match="a mapping name -> value"):
        sw.train("cartpole", overrides=["gamma=0.9"])
    with pytest.raises(sw.ArgumentError, match="without record=True"):
        sw.train("cartpole", storage=f"sqlite:///{tmp_path / 'x.db'}")
    assert fake == [] and not (tmp_path / "x.db").exists()


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    """A smoke pipeline on cartpole with the fake trainer: 3 baseline trials, the three grids on the
    best of the first 2, 2 final agents per method."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    url = f"sqlite:///{tmp_path_factory.mktemp('api') / 'sweeps.db'}"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "train", fake_train)
        mp.setattr(runner, "capacity", fake_capacity)
        code, out = invoke(
            *with_sets(
                "pipeline",
                "--task",
                "cartpole",
                "--preset",
                "smoke",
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
    assert code == 0, out
    return url


def test_runs_of_a_pipeline_filter_like_the_results_table(pipeline):
    every = sw.runs(pipeline)
    assert len(every) == 3 * 4 + (40 + 90 + 100) * 4 + 4 * 2
    finals = sw.runs(pipeline, phase="final")
    assert finals.groupby("method").size().to_dict() == {
        "baseline": 2,
        "outer-lr": 2,
        "outer-nesterov": 2,
        "biased-init": 2,
    }
    base = sw.runs(pipeline, study_name="cartpole/baseline", phase="sweep")
    assert len(base) == 12 and sorted(set(base.trial_number)) == [0, 1, 2]
    grid = sw.runs(pipeline, task="cartpole", method="outer-lr", phase="sweep")
    assert len(grid) == 160 and set(grid.study_name) == {"cartpole/outer-lr"}
    assert len(sw.runs(pipeline, task="hopper")) == 0
    for filters, message in (
        ({"suite": "gymnax"}, "filter 'suite' is not allowed; allowed: task, method"),
        ({"phase": "train"}, "phase 'train' is not allowed; allowed: sweep, final, adhoc"),
        ({"method": "sgd"}, "unknown method 'sgd'"),
        ({"task": "pong"}, "unknown task 'pong'"),
    ):
        with pytest.raises(ValueError, match=message):
            sw.runs(pipeline, **filters)


@pytest.mark.integration
def test_studies_of_a_pipeline_are_what_status_counts(pipeline):
    frame = sw.studies(pipeline)
    assert list(frame.columns) == list(sw.STUDY_COLUMNS)
    rows = frame.set_index("name")
    assert list(rows.index) == [
        "cartpole/baseline",
        "cartpole/biased-init",
        "cartpole/outer-lr",
        "cartpole/outer-nesterov",
    ]
    assert rows["complete"].to_dict() == {
        "cartpole/baseline": 3,
        "cartpole/biased-init": 100,
        "cartpole/outer-lr": 40,
        "cartpole/outer-nesterov": 90,
    }
    assert (
        (rows["complete"] == rows["target"]).all()
        and (rows["running"] == 0).all()
        and (rows["failed"] == 0).all()
    )
    assert (
        set(rows["task"]) == {"cartpole"}
        and set(rows["preset"]) == {"smoke"}
        and (rows["finals"] == 2).all()
    )
    assert rows["method"].to_dict() == {n: n.split("/")[1] for n in rows.index}
    assert set(rows["eta"]) == {"done"} and (rows["eta_s"] == 0).all()
    for name in rows.index:
        best = max(
            t.value
            for t in optuna.load_study(study_name=name, storage=pipeline).get_trials()
            if t.state == optuna.trial.TrialState.COMPLETE
        )
        assert rows.loc[name, "best"] == pytest.approx(best)
    code, status = invoke("status", "--storage", pipeline, "--json")
    assert code == 0
    assert [r["study"] for r in json.loads(status)] == list(rows.index)


def test_studies_and_runs_of_a_missing_storage_raise(tmp_path):
    url = f"sqlite:///{tmp_path / 'none.db'}"
    for call in (lambda: sw.studies(url), lambda: sw.runs(url)):
        with pytest.raises(ValueError, match="storage"):
            call()
    assert not (tmp_path / "none.db").exists()


@pytest.mark.integration
def test_report_of_a_pipeline(pipeline, tmp_path, capsys):
    summary = sw.report(pipeline, out=str(tmp_path / "report"), reps=20)
    assert summary.index == tmp_path / "report" / "index.html" and summary.index.exists()
    assert (
        summary.figures
        and summary.tables
        and all(p.exists() for p in (*summary.figures, *summary.tables))
    )
    assert capsys.readouterr() == ("", "")
    with pytest.raises(ValueError, match="--bounds 'suite' is not allowed; allowed: data"):
        sw.report(pipeline, out=str(tmp_path / "never"), bounds="suite")
    assert not (tmp_path / "never").exists()


_JAX_FIRST = """
import json, sys, warnings
if sys.argv[1] == "jax-first":
    import jax
    jax.numpy.zeros(1).block_until_ready()  # a notebook that ran JAX before importing sweeper.api
from tests.sweeper import fake_trainer
fake_trainer.install()
import sweeper.api as sw
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    runs = [sw.train("cartpole", preset="smoke", seeds=2, overrides={"hidden_size": 8}) for _ in range(2)]
import jax
print(json.dumps({"warnings": [(w.category.__name__, str(w.message)) for w in caught],
                  "devices": [r.devices for r in runs], "jax": len(jax.local_devices())}))
"""


@pytest.mark.integration
@pytest.mark.parametrize("order", ["jax-first", "api-first"])
def test_jax_started_before_the_api_warns_once_and_trains_on_what_it_has(order):
    env = {k: v for k, v in os.environ.items() if k != "SWEEPER_XLA_CPU_CORE"}
    env.update(SWEEPER_XLA_CPU_DEVICES="2", PYTHONPATH=str(REPO))
    done = subprocess.run(
        [sys.executable, "-c", _JAX_FIRST, order],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    d = json.loads(done.stdout)
    if order == "api-first":  # the API set up two devices before JAX started
        assert d == {"warnings": [], "devices": [2, 2], "jax": 2}
        return
    assert d["devices"] == [1, 1] and d["jax"] == 1
    assert len(d["warnings"]) == 1, d["warnings"]  # once, not per call
    category, message = d["warnings"][0]
    assert category == "DeviceWarning"
    assert "runs on the 1 CPU device(s) JAX has instead of 2" in message
    assert "import sweeper.api before any JAX work" in message
    assert "XLA_FLAGS=--xla_force_host_platform_device_count=2" in message


def test_the_training_setups_warnings_are_python_warnings_not_prints(monkeypatch, capsys):
    """The runner's own warnings (gamma 1 without terminal time limits, the compile cache off) are
    ``warning:`` lines on stderr for the CLI, and ``warnings.warn`` through the API: it never prints."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_train

    def train(configs, seeds, *args, **kwargs):
        runner.warn_unbounded_values(configs)  # what the real runner.train does first
        return fake_train(configs, seeds, *args, **kwargs)

    monkeypatch.setattr(runner, "train", train)
    monkeypatch.setattr(runner, "_warned", set())
    with pytest.warns(RuntimeWarning, match="hopper: gamma 1.0 with truncation=drop"):
        sw.train("hopper", preset="smoke", seeds=1, overrides={**TINY, "gamma": 1.0})
    assert capsys.readouterr() == ("", "")
    from sweeper.config import resolve

    monkeypatch.setattr(runner, "_warned", set())
    runner.warn_unbounded_values(
        [resolve("hopper", "baseline", "smoke", {"gamma": 1.0})]
    )  # the CLI's way
    assert capsys.readouterr().err.startswith("warning: hopper: gamma 1.0 with truncation=drop")


# ----------------------------------------------------------------------------- sweeps


@pytest.fixture
def fake_sweeps(monkeypatch):
    """The instant fake trainer (and its capacity answer) in this process."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    monkeypatch.setattr(runner, "train", fake_train)
    monkeypatch.setattr(runner, "capacity", fake_capacity)


def _json_of(output: str) -> dict:
    """The JSON document at the end of a command's output (its stderr lines come first)."""
    lines = output.splitlines()
    return json.loads("\n".join(lines[lines.index("{") :]))


@pytest.mark.integration
def test_a_pipeline_from_python_is_the_clis_document_resumes_and_prints_nothing(
    fake_sweeps, tmp_path, capsys
):
    here, there = (f"sqlite:///{tmp_path / name}" for name in ("api.db", "cli.db"))
    doc = sw.pipeline(
        "cartpole", preset="smoke", trials=3, freeze_at=2, seeds=2, overrides=TINY, storage=here
    )
    assert capsys.readouterr() == ("", "")  # no storage line, no bar, no notes, no summary
    code, out = invoke(
        *with_sets(
            "pipeline",
            "--task",
            "cartpole",
            "--preset",
            "smoke",
            "--trials",
            "3",
            "--freeze-at",
            "2",
            "--seeds",
            "2",
            "--storage",
            there,
            "--quiet",
            "--json",
        )
    )
    assert code == 0, out
    cli = _json_of(out)
    assert doc["storage"].endswith("api.db") and cli["storage"].endswith("cli.db")
    assert {**doc, "storage": None} == {
        **cli,
        "storage": None,
    }  # the same stages, points, values and finals
    stages = doc["stages"]
    assert [
        (stages[s]["complete"], stages[s]["target"])
        for s in ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    ] == [(3, 3), (40, 40), (90, 90), (100, 100)]
    assert {m: r["stored"] for m, r in stages["finals"]["methods"].items()} == {
        "baseline": 2,
        "outer-lr": 2,
        "outer-nesterov": 2,
        "biased-init": 2,
    }
    again = sw.pipeline(
        "cartpole", preset="smoke", trials=3, freeze_at=2, seeds=2, overrides=TINY, storage=here
    )
    assert all(
        again["stages"][s]["new"] == 0
        for s in ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    )
    assert all(
        r["added"] == 0 and r["stored"] == 2 for r in again["stages"]["finals"]["methods"].values()
    )
    assert capsys.readouterr() == ("", "")


@pytest.mark.integration
def test_each_sweep_stage_from_python_resumes_toward_its_target(fake_sweeps, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 's.db'}"
    first = sw.baseline("cartpole", trials=2, preset="smoke", overrides=TINY, storage=url)
    assert (first["study"], first["complete"], first["target"], first["new"]) == (
        "cartpole/baseline",
        2,
        2,
        2,
    )
    more = sw.baseline("cartpole", trials=3, preset="smoke", overrides=TINY, storage=url)
    assert (more["complete"], more["new"]) == (3, 1) and more["best_value"] is not None
    grid = sw.grid("outer-lr", "cartpole", freeze_at=2, storage=url)  # the baseline study's preset
    assert (grid["study"], grid["complete"], grid["target"], grid["new"]) == (
        "cartpole/outer-lr",
        40,
        40,
        40,
    )
    assert sw.grid("outer-lr", "cartpole", freeze_at=2, storage=url)["new"] == 0
    finals = sw.final("cartpole", method="outer-lr", seeds=2, trials=3, storage=url)
    assert finals["methods"]["outer-lr"]["added"] == finals["methods"]["outer-lr"]["stored"] == 2
    assert finals["seeds"] == [1_000_000, 1_000_001]
    co = sw.coopt("outer-lr", "cartpole", trials=2, preset="smoke", overrides=TINY, storage=url)
    assert (co["study"], co["complete"], co["new"]) == ("cartpole/coopt-outer-lr", 2, 2)
    assert "outer_lr" in co["best_params"]
    assert capsys.readouterr() == ("", "")
    counts = sw.runs(url).groupby("study_name").size().to_dict()
    assert counts["cartpole/baseline"] == 3 * 4 and counts["cartpole/outer-lr"] == 40 * 4 + 2
    assert counts["cartpole/coopt-outer-lr"] == 2 * 4


@pytest.mark.integration
def test_progress_of_a_sweep_goes_to_stderr_only_when_asked(fake_sweeps, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 's.db'}"
    sw.baseline("cartpole", trials=2, preset="smoke", overrides=TINY, storage=url, progress=True)
    out, err = capsys.readouterr()
    assert (
        out == ""
        and "cartpole/baseline trials 1/2" in err
        and "cartpole/baseline trials 2/2" in err
    )


@pytest.mark.parametrize(
    "call,cli_args",
    [
        (
            lambda url: sw.baseline("pong", preset="smoke", storage=url),
            ["baseline", "--task", "pong", "--preset", "smoke"],
        ),
        (
            lambda url: sw.baseline(
                "cartpole", preset="smoke", storage=url, overrides={"bogus": 1}
            ),
            ["baseline", "--task", "cartpole", "--preset", "smoke", "--set", "bogus=1"],
        ),
        (
            lambda url: sw.baseline("cartpole", preset="huge", storage=url),
            ["baseline", "--task", "cartpole", "--preset", "huge"],
        ),
        (
            lambda url: sw.baseline("cartpole", preset="smoke", trials=0, storage=url),
            ["baseline", "--task", "cartpole", "--preset", "smoke", "--trials", "0"],
        ),
        (
            lambda url: sw.baseline("cartpole", preset="smoke", workers="many", storage=url),
            ["baseline", "--task", "cartpole", "--preset", "smoke", "--workers", "many"],
        ),
        (
            lambda url: sw.coopt("sgd", "cartpole", preset="smoke", storage=url),
            ["coopt", "sgd", "--task", "cartpole", "--preset", "smoke"],
        ),
        (
            lambda url: sw.grid("sgd", "cartpole", storage=url),
            ["grid", "sgd", "--task", "cartpole"],
        ),
        (
            lambda url: sw.grid("outer-lr", "cartpole", chunk="big", storage=url),
            ["grid", "outer-lr", "--task", "cartpole", "--chunk", "big"],
        ),
        (
            lambda url: sw.final("cartpole", seeds=0, storage=url),
            ["final", "--task", "cartpole", "--seeds", "0"],
        ),
        (
            lambda url: sw.pipeline("cartpole", preset="smoke", trials=3, freeze_at=5, storage=url),
            [
                "pipeline",
                "--task",
                "cartpole",
                "--preset",
                "smoke",
                "--trials",
                "3",
                "--freeze-at",
                "5",
            ],
        ),
        (
            lambda url: sw.pipeline("cartpole", preset="smoke", also=["outer-lr"], storage=url),
            ["pipeline", "--task", "cartpole", "--preset", "smoke", "--with", "outer-lr"],
        ),
    ],
)
def test_bad_sweep_arguments_raise_the_clis_message_and_write_nothing(
    fake_sweeps, tmp_path, call, cli_args
):
    url = f"sqlite:///{tmp_path / 'never.db'}"
    with pytest.raises(sw.ArgumentError) as api:
        call(url)
    code, cli = invoke(*cli_args, "--storage", url)
    assert code == 2 and str(api.value) == cli and "\n" not in cli
    assert not (tmp_path / "never.db").exists()


def test_a_sweep_without_a_preset_is_refused_naming_the_presets(fake_sweeps, tmp_path):
    # the CLI's default, paper, is priced and asked first; from Python a budget is chosen explicitly
    with pytest.raises(
        sw.ArgumentError, match="preset=None is not allowed; allowed: a budget preset"
    ):
        sw.pipeline("cartpole", preset=None, storage=f"sqlite:///{tmp_path / 'never.db'}")
    with pytest.raises(sw.ArgumentError, match="a mapping name -> value"):
        sw.baseline(
            "cartpole",
            preset="smoke",
            overrides=["gamma=0.9"],
            storage=f"sqlite:///{tmp_path / 'never.db'}",
        )
    assert not (tmp_path / "never.db").exists()


@pytest.mark.integration
def test_each_sweep_commands_json_is_what_the_api_returns(fake_sweeps, tmp_path):
    here, there = (f"sqlite:///{tmp_path / name}" for name in ("api.db", "cli.db"))
    steps = [
        (
            lambda: sw.baseline("cartpole", trials=2, preset="smoke", overrides=TINY, storage=here),
            with_sets("baseline", "--task", "cartpole", "--trials", "2", "--preset", "smoke"),
        ),
        (
            lambda: sw.grid("outer-lr", "cartpole", freeze_at=2, storage=here),
            ["grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2"],
        ),
        (
            lambda: sw.final("cartpole", method="outer-lr", seeds=2, trials=2, storage=here),
            [
                "final",
                "--task",
                "cartpole",
                "--method",
                "outer-lr",
                "--seeds",
                "2",
                "--trials",
                "2",
            ],
        ),
        (
            lambda: sw.coopt(
                "outer-lr", "cartpole", trials=2, preset="smoke", overrides=TINY, storage=here
            ),
            with_sets(
                "coopt", "outer-lr", "--task", "cartpole", "--trials", "2", "--preset", "smoke"
            ),
        ),
    ]
    for call, args in steps:
        ours = call()
        code, out = invoke(*args, "--storage", there, "--quiet", "--json")
        assert code == 0, out
        assert _json_of(out) == json.loads(json.dumps(ours)), args[0]  # the same summary, as JSON


@pytest.mark.integration
def test_a_pipeline_with_an_opt_in_method_runs_its_grid_and_finals_too(fake_sweeps, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    args = dict(preset="smoke", trials=3, freeze_at=2, seeds=2, overrides=TINY, storage=url)
    doc = sw.pipeline("cartpole", also="outer-rmsprop", **args)
    stages = doc["stages"]
    assert list(stages) == [
        "baseline",
        "outer-lr",
        "outer-nesterov",
        "biased-init",
        "outer-rmsprop",
        "finals",
    ]
    assert (stages["outer-rmsprop"]["complete"], stages["outer-rmsprop"]["target"]) == (70, 70)
    assert stages["finals"]["methods"]["outer-rmsprop"]["stored"] == 2
    finals = sw.runs(url, phase="final", method="outer-rmsprop")
    best = stages["outer-rmsprop"]["best_params"]
    assert len(finals) == 2 and all(
        h["rmsprop_lr"] == best["rmsprop_lr"] for h in finals.hyperparameters
    )
    plain = sw.pipeline("cartpole", **args)  # without it: the protocol alone, all done
    assert "outer-rmsprop" not in plain["stages"] and all(
        r["added"] == 0 for r in plain["stages"]["finals"]["methods"].values()
    )


@pytest.mark.integration
def test_a_pipeline_with_a_co_optimisation_runs_its_study_and_finals_too(fake_sweeps, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    doc = sw.pipeline(
        "cartpole",
        preset="smoke",
        trials=3,
        freeze_at=2,
        seeds=2,
        overrides=TINY,
        storage=url,
        also=("coopt-outer-lr",),
    )
    stages = doc["stages"]
    assert list(stages)[-2:] == ["coopt-outer-lr", "finals"]
    assert (stages["coopt-outer-lr"]["study"], stages["coopt-outer-lr"]["complete"]) == (
        "cartpole/coopt-outer-lr",
        3,
    )
    assert stages["finals"]["methods"]["coopt-outer-lr"]["stored"] == 2
    finals = sw.runs(url, phase="final", method="coopt-outer-lr")
    assert len(finals) == 2 and len({h["outer_lr"] for h in finals.hyperparameters}) == 1
