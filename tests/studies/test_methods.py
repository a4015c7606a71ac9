"""The methods registry: a new method is an entry there, and flows through everything else."""

import json
import subprocess
import sys

import optuna
import pytest

from studies import methods as M
from studies.hparams import BASELINE_OUTER, BY_NAME, OUTER_NAMES
from tests.sweeper.workers import REPO, env

# a throwaway method: a registry entry only (outer-LR's rule on two points of its own)
THROWAWAY = """
import sys
import studies.methods as M
from studies.search_space import Grid
M.register(M.Method("outer-lr-small", "Outer-LR small", "#CC79A7", ("outer_lr",), {"outer_lr": 0.5},
                    Grid("outer-lr-small", (("outer_lr", (0.5, 0.6)),))))
from tests.sweeper import fake_trainer
fake_trainer.install()
from sweeper.commands.app import main
main(sys.argv[1:])
"""


def test_every_method_names_its_outer_hyperparameters_and_grid():
    assert M.METHODS[0] == M.BASELINE and not M.get(M.BASELINE).is_outer
    for m in M.REGISTRY:
        assert set(m.outer) <= set(OUTER_NAMES) and set(m.axes) <= set(m.outer), m.name
        assert set(m.defaults) <= set(m.outer) and m.colour.startswith("#") and m.label
        assert set(m.fixed) <= set(OUTER_NAMES) and not set(m.fixed) & set(m.outer), m.name
        assert m.is_outer == (m.name in M.GRIDS)
        if m.grid is not None:
            assert 40 <= len(m.grid.points()) <= 100, m.name  # the paper's grid sizes
            for name, values in m.grid.axes:
                assert all(BY_NAME[name].validate(v) == v for v in values), (m.name, name)
    assert len({m.colour for m in M.REGISTRY}) == len(M.REGISTRY)
    with pytest.raises(KeyError, match="allowed: baseline"):
        M.get("outer-lamb")
    with pytest.raises(ValueError, match="exists already"):
        M.register(M.REGISTRY[1])


def test_the_protocol_is_the_papers_and_the_adaptive_methods_are_opt_in():
    assert M.PROTOCOL_METHODS == ("baseline", "outer-lr", "outer-nesterov", "biased-init")
    assert M.PROTOCOL_OUTER == M.PROTOCOL_METHODS[1:]
    assert {m: len(g.points()) for m, g in M.PROTOCOL_GRIDS.items()} == {
        "outer-lr": 40,
        "outer-nesterov": 90,
        "biased-init": 100,
    }
    assert set(M.METHODS) - set(M.PROTOCOL_METHODS) == {"outer-adam", "outer-rmsprop"}
    assert {"outer-adam", "outer-rmsprop"} <= set(M.GRIDS)  # `sweeper grid outer-adam` runs them
    assert {m: len(M.GRIDS[m].points()) for m in ("outer-adam", "outer-rmsprop")} == {
        "outer-adam": 90,
        "outer-rmsprop": 70,
    }


def test_the_adaptive_methods_fix_sigma_to_0_and_own_their_rates():
    adam = M.outer_values("outer-adam")
    assert adam == dict(BASELINE_OUTER, outer_lr=0.0, adam_lr=5e-3, adam_b1=0.9, adam_b2=0.99)
    assert M.outer_values("outer-rmsprop", {"rmsprop_decay": 0.5, "outer_reset_every": 10}) == dict(
        BASELINE_OUTER, outer_lr=0.0, rmsprop_lr=5e-3, rmsprop_decay=0.5, outer_reset_every=10
    )
    # sigma is theirs to hold at 0, not to move; at its fixed value an override is accepted
    assert M.outer_values("outer-adam", {"outer_lr": 0.0})["outer_lr"] == 0.0
    with pytest.raises(
        ValueError,
        match="outer_lr=1 does not belong to method 'outer-adam' \\(its fixed value 0\\)",
    ):
        M.outer_values("outer-adam", {"outer_lr": 1.0})
    with pytest.raises(
        ValueError, match="adam_lr=0.001 does not belong to method 'outer-rmsprop'.*outer-adam"
    ):
        M.outer_values("outer-rmsprop", {"adam_lr": 1e-3})
    # sigma = 0 is valid for the rule, but no step at all for the methods whose step is the SGD step
    assert BY_NAME["outer_lr"].validate(0.0) == 0.0
    for method in ("outer-lr", "outer-nesterov"):
        with pytest.raises(ValueError, match="outer_lr=0 is no outer step"):
            M.outer_values(method, {"outer_lr": 0.0})
    # the reset belongs to the methods with outer buffers
    assert [m.name for m in M.REGISTRY if "outer_reset_every" in m.outer] == [
        "outer-nesterov",
        "outer-adam",
        "outer-rmsprop",
    ]
    with pytest.raises(ValueError, match="does not belong to method 'outer-lr'"):
        M.outer_values("outer-lr", {"outer_reset_every": 5})


def test_register_refuses_a_value_both_fixed_and_free():
    with pytest.raises(ValueError, match="both fixed and its own"):
        M.register(M.Method("outer-x", "X", "#000000", ("outer_lr",), fixed={"outer_lr": 0.0}))
    with pytest.raises(ValueError, match="no outer hyperparameters"):
        M.register(M.Method("outer-y", "Y", "#000000", (), fixed={"actor_lr": 0.0}))


def sweeper(*args):
    out = subprocess.run(
        [sys.executable, "-c", THROWAWAY, *args],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    return out.returncode, out.stdout + out.stderr


@pytest.mark.integration
def test_a_registry_entry_alone_flows_through_a_sweep_the_report_and_the_exports(tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = sweeper(
        "pipeline",
        "--task",
        "cartpole",
        "--preset",
        "smoke",
        "--trials",
        "3",
        "--freeze-at",
        "3",
        "--seeds",
        "4",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0, out
    study = optuna.load_study(study_name="cartpole/outer-lr-small", storage=url)
    assert sorted(t.params["outer_lr"] for t in study.get_trials()) == [0.5, 0.6]
    code, out = sweeper(
        "report", "--out", str(tmp_path / "report"), "--reps", "10", "--storage", url
    )
    assert code == 0, out
    report = tmp_path / "report"
    assert (report / "figures" / "sensitivity_outer-lr-small_sanity.png").exists()
    assert "Outer-LR small" in (report / "index.html").read_text()
    code, out = sweeper(
        "export", str(tmp_path / "e.json"), "--format", "marl-eval", "--storage", url
    )
    assert code == 0, out
    data = json.loads((tmp_path / "e.json").read_text())
    assert "outer-lr-small" in data["sanity"]["cartpole"]
    code, out = sweeper("export", str(tmp_path / "e.db"), "--storage", url)
    assert code == 0, out
    names = {s.study_name for s in optuna.get_all_study_summaries(f"sqlite:///{tmp_path / 'e.db'}")}
    assert "cartpole/outer-lr-small" in names
