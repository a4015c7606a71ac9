"""TensorBoard runs of the stored agents (``$SWEEPER_TENSORBOARD``), read back with TensorBoard's
own reader: one run per agent of a whole smoke pipeline (the instant fake trainer) and of
``train``, with the curve and final return the storage holds; bad settings refused at once."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

import db
import sweeper.api as sw
from sweeper import trackers
from tests.sweeper.conftest import TINY_SETS
from tests.unavailable import unavailable

TINY = {s.split("=")[0]: int(s.split("=")[1]) for s in TINY_SETS}


def _accumulator():
    try:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    except ImportError:
        unavailable("tensorboard is not installed (the test extra has it)")
    return EventAccumulator


def read_run(path: Path) -> tuple[list[tuple[int, float]], list[tuple[int, float]], dict]:
    """``(eval/return points, final_return points, the run text as a dict)`` of one run."""
    acc = _accumulator()(str(path))
    acc.Reload()
    tags = acc.Tags()
    curve = [(e.step, e.value) for e in acc.Scalars(trackers.RETURN_TAG)]
    final = [(e.step, e.value) for e in acc.Scalars(trackers.FINAL_TAG)]
    text_tag = f"{trackers.RUN_TAG}/text_summary"  # tensorboardX's name for a text summary
    assert text_tag in tags["tensors"], tags
    (text,) = acc.Tensors(text_tag)
    body = text.tensor_proto.string_val[0].decode()
    return curve, final, json.loads(body.removeprefix("```json\n").removesuffix("\n```"))


def runs_under(root: Path) -> list[Path]:
    return sorted({p.parent for p in root.rglob("events.out.tfevents.*")})


def test_an_agent_is_one_run_with_its_curve_final_return_and_names(tmp_path):
    _accumulator()
    record = db.RunRecord(
        study_name="cartpole/baseline",
        trial_number=3,
        task="cartpole",
        suite="gymnax",
        method="baseline",
        phase="sweep",
        seed=21,
        hyperparameters={"actor_lr": 1e-3},
        total_timesteps=300,
        final_return=7.5,
        status="ok",
        wall_seconds=1.0,
        evaluations=((100, 1.0), (200, math.nan), (300, 4.0)),
    )
    trackers.write(tmp_path, [record])
    (run,) = runs_under(tmp_path)
    assert run == tmp_path / "cartpole_baseline" / "trial-0003" / "seed-21"
    curve, final, facts = read_run(run)
    assert curve == [(100, 1.0), (300, 4.0)]  # a non-finite evaluation is left out
    assert final == [(300, 7.5)]
    assert facts["study"] == "cartpole/baseline" and facts["trial"] == 3 and facts["seed"] == 21
    assert facts["hyperparameters"] == {"actor_lr": 1e-3}


@pytest.mark.parametrize("name", ["..", "../up", "/abs/olute", "a b\\c"])
def test_a_study_name_never_leaves_the_directory(name):
    record = db.RunRecord(
        study_name=name,
        task="cartpole",
        suite="gymnax",
        method="baseline",
        phase="final",
        seed=1,
        hyperparameters={},
        total_timesteps=1,
        final_return=1.0,
        status="ok",
        wall_seconds=0.0,
    )
    path = trackers.run_path(record, "")
    assert not path.is_absolute() and ".." not in path.parts and len(path.parts) == 2


@pytest.mark.integration
def test_every_agent_of_a_smoke_pipeline_is_a_run_with_the_stored_curve(
    fake, tmp_path, monkeypatch
):
    _accumulator()
    root = tmp_path / "tb"
    monkeypatch.setenv(trackers.TENSORBOARD_ENV, str(root))
    url = f"sqlite:///{tmp_path / 'p.db'}"
    sw.pipeline(
        "cartpole", preset="smoke", trials=2, freeze_at=2, seeds=2, overrides=TINY, storage=url
    )
    results = db.ResultsDB.open(url, create=False)
    try:
        runs = results.runs_frame()
        evaluations = results.evaluations_frame()
    finally:
        results.close()
    assert set(runs["phase"]) == {"sweep", "final"}
    found = runs_under(root)
    assert len(found) == len(runs)
    for row in runs.itertuples():
        trial = None if pd.isna(row.trial_number) else int(row.trial_number)
        path = root / trackers.run_path(
            db.RunRecord(
                study_name=row.study_name,
                trial_number=trial,
                task=row.task,
                suite=row.suite,
                method=row.method,
                phase=row.phase,
                seed=row.seed,
                hyperparameters={},
                total_timesteps=row.total_timesteps,
                final_return=None,
                status=row.status,
                wall_seconds=0.0,
            ),
            "",
        )
        curve, final, facts = read_run(path)
        stored = evaluations[evaluations["run_id"] == row.id]
        assert curve == [
            (int(s), pytest.approx(v)) for s, v in zip(stored["step"], stored["mean_return"])
        ]
        assert final == [(row.total_timesteps, pytest.approx(row.final_return))]
        assert (facts["study"], facts["seed"], facts["method"]) == (
            row.study_name,
            row.seed,
            row.method,
        )


def test_train_writes_its_agents_and_a_bad_directory_is_refused(fake, cli, tmp_path, monkeypatch):
    _accumulator()
    root = tmp_path / "tb"
    monkeypatch.setenv(trackers.TENSORBOARD_ENV, str(root))
    args = ["train", "--task", "cartpole", "--preset", "smoke", "--seeds", "2", "--no-record"]
    for s in TINY_SETS:
        args += ["--set", s]
    code, msg = cli(*args, "--quiet")
    assert code == 0, msg
    found = runs_under(root)
    assert len(found) == 2, found
    assert all(p.parts[-3] == "adhoc" for p in found)
    for path in found:
        curve, final, facts = read_run(path)
        assert curve and final and facts["phase"] == "adhoc" and facts["task"] == "cartpole"

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(trackers.TENSORBOARD_ENV, str(blocker / "tb"))
    code, msg = cli(*args)
    assert code == 2 and trackers.TENSORBOARD_ENV in msg and "cannot be made" in msg, msg
    assert len(msg.strip().splitlines()) == 1


def test_every_command_refuses_a_directory_it_cannot_make_before_any_work(
    tmp_path, monkeypatch, capsys
):
    from sweeper.commands import app

    monkeypatch.setattr(app, "install_signal_handlers", lambda: None)  # this process is pytest's
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(trackers.TENSORBOARD_ENV, str(blocker / "tb"))
    with pytest.raises(SystemExit) as exit_:
        app.main(["status", "--storage", f"sqlite:///{tmp_path / 'never.db'}"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "allowed: a directory" in err, err
    assert not (tmp_path / "never.db").exists()


def test_agents_stored_from_a_pending_file_are_tracked_when_stored(fake, tmp_path, monkeypatch):
    _accumulator()
    from sweeper.errors import SweepError
    from sweeper.execution import jobs

    root = tmp_path / "tb"
    monkeypatch.setenv(trackers.TENSORBOARD_ENV, str(root))
    monkeypatch.setenv("SWEEPER_PENDING", str(tmp_path / "pending"))
    monkeypatch.setattr(jobs, "WRITE_RETRIES", 1)
    monkeypatch.setattr(jobs.time, "sleep", lambda s: None)
    real, calls = db.LeaseStore.commit, []

    def refuse_first(self, keys, owner, records):
        calls.append(keys)
        if len(calls) == 1:
            raise db.StorageError("could not store runs (the server went away)")
        return real(self, keys, owner, records)

    monkeypatch.setattr(db.LeaseStore, "commit", refuse_first)
    url = f"sqlite:///{tmp_path / 'p.db'}"
    with pytest.raises(SweepError, match="kept in"):
        sw.baseline("cartpole", trials=1, preset="smoke", overrides=TINY, storage=url)
    assert runs_under(root) == []  # not stored yet: not tracked
    sw.baseline("cartpole", trials=1, preset="smoke", overrides=TINY, storage=url)
    results = db.ResultsDB.open(url, create=False)
    try:
        stored = len(results.runs_frame())
    finally:
        results.close()
    assert stored > 0 and len(runs_under(root)) == stored
