"""The methods registry: a new method is an entry there, and flows through everything else."""

import json
import subprocess
import sys

import optuna
import pytest

from studies import methods as M
from studies.hparams import OUTER_NAMES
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
        assert m.is_outer == (m.name in M.GRIDS)
    with pytest.raises(KeyError, match="allowed: baseline"):
        M.get("outer-adam")
    with pytest.raises(ValueError, match="exists already"):
        M.register(M.REGISTRY[1])


def sweeper(*args):
    out = subprocess.run([sys.executable, "-c", THROWAWAY, *args], cwd=REPO, env=env(), capture_output=True,
                         text=True, timeout=600)
    return out.returncode, out.stdout + out.stderr


def test_a_registry_entry_alone_flows_through_a_sweep_the_report_and_the_exports(tmp_path):
    url = f"sqlite:///{tmp_path / 's.db'}"
    code, out = sweeper("pipeline", "--task", "cartpole", "--preset", "smoke", "--trials", "3", "--freeze-at", "3",
                        "--seeds", "4", "--storage", url, "--quiet")
    assert code == 0, out
    study = optuna.load_study(study_name="cartpole/outer-lr-small", storage=url)
    assert sorted(t.params["outer_lr"] for t in study.get_trials()) == [0.5, 0.6]
    code, out = sweeper("report", "--out", str(tmp_path / "report"), "--reps", "10", "--storage", url)
    assert code == 0, out
    report = tmp_path / "report"
    assert (report / "figures" / "sensitivity_outer-lr-small_sanity.png").exists()
    assert "Outer-LR small" in (report / "index.html").read_text()
    code, out = sweeper("export", str(tmp_path / "e.json"), "--format", "marl-eval", "--storage", url)
    assert code == 0, out
    data = json.loads((tmp_path / "e.json").read_text())
    assert "outer-lr-small" in data["sanity"]["cartpole"]
    code, out = sweeper("export", str(tmp_path / "e.db"), "--storage", url)
    assert code == 0, out
    names = {s.study_name for s in optuna.get_all_study_summaries(f"sqlite:///{tmp_path / 'e.db'}")}
    assert "cartpole/outer-lr-small" in names
