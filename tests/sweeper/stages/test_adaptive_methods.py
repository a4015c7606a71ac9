"""Outer-Adam and outer-RMSProp (issue 26) are opt-in: the pipeline (the paper's protocol) does not
run them; ``sweeper grid METHOD`` and ``sweeper final --method METHOD`` do, on the frozen base."""

import optuna
import pytest

import db
from studies import methods as M
from studies.hparams import BASELINE_OUTER
from tests.sweeper.conftest import with_sets

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands


def runs(url, **kw):
    with db.ResultsDB.open(url, create=False) as r:
        return r.runs_frame(**kw)


def test_the_pipeline_runs_the_protocol_and_the_adaptive_grids_run_by_name(cli, fake, tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = cli(
        *with_sets(
            "pipeline",
            "--task",
            "cartpole",
            "--preset",
            "smoke",
            "--trials",
            "2",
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
    names = {s.study_name for s in optuna.get_all_study_summaries(url)}
    assert names == {f"cartpole/{m}" for m in M.PROTOCOL_METHODS}
    assert set(runs(url, phase="final")["method"]) == set(M.PROTOCOL_METHODS)

    for method, rate, axes in (
        ("outer-adam", "adam_lr", ("adam_lr", "adam_b1")),
        ("outer-rmsprop", "rmsprop_lr", ("rmsprop_lr", "rmsprop_decay")),
    ):
        code, out = cli(
            "grid", method, "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"
        )
        assert code == 0, out
        df = runs(url, study_name=f"cartpole/{method}", phase="sweep")
        points = M.GRIDS[method].points()
        assert len(df) == 4 * len(points)
        assert sorted({tuple(hp[a] for a in axes) for hp in df.hyperparameters}) == sorted(
            tuple(p[a] for a in axes) for p in points
        )
        for hp in (
            df.hyperparameters
        ):  # no SGD step; every other outer value the method's default or baseline
            assert hp["outer_lr"] == 0.0 and hp[rate] > 0
            fixed = dict(BASELINE_OUTER, outer_lr=0.0, **M.get(method).defaults)
            assert {k: hp[k] for k in BASELINE_OUTER if k not in axes} == {
                k: v for k, v in fixed.items() if k not in axes
            }
        code, out = cli(
            "final",
            "--task",
            "cartpole",
            "--method",
            method,
            "--seeds",
            "2",
            "--trials",
            "2",
            "--storage",
            url,
            "--quiet",
        )
        assert code == 0, out
    finals = runs(url, phase="final")
    assert finals.groupby("method").size().to_dict() == {m: 2 for m in M.METHODS}
    # `final --method all` is the protocol's: it adds nothing and leaves the opt-in finals as they are
    code, out = cli(
        "final",
        "--task",
        "cartpole",
        "--method",
        "all",
        "--seeds",
        "2",
        "--trials",
        "2",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0, out
    assert len(runs(url, phase="final")) == 2 * len(M.METHODS)
