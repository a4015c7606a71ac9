"""Bad input is refused at the boundary, CLI and Python API alike, before anything is written: one
line, exit 2 (``sweeper.api.ArgumentError``), and the storage exactly as it was (no file made for a
new SQLite URL; not one row changed in an existing one, compared as a whole-database dump).

What a trial would only have found when it was made (a negative ``--seed``, a ``--set`` of a
hyperparameter the method does not own), non-positive or unbounded counts (``final --trials 0``,
``--seeds 10**12``), values of the wrong type from Python (``trials=2.5``, ``storage=123``), the
parser's own refusals (``--trials nan``) and a bad ``$SWEEPER_LOG_EVERY``. Also: ``new`` in a sweep's
summary counts the trials that call trained, not the ones other workers completed meanwhile.

Every sweep here runs the instant fake trainer; a refused command meets a trainer that fails the
test if it is ever called."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys

import optuna
import pytest

import sweeper.api as sw
from sweeper import limits
from tests.sweeper.conftest import TINY_SETS, invoke, with_sets
from tests.sweeper.workers import REPO, env

# tests that use these module fixtures are left out of the fast tier (tests/conftest.py)
WHOLE_RUN_FIXTURES = {"swept"}

TINY = {s.split("=")[0]: int(s.split("=")[1]) for s in TINY_SETS}
SMOKE = ("--preset", "smoke", "--quiet")


def _never_trains(*args, **kwargs):
    raise AssertionError("a refused command trained")


@pytest.fixture
def refusing(monkeypatch):
    """The trainer of a refused command: it must never be called."""
    from sweeper.execution import runner

    monkeypatch.setattr(runner, "train", _never_trains)
    monkeypatch.setattr(runner, "capacity", _never_trains)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """An SQLite storage with a whole smoke pipeline on cartpole (3 baseline trials, the three grids
    on the best of the first 2, 2 final agents per method) and a co-optimisation of 2 trials."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_capacity, fake_train

    path = tmp_path_factory.mktemp("swept") / "sweeps.db"
    url = f"sqlite:///{path}"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "train", fake_train)
        mp.setattr(runner, "capacity", fake_capacity)
        for args in (
            ("pipeline", "--task", "cartpole", "--trials", "3", "--freeze-at", "2", "--seeds", "2"),
            ("coopt", "outer-lr", "--task", "cartpole", "--trials", "2"),
        ):
            code, out = invoke(*with_sets(*args, *SMOKE, "--storage", url))
            assert code == 0, out
    return path


def _dump(path) -> list[str]:
    """Every table's every row (Optuna's studies, trials and attributes, the results, workers and
    leases), as SQL text."""
    with sqlite3.connect(path) as conn:
        return list(conn.iterdump())


def _one_line(code: int, out: str, *words: str) -> None:
    assert code == 2, out
    assert len(out.strip().splitlines()) == 1 and "Traceback" not in out, out
    for w in words:
        assert w in out, out


# -- the storage as it was: for each refused input, a new URL and an existing storage ------------------

REFUSED = [
    # found only at the first trial before: a traceback and a RUNNING trial without a lease
    (
        ("baseline", "--task", "cartpole", "--trials", "4", "--seed", "-1"),
        "--seed -1 is not allowed; allowed: 0..4,294,967,295",
    ),
    (
        ("baseline", "--task", "cartpole", "--trials", "4", "--seed", str(2**32)),
        f"--seed {2**32} is not allowed",
    ),
    # the right refusal, but the study was made with these sets and a FAIL trial
    (
        ("baseline", "--task", "cartpole", "--trials", "4", "--set", "outer_lr=2"),
        "outer_lr=2 does not belong to method 'baseline'",
    ),
    (
        ("baseline", "--task", "cartpole", "--trials", "4", "--max-failures", "0"),
        "--max-failures 0 is not allowed",
    ),
    (
        ("coopt", "outer-lr", "--task", "cartpole", "--trials", "3", "--seed", "-3"),
        "--seed -3 is not allowed",
    ),
    (
        ("coopt", "outer-lr", "--task", "cartpole", "--trials", "3", "--set", "bias_lr=0.1"),
        "bias_lr=0.1 does not belong to method 'outer-lr'",
    ),
    (
        ("grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2", "--seed", "-1"),
        "--seed -1 is not allowed",
    ),
    (
        ("grid", "outer-lr", "--task", "cartpole", "--freeze-at", "0"),
        "--freeze-at 0 is not allowed",
    ),
    # final --trials 0 crashed (AttributeError); -2 trained finals "of the best of the first -2 trials"
    (
        ("final", "--task", "cartpole", "--method", "baseline", "--seeds", "3", "--trials", "0"),
        "--trials 0 is not allowed; allowed: 1..1,000,000",
    ),
    (
        ("final", "--task", "cartpole", "--method", "baseline", "--seeds", "3", "--trials", "-2"),
        "--trials -2 is not allowed; allowed: 1..1,000,000",
    ),
    (
        ("final", "--task", "cartpole", "--trials", str(limits.MAX_TRIALS + 1)),
        "--trials 1000001 is not allowed",
    ),
    # --seeds had no upper bound: a MemoryError after a pipeline's other stages
    (
        ("final", "--task", "cartpole", "--seeds", str(limits.MAX_SEEDS + 1)),
        f"--seeds {limits.MAX_SEEDS + 1} is not allowed; allowed: 1..100,000",
    ),
    (
        ("final", "--task", "breakout", "--hparams", "paper", "--seeds", str(10**12)),
        f"--seeds {10**12} is not allowed",
    ),
    (
        ("pipeline", "--task", "cartpole", "--trials", "4", "--seeds", str(10**12)),
        f"--seeds {10**12} is not allowed; allowed: 1..100,000",
    ),
    (
        ("pipeline", "--task", "cartpole", "--trials", "4", "--set", "outer_lr=2"),
        "outer_lr=2 does not belong to method 'baseline'",
    ),
    (
        ("pipeline", "--task", "cartpole", "--trials", "4", "--seed", "-1"),
        "--seed -1 is not allowed",
    ),
    (
        ("pipeline", "--task", "cartpole", "--trials", "4", "--freeze-at", "0"),
        "--freeze-at 0 is not allowed",
    ),
]


@pytest.mark.parametrize("args, says", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_a_refused_command_makes_no_file_for_a_new_sqlite_url(refusing, tmp_path, args, says):
    code, out = invoke(*args, *SMOKE, "--storage", f"sqlite:///{tmp_path / 'new.db'}")
    _one_line(code, out, says)
    assert os.listdir(tmp_path) == []  # no database, no lock file, nothing


@pytest.mark.parametrize("args, says", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_a_refused_command_changes_no_row_of_an_existing_storage(
    refusing, swept, tmp_path, args, says
):
    path = tmp_path / "sweeps.db"
    shutil.copy(swept, path)
    before = _dump(path)
    code, out = invoke(*args, *SMOKE, "--storage", f"sqlite:///{path}")
    _one_line(code, out, says)
    assert _dump(path) == before
    assert sorted(os.listdir(tmp_path)) == ["sweeps.db"]


@pytest.mark.integration
def test_after_a_refused_seed_or_set_the_study_takes_correct_commands(fake, tmp_path):
    """The refused commands left no study behind whose seed or sets would refuse the right ones."""
    url = f"sqlite:///{tmp_path / 's.db'}"
    for bad in (("--seed", "-1"), ("--set", "outer_lr=2")):
        code, out = invoke(
            *with_sets(
                "baseline", "--task", "cartpole", "--trials", "2", *bad, *SMOKE, "--storage", url
            )
        )
        assert code == 2, out
    code, out = invoke(
        *with_sets("baseline", "--task", "cartpole", "--trials", "2", *SMOKE, "--storage", url)
    )
    assert code == 0 and "2/2 complete trials, 2 new" in out, out
    study = optuna.load_study(study_name="cartpole/baseline", storage=url)
    assert study.user_attrs["seed"] == 0 and ["outer_lr", 2.0] not in study.user_attrs["sets"]
    assert [t.state.name for t in study.get_trials()] == [
        "COMPLETE",
        "COMPLETE",
    ]  # no FAIL, nothing RUNNING


@pytest.mark.integration
def test_the_largest_seed_and_seed_counts_are_still_allowed(fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "1",
            "--seed",
            str(limits.MAX_SEED),
            *SMOKE,
            "--storage",
            url,
        )
    )
    assert code == 0, out
    assert (
        optuna.load_study(study_name="cartpole/baseline", storage=url).user_attrs["seed"]
        == limits.MAX_SEED
    )


# -- the Python API: the same checks, types included --------------------------------------------------

API_REFUSED = [
    # recorded as the target before: trials=2.5 and trials=True
    (
        lambda url: sw.baseline("cartpole", trials=2.5, preset="smoke", storage=url),
        "--trials 2.5 is not allowed; allowed: 1..1,000,000 (an integer)",
    ),
    (
        lambda url: sw.baseline("cartpole", trials=True, preset="smoke", storage=url),
        "--trials True is not allowed",
    ),
    (
        lambda url: sw.coopt("outer-lr", "cartpole", trials=True, preset="smoke", storage=url),
        "--trials True is not allowed",
    ),
    # raw TypeError / AttributeError before
    (
        lambda url: sw.baseline("cartpole", trials="5", preset="smoke", storage=url),
        "--trials '5' is not allowed",
    ),
    (lambda url: sw.final("cartpole", seeds=2.5, storage=url), "--seeds 2.5 is not allowed"),
    (lambda url: sw.final("cartpole", trials=2.5, storage=url), "--trials 2.5 is not allowed"),
    (lambda url: sw.final("cartpole", trials=0, storage=url), "--trials 0 is not allowed"),
    (
        lambda url: sw.final("cartpole", seeds=10**12, storage=url),
        f"--seeds {10**12} is not allowed",
    ),
    (
        lambda url: sw.pipeline("cartpole", preset="smoke", seeds=10**12, storage=url),
        f"--seeds {10**12} is not allowed",
    ),
    (
        lambda url: sw.pipeline("cartpole", preset="smoke", also=None, storage=url),
        "--with None is not allowed",
    ),
    (
        lambda url: sw.pipeline("cartpole", preset="smoke", also=[1], storage=url),
        "--with [1] is not allowed",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", seed=-1, storage=url),
        "--seed -1 is not allowed",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", seed=1.5, storage=url),
        "--seed 1.5 is not allowed",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", overrides={"outer_lr": 2}, storage=url),
        "outer_lr=2 does not belong to method 'baseline'",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", max_failures=2.5, storage=url),
        "--max-failures 2.5 is not allowed",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", prefetch="no", storage=url),
        "--prefetch 'no' is not allowed",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", workers=True, storage=url),
        "--workers True is not allowed",
    ),
    (
        lambda url: sw.baseline("cartpole", preset="smoke", progress="yes", storage=url),
        "progress 'yes' is not allowed",
    ),
    (
        lambda url: sw.baseline(["cartpole"], preset="smoke", storage=url),
        "--task ['cartpole'] is not allowed",
    ),
    (
        lambda url: sw.grid("outer-lr", "cartpole", freeze_at=2.0, storage=url),
        "--freeze-at 2.0 is not allowed",
    ),
    (
        lambda url: sw.grid("outer-lr", "cartpole", with_zero="yes", storage=url),
        "--with-zero 'yes' is not allowed",
    ),
    (
        lambda url: sw.final("cartpole", allow_partial=1, storage=url),
        "--allow-partial 1 is not allowed",
    ),
    (
        lambda url: sw.train("cartpole", seeds=2.5, storage=url, record=True),
        "--seeds 2.5 is not allowed",
    ),
    (
        lambda url: sw.train("cartpole", seeds=limits.MAX_SEEDS + 1, storage=url, record=True),
        f"--seeds {limits.MAX_SEEDS + 1} is not allowed",
    ),
    (
        lambda url: sw.train("cartpole", timesteps=2.5, storage=url, record=True),
        "--timesteps 2.5 is not allowed",
    ),
]


@pytest.mark.parametrize("call, says", API_REFUSED, ids=[s for _, s in API_REFUSED])
def test_the_api_refuses_bad_types_and_values_with_one_line_and_writes_nothing(
    refusing, tmp_path, call, says
):
    with pytest.raises(sw.ArgumentError) as refused:
        call(f"sqlite:///{tmp_path / 'new.db'}")
    message = str(refused.value)
    assert says in message and "\n" not in message, message
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "call",
    [
        lambda: sw.baseline("cartpole", preset="smoke", storage=123),
        lambda: sw.final("cartpole", storage=123),
        lambda: sw.train("cartpole", storage=123, record=True),
        lambda: sw.runs(123),
        lambda: sw.studies(123),
        lambda: sw.report(123),
    ],
)
def test_a_storage_that_is_not_a_string_is_one_line_naming_what_is_allowed(refusing, call):
    with pytest.raises(
        sw.ArgumentError, match=r"^--storage 123 is not allowed; allowed: a storage URL"
    ):
        call()


def test_the_api_and_the_cli_refuse_the_same_value_in_the_same_words(refusing, tmp_path):
    url = f"sqlite:///{tmp_path / 'new.db'}"
    for call, args in (
        (
            lambda: sw.final("cartpole", trials=0, storage=url),
            ("final", "--task", "cartpole", "--trials", "0"),
        ),
        (
            lambda: sw.final("cartpole", seeds=10**12, storage=url),
            ("final", "--task", "cartpole", "--seeds", str(10**12)),
        ),
        (
            lambda: sw.baseline("cartpole", preset="smoke", seed=-1, storage=url),
            ("baseline", "--task", "cartpole", "--preset", "smoke", "--seed", "-1"),
        ),
        (
            lambda: sw.baseline("cartpole", preset="smoke", overrides={"outer_lr": 2}, storage=url),
            ("baseline", "--task", "cartpole", "--preset", "smoke", "--set", "outer_lr=2"),
        ),
    ):
        with pytest.raises(sw.ArgumentError) as refused:
            call()
        code, out = invoke(*args, "--storage", url)
        assert code == 2 and str(refused.value) == out
    assert os.listdir(tmp_path) == []


# -- the parser's refusals: one line too --------------------------------------------------------------


@pytest.mark.parametrize(
    "args, says",
    [
        (
            ("baseline", "--task", "cartpole", "--trials", "nan"),
            "--trials 'nan' is not allowed; allowed: an integer",
        ),
        (
            ("baseline", "--task", "cartpole", "--trials", "1e99"),
            "--trials '1e99' is not allowed; allowed: an integer",
        ),
        (
            ("final", "--task", "cartpole", "--seeds", "2.5"),
            "--seeds '2.5' is not allowed; allowed: an integer",
        ),
        (("baseline", "--task", "cartpole", "--trial", "3"), "No such option: --trial"),
        (("baseline",), "Missing option '--task'"),
        (("nope",), "No such command 'nope'"),
    ],
)
def test_an_option_the_parser_refuses_is_one_line_not_a_box(
    monkeypatch, capsys, tmp_path, args, says
):
    from sweeper.commands import app as A

    monkeypatch.setattr(A, "install_signal_handlers", lambda: None)  # pytest's own stay in place
    with pytest.raises(SystemExit) as done:
        A.main([*args, "--storage", f"sqlite:///{tmp_path / 'new.db'}"])
    out, err = capsys.readouterr()
    assert done.value.code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], err
    assert "╭" not in err and "Usage:" not in err
    assert os.listdir(tmp_path) == []


def _exit_code(main, args) -> int:
    try:
        main(args)
    except SystemExit as e:
        return e.code
    return 0


def test_help_version_and_no_arguments_are_as_they_were(monkeypatch, capsys):
    from sweeper.commands import app as A

    monkeypatch.setattr(A, "install_signal_handlers", lambda: None)
    assert _exit_code(A.main, ["--version"]) == 0 and capsys.readouterr().out.startswith("sweeper ")
    assert _exit_code(A.main, ["baseline", "--help"]) == 0 and "--trials" in capsys.readouterr().out
    code = _exit_code(A.main, [])
    out, err = capsys.readouterr()
    assert code == 2 and "baseline" in out and "error" not in err


# -- $SWEEPER_LOG_EVERY ---------------------------------------------------------------------------


@pytest.mark.integration
def test_a_bad_log_interval_does_not_break_commands_that_do_not_log():
    done = subprocess.run(
        [sys.executable, "-m", "sweeper.commands.app", "tasks", "--json"],
        cwd=REPO,
        env=env(SWEEPER_LOG_EVERY="abc"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr


@pytest.mark.parametrize("value", ["abc", "-5", "0", "nan", "inf"])
def test_a_bad_log_interval_is_refused_in_one_line_where_a_batch_log_is_written(
    refusing, monkeypatch, tmp_path, value
):
    monkeypatch.setenv("SWEEPER_LOG_EVERY", value)
    url = f"sqlite:///{tmp_path / 'new.db'}"
    code, out = invoke(
        "baseline", "--task", "cartpole", "--trials", "2", "--preset", "smoke", "--storage", url
    )
    _one_line(
        code,
        out,
        f"$SWEEPER_LOG_EVERY={value!r} is not allowed; allowed: a positive number of seconds",
    )
    with pytest.raises(sw.ArgumentError, match=r"SWEEPER_LOG_EVERY"):
        sw.baseline("cartpole", trials=2, preset="smoke", storage=url, progress=True)
    assert os.listdir(tmp_path) == []


@pytest.mark.integration
def test_a_log_interval_is_read_where_it_is_used(monkeypatch, fake, tmp_path):
    from sweeper.show import console as P

    monkeypatch.setenv(
        "SWEEPER_LOG_EVERY", "abc"
    )  # a command that logs nothing is not refused for it
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = invoke(
        *with_sets("baseline", "--task", "cartpole", "--trials", "1", *SMOKE, "--storage", url)
    )
    assert code == 0, out
    monkeypatch.setenv("SWEEPER_LOG_EVERY", "0.5")
    assert P.UnitLog("cartpole/baseline trials").heartbeat_s == 0.5
    monkeypatch.delenv("SWEEPER_LOG_EVERY")
    assert P.UnitLog("cartpole/baseline trials").heartbeat_s == P.HEARTBEAT_SECONDS


def test_worker_timing_from_the_environment_is_checked_before_the_storage_is_opened(
    refusing, monkeypatch, tmp_path
):
    monkeypatch.setenv("SWEEPER_HEARTBEAT_SECONDS", "abc")
    code, out = invoke(
        "baseline",
        "--task",
        "cartpole",
        "--trials",
        "2",
        *SMOKE,
        "--storage",
        f"sqlite:///{tmp_path / 'new.db'}",
    )
    _one_line(code, out, "$SWEEPER_HEARTBEAT_SECONDS='abc'")
    assert os.listdir(tmp_path) == []


# -- new: this call's own trials ---------------------------------------------------------------------


@pytest.mark.integration
def test_new_counts_the_trials_this_call_trained_not_other_workers(monkeypatch, tmp_path):
    """While this call trains its first trial another worker completes one in the same study: the
    study reaches its target with it, and ``new`` says 2 (this call's), not 3."""
    from sweeper.execution import runner
    from tests.sweeper.fake_trainer import fake_train

    url = f"sqlite:///{tmp_path / 's.db'}"
    others: list[int] = []

    def train(configs, seeds, *args, **kwargs):
        if (
            not others
        ):  # another worker's trial, told COMPLETE meanwhile (as a second machine would)
            study = optuna.load_study(study_name="cartpole/baseline", storage=url)
            trial = optuna.trial.create_trial(
                value=1.0,
                params={},
                distributions={},
                user_attrs={"owner": "a worker on another machine"},
            )
            study.add_trial(trial)
            others.append(trial.number)
        return fake_train(configs, seeds, *args, **kwargs)

    monkeypatch.setattr(runner, "train", train)
    doc = sw.baseline("cartpole", trials=3, preset="smoke", overrides=TINY, storage=url)
    assert (doc["complete"], doc["target"], doc["new"]) == (3, 3, 2)
    again = sw.baseline("cartpole", trials=3, preset="smoke", overrides=TINY, storage=url)
    assert again["new"] == 0
    code, out = invoke(
        *with_sets("baseline", "--task", "cartpole", "--trials", "4", *SMOKE, "--storage", url)
    )
    assert code == 0 and "4/4 complete trials, 1 new" in out, out
