"""The red-team findings, one test each: what an attack did before its fix, and what must hold now.

Instant fake trainer (``tests/sweeper/fake_trainer.py``), on SQLite and on a real PostgreSQL where
the finding is about concurrent commands or the server.
"""

from __future__ import annotations

import time

import optuna
import pytest

import db
from db.results import canonical_json
from studies import search_space as S
from tests.sweeper.workers import SMOKE, finish, rows, run, spawn

BASELINE = "cartpole/baseline"


@pytest.fixture
def pg(postgres):
    return postgres.create_database()


def best_of(url: str, n: int) -> int:
    done = [t for t in optuna.load_study(study_name=BASELINE, storage=db.resolve_url(url)).get_trials()
            if t.value is not None]
    first = sorted(done, key=lambda t: t.number)[:n]
    return max(first, key=lambda t: t.value).number


# ----------------------------------------------------------------------------- H-1


def test_h1_two_finals_with_different_choices_never_mix_configurations(pg):
    """Two ``final`` commands whose --trials choose different baseline trials, the second started
    inside the first's capacity measurement: one trains, the other is refused, and every final
    agent has the configuration the record names. A top-up with the other choice is refused."""
    code, out = run("baseline", *SMOKE, "--trials", "20", "--storage", pg)
    assert code == 0, out
    assert best_of(pg, 3) != best_of(pg, 20)  # the two choices differ
    final = ["final", "--task", "cartpole", "--method", "baseline", "--seeds", "8", "--storage", pg, "--quiet"]
    first = spawn(*final, "--trials", "3", FAKE_CAPACITY_SECONDS=5, FAKE_TRAIN_SECONDS=0.5)
    time.sleep(2)
    second = spawn(*final, "--trials", "20", FAKE_CAPACITY_SECONDS=5, FAKE_TRAIN_SECONDS=0.5)
    results = finish([first, second])
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    refused = next(out for code, out in results if code == 2)
    assert "are trained with the configuration of" in refused, refused
    study = optuna.load_study(study_name=BASELINE, storage=db.resolve_url(pg))
    record = study.user_attrs["final_config"]
    finals = rows(pg, phase="final")
    assert sorted(finals.seed) == [S.FINAL_SEED_START + i for i in range(8)]
    stored = {canonical_json(h) for h in finals.hyperparameters}
    assert stored == {canonical_json(record["hyperparameters"])}, record["source"]
    winner = 3 if results[0][0] == 0 else 20
    assert record["source"].endswith(f"trial {best_of(pg, winner)}")
    # a top-up of more seeds with the other choice is refused too, and adds nothing
    other = 20 if winner == 3 else 3
    code, out = run(*final[:6], "16", *final[7:], "--trials", str(other))
    assert code == 2 and "are trained with the configuration of" in out, out
    assert len(rows(pg, phase="final")) == 8


def test_h1_finals_already_holding_two_configurations_are_refused_and_named(tmp_path):
    """Finals mixed by an older version or an import: ``final`` refuses to top them up, and says so."""
    import json
    import sqlite3

    path = tmp_path / "mixed.db"
    url = f"sqlite:///{path}"
    assert run("baseline", *SMOKE, "--trials", "3", "--storage", url)[0] == 0
    final = ["final", "--task", "cartpole", "--method", "baseline", "--trials", "3", "--storage", url, "--quiet"]
    assert run(*final, "--seeds", "4")[0] == 0
    con = sqlite3.connect(path)
    with con:
        rid, hp = con.execute("SELECT id, hyperparameters FROM runs WHERE phase = 'final' LIMIT 1").fetchone()
        con.execute("UPDATE runs SET hyperparameters = ? WHERE id = ?",
                    (json.dumps(dict(json.loads(hp), actor_lr=0.5)), rid))
    con.close()
    code, out = run(*final, "--seeds", "8")
    assert code == 2 and "hold 2 configurations" in out, out
    assert len(rows(url, phase="final")) == 4
