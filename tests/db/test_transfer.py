"""export_results / import_results, and the results tables living next to Optuna's."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import optuna
import pandas as pd
import pytest

from db import ImportSummary, ResultsDB, StorageError, export_results, import_results
from tests.db.conftest import RecordFactory

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _fill(rdb: ResultsDB, make_record: RecordFactory) -> None:
    rdb.add_runs([make_record(trial_number=t, seed=s) for t in (0, 1) for s in (1, 2)])
    rdb.add_runs(
        [
            make_record(
                task="ant",
                study_name="ant/outer-lr",
                method="outer-lr",
                seed=9,
                hyperparameters={"outer_lr": 1.6, "gamma": 0.99},
            )
        ]
    )
    rdb.add_runs(
        [
            make_record(
                phase="final",
                study_name=None,
                trial_number=None,
                seed=20001,
                final_return=float("nan"),
                status="diverged",
                evaluations=((1000, None),),
            )
        ]
    )


def _runs_and_evals(rdb: ResultsDB) -> tuple[pd.DataFrame, list[tuple]]:
    """Runs without ids, and evaluations keyed by the run's position instead of its id."""
    runs = rdb.runs_frame()
    position = {run_id: i for i, run_id in enumerate(runs["id"])}
    evals = [
        (position[r], s, m)
        for r, s, m in rdb.evaluations_frame().itertuples(index=False, name=None)
    ]
    return runs.drop(columns="id"), evals


def _equal_evals(a: list[tuple], b: list[tuple]) -> bool:
    same = lambda x, y: (pd.isna(x) and pd.isna(y)) or x == y  # noqa: E731
    return len(a) == len(b) and all(all(same(x, y) for x, y in zip(p, q)) for p, q in zip(a, b))


def _optuna_study(path: Path, name: str = "hopper/baseline") -> None:
    study = optuna.create_study(storage=f"sqlite:///{path}", study_name=name, direction="maximize")
    study.optimize(lambda trial: trial.suggest_float("x", 0.0, 1.0), n_trials=2)


def test_export_then_import_gives_identical_runs_and_evaluations(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    _fill(results_db, make_record)
    exported = tmp_path / "share" / "export.db"
    assert export_results(results_db, str(exported), tasks=None) == 6
    with ResultsDB.open(str(tmp_path / "other.db")) as other:
        summary = import_results(str(exported), other)
        assert summary == ImportSummary(added=6, skipped=0, missing_results_tables=False)
        src_runs, src_evals = _runs_and_evals(results_db)
        dst_runs, dst_evals = _runs_and_evals(other)
    pd.testing.assert_frame_equal(src_runs, dst_runs)
    assert _equal_evals(src_evals, dst_evals) and len(src_evals) == 11


def test_export_keeps_ids_and_filters_tasks(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    _fill(results_db, make_record)
    exported = tmp_path / "ant.db"
    assert export_results(results_db, str(exported), tasks=["ant"]) == 1
    with ResultsDB.open(str(exported), create=False) as rdb:
        runs = rdb.runs_frame()
        assert runs["task"].tolist() == ["ant"]
        assert runs["id"].tolist() == results_db.runs_frame(task="ant")["id"].tolist()
        assert rdb.evaluations_frame()["run_id"].tolist() == runs["id"].tolist() * 2
    with pytest.raises(TypeError, match="not the string"):
        export_results(results_db, str(tmp_path / "x.db"), tasks="ant")  # type: ignore[arg-type]


def test_importing_twice_adds_nothing(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    _fill(results_db, make_record)
    exported = tmp_path / "export.db"
    export_results(results_db, str(exported), tasks=None)
    with ResultsDB.open(str(tmp_path / "merged.db")) as merged:
        merged.add_runs([make_record(seed=555)])  # a run of its own survives the merge
        first = import_results(str(exported), merged)
        before = exported.read_bytes()
        second = import_results(str(exported), merged)
        assert exported.read_bytes() == before  # the source is opened read-only
        assert (first.added, first.skipped) == (6, 0)
        assert (second.added, second.skipped, second.missing_results_tables) == (0, 6, False)
        assert merged.count_runs() == 7
        assert len(merged.evaluations_frame()) == 11 + 2


def test_import_distinguishes_runs_by_hyperparameters_and_created_at(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    adhoc = dict(
        study_name=None, trial_number=None, phase="adhoc"
    )  # no unique key: only the natural key decides
    results_db.add_runs([make_record(seed=1, **adhoc)])
    exported = tmp_path / "export.db"
    export_results(results_db, str(exported))
    with ResultsDB.open(str(tmp_path / "dst.db")) as dst:
        base = make_record(seed=1, **adhoc)
        dst.add_runs(
            [
                make_record(
                    seed=1, hyperparameters={**base.hyperparameters, "gamma": 0.98}, **adhoc
                ),
                make_record(seed=1, created_at=base.created_at.replace(microsecond=0), **adhoc),
            ]
        )
        assert import_results(str(exported), dst).added == 1
        # the same hyperparameters in another key order are the same run
        dst.add_runs(
            [
                make_record(
                    seed=2,
                    hyperparameters=dict(reversed(list(base.hyperparameters.items()))),
                    **adhoc,
                )
            ]
        )
        results_db.add_runs([make_record(seed=2, **adhoc)])
        again = tmp_path / "again.db"
        export_results(results_db, str(again))
        assert import_results(str(again), dst) == ImportSummary(added=0, skipped=2)


def test_import_of_another_run_on_a_stored_trial_seed_writes_nothing(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    results_db.add_runs([make_record(seed=1), make_record(seed=3)])
    exported = tmp_path / "export.db"
    export_results(results_db, str(exported))
    with ResultsDB.open(str(tmp_path / "dst.db")) as dst:
        dst.add_runs(
            [make_record(seed=1, hyperparameters={"gamma": 0.5})]
        )  # the same trial and seed, other content
        with pytest.raises(StorageError, match="nothing written"):
            import_results(str(exported), dst)
        assert dst.count_runs() == 1


def test_import_of_a_plain_optuna_storage_reports_missing_tables(
    results_db: ResultsDB, tmp_path: Path
) -> None:
    plain = tmp_path / "optuna_only.db"
    _optuna_study(plain)
    before = plain.read_bytes()
    assert import_results(str(plain), results_db) == ImportSummary(
        0, 0, missing_results_tables=True
    )
    assert plain.read_bytes() == before
    assert results_db.count_runs() == 0


def test_import_refuses_non_databases(results_db: ResultsDB, tmp_path: Path) -> None:
    text = tmp_path / "export.db"
    text.write_text("id,task\n1,hopper\n")
    with pytest.raises(StorageError, match="not an SQLite database"):
        import_results(str(text), results_db)
    with pytest.raises(StorageError, match="does not exist"):
        import_results(str(tmp_path / "missing.db"), results_db)
    assert text.read_text() == "id,task\n1,hopper\n" and not (tmp_path / "missing.db").exists()


def test_export_refuses_a_file_that_already_holds_runs(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    _fill(results_db, make_record)
    exported = tmp_path / "export.db"
    export_results(results_db, str(exported))
    with pytest.raises(StorageError, match="already holds 6 runs"):
        export_results(results_db, str(exported))
    with pytest.raises(StorageError, match="source database itself"):
        export_results(results_db, results_db.url)
    with ResultsDB.open(str(exported), create=False) as rdb:
        assert rdb.count_runs() == 6


@pytest.mark.integration
def test_results_and_optuna_share_one_file(make_record: RecordFactory, tmp_path: Path) -> None:
    path = tmp_path / "shared.db"
    _optuna_study(path)  # Optuna first ...
    with ResultsDB.open(f"sqlite:///{path}") as rdb:
        rdb.add_runs([make_record(trial_number=0, seed=s) for s in (1, 2)])
        _optuna_study(path, name="ant/baseline")  # ... and again with the results tables present
        assert rdb.count_runs(study_name="hopper/baseline", trial_number=0) == 2
    study = optuna.load_study(study_name="hopper/baseline", storage=f"sqlite:///{path}")
    assert len(study.trials) == 2
    assert {s.study_name for s in optuna.get_all_study_summaries(f"sqlite:///{path}")} == {
        "hopper/baseline",
        "ant/baseline",
    }
    with sqlite3.connect(path) as conn:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"runs", "evaluations", "schema_meta", "studies", "trials"} <= tables


@pytest.mark.integration
def test_export_next_to_copied_optuna_studies(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    """The sharing flow: copy the studies into a new file, export the results next to them, import."""
    src_optuna = tmp_path / "optuna_src.db"
    _optuna_study(src_optuna)
    _fill(results_db, make_record)
    shared = tmp_path / "shared.db"
    optuna.copy_study(
        from_study_name="hopper/baseline",
        from_storage=f"sqlite:///{src_optuna}",
        to_storage=f"sqlite:///{shared}",
    )
    assert export_results(results_db, str(shared), tasks=["hopper"]) == 5
    assert (
        len(optuna.load_study(study_name="hopper/baseline", storage=f"sqlite:///{shared}").trials)
        == 2
    )
    with ResultsDB.open(str(tmp_path / "elsewhere.db")) as elsewhere:
        assert import_results(str(shared), elsewhere).added == 5
        assert set(elsewhere.runs_frame()["task"]) == {"hopper"}


def test_failed_export_leaves_no_new_file(results_db: ResultsDB, tmp_path: Path) -> None:
    target = tmp_path / "afile"
    target.write_text("x")
    with pytest.raises(StorageError, match="cannot create directory"):
        export_results(results_db, str(target / "export.db"))
    assert target.read_text() == "x"


@pytest.mark.integration
def test_export_failing_midway_writes_nothing(
    results_db: ResultsDB,
    make_record: RecordFactory,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sqlalchemy.exc

    import db.transfer

    _fill(results_db, make_record)
    real_insert = db.transfer.insert_runs
    calls = []

    def failing_insert(session, rows, evaluations):  # type: ignore[no-untyped-def]
        calls.append(len(rows))
        real_insert(session, rows, evaluations)  # the rows are written, then the batch fails
        raise sqlalchemy.exc.OperationalError("INSERT", {}, Exception("disk I/O error"))

    monkeypatch.setattr(db.transfer, "insert_runs", failing_insert)
    new_file = tmp_path / "new.db"
    with pytest.raises(StorageError, match="nothing written.*disk I/O error"):
        export_results(results_db, str(new_file))
    assert calls == [6] and not new_file.exists()  # a file the export created is removed

    with_studies = tmp_path / "with_studies.db"
    _optuna_study(with_studies)
    with pytest.raises(StorageError):
        export_results(results_db, str(with_studies))
    monkeypatch.undo()
    with ResultsDB.open(str(with_studies), create=False) as rdb:
        assert rdb.count_runs() == 0 and len(rdb.evaluations_frame()) == 0
    assert (
        len(
            optuna.load_study(
                study_name="hopper/baseline", storage=f"sqlite:///{with_studies}"
            ).trials
        )
        == 2
    )


@pytest.mark.integration
def test_import_failing_midway_writes_nothing(
    results_db: ResultsDB,
    make_record: RecordFactory,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import sqlalchemy.exc

    import db.transfer

    _fill(results_db, make_record)
    exported = tmp_path / "export.db"
    export_results(results_db, str(exported))
    real_insert = db.transfer.insert_runs

    def failing_insert(session, rows, evaluations):  # type: ignore[no-untyped-def]
        real_insert(session, rows, evaluations)
        raise sqlalchemy.exc.IntegrityError("INSERT", {}, Exception("constraint failed"))

    monkeypatch.setattr(db.transfer, "insert_runs", failing_insert)
    with ResultsDB.open(str(tmp_path / "dst.db")) as dst:
        dst.add_runs([make_record(seed=555)])
        with pytest.raises(StorageError, match=r"could not import .* \(nothing written\)"):
            import_results(str(exported), dst)
        assert dst.count_runs() == 1 and len(dst.evaluations_frame()) == 2


def test_import_refuses_a_newer_schema(
    results_db: ResultsDB, make_record: RecordFactory, tmp_path: Path
) -> None:
    results_db.add_runs([make_record()])
    exported = tmp_path / "export.db"
    export_results(results_db, str(exported))
    with sqlite3.connect(exported) as conn:
        conn.execute("UPDATE schema_meta SET value = '7'")
    with pytest.raises(StorageError, match="schema_version 7, newer"):
        import_results(str(exported), results_db)
    assert results_db.count_runs() == 1


def _rich_study(url: str, name: str, n: int) -> None:
    """A study with every kind of trial fact: params, values, user and system attributes,
    intermediate values, and a FAILed and a RUNNING trial among COMPLETE ones."""
    study = optuna.create_study(
        storage=url,
        study_name=name,
        direction="maximize",
        sampler=optuna.samplers.RandomSampler(seed=1),
    )
    study.set_user_attr("uuid", "u-" + name)
    for i in range(n):
        trial = study.ask()
        x = trial.suggest_float("x", 0.0, 1.0)
        trial.suggest_categorical("k", ["a", "b"])
        trial.set_user_attr("seeds", [i, i + 1])
        trial.storage.set_trial_system_attr(trial._trial_id, "sys", i)
        for step in (0, 10):
            trial.report(x + step, step)
        if i % 11 == 5:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
        elif i != n - 1:
            study.tell(trial, x)


@pytest.mark.integration
@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_export_copies_whole_studies_row_for_row(
    backend: str, tmp_path: Path, request, monkeypatch
) -> None:
    """Studies exported with the runs come out trial for trial as Optuna reads them in the source,
    across more trials than one round of statements (db.optuna_rows.TRIAL_CHUNK, made small here)
    copies."""
    import db.optuna_rows
    from db.storage import resolve_url

    monkeypatch.setattr(db.optuna_rows, "TRIAL_CHUNK", 8)
    url = resolve_url(
        f"sqlite:///{tmp_path / 'src.db'}"
        if backend == "sqlite"
        else request.getfixturevalue("postgres").create_database()
    )
    n = 3 * 8 + 5
    _rich_study(url, "hopper/baseline", n)
    _rich_study(url, "ant/baseline", 3)
    out = tmp_path / "export.db"
    optuna.storages.RDBStorage(f"sqlite:///{out}").engine.dispose()
    with ResultsDB.open(url) as src:
        export_results(src, str(out), studies=["hopper/baseline"])
    names = [s.study_name for s in optuna.get_all_study_summaries(f"sqlite:///{out}")]
    assert names == ["hopper/baseline"]
    a = optuna.load_study(study_name="hopper/baseline", storage=url)
    b = optuna.load_study(study_name="hopper/baseline", storage=f"sqlite:///{out}")
    assert (
        b.user_attrs == a.user_attrs == {"uuid": "u-hopper/baseline"}
        and b.directions == a.directions
    )
    ta, tb = a.get_trials(), b.get_trials()
    assert len(tb) == n
    for x, y in zip(ta, tb):
        assert (
            y.number,
            y.state,
            y.params,
            y.distributions,
            y.values,
            y.user_attrs,
            y.system_attrs,
            y.intermediate_values,
            y.datetime_start,
            y.datetime_complete,
        ) == (
            x.number,
            x.state,
            x.params,
            x.distributions,
            x.values,
            x.user_attrs,
            x.system_attrs,
            x.intermediate_values,
            x.datetime_start,
            x.datetime_complete,
        )
    assert sum(t.state == optuna.trial.TrialState.FAIL for t in tb) == len(range(5, n, 11))
