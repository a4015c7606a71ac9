"""What an import adds to a study under this platform's names, whatever the study's attributes: no
trial without the agents behind it, nothing outside the destination's search space, and no
unfinished trial as work to do (``sweeper.state.merge``: ``check_runs``, ``check_space``,
``copies``).

Instant fake trainer; the forged files are real exports edited with Optuna's own API.
"""

from __future__ import annotations

import optuna
import pytest
from optuna.trial import TrialState

import db
from sweeper.state.studies import recorded_attrs
from tests.sweeper.test_red_team import BASELINE, content, edit, group
from tests.sweeper.workers import SMOKE, run

pytestmark = pytest.mark.integration  # starts processes or servers, or runs whole commands


def _study(path, name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=f"sqlite:///{path}")


@pytest.mark.parametrize("method", ["coopt-outer-lr", "outer-adam"])
def test_a_study_of_a_platform_name_without_a_uuid_brings_no_trial_without_its_agents(
    tmp_path, method
):
    """Another group's study under one of this platform's names and no ``uuid``: its COMPLETE
    trial at 1e9 with no agents is refused, and nothing is written."""
    ours, shared = group(tmp_path, "ours", 0)
    forged = optuna.create_study(
        study_name=f"cartpole/{method}", storage=f"sqlite:///{shared}", direction="maximize"
    )
    for key in recorded_attrs(forged.study_name):  # every recorded attribute, but no uuid
        forged.set_user_attr(
            key, {"task": "cartpole", "method": method, "preset": "smoke"}.get(key, [])
        )
    forged.add_trial(optuna.trial.create_trial(value=1e9, user_attrs={"seeds": [0, 1, 2, 3]}))
    before = content(ours)
    code, out = run("import", str(shared), "--storage", ours)
    assert code == 2 and f"study 'cartpole/{method}'" in out and "nothing was imported" in out, out
    assert "agents behind it" in out, out
    assert content(ours) == before
    assert f"cartpole/{method}" not in content(ours)[0]


def test_a_file_with_your_uuid_cannot_queue_trials_outside_the_search_space(tmp_path):
    """WAITING trials with fixed parameters out of range (``actor_lr`` 0.9) or unknown to the
    space: refused, nothing written, and the next baseline trains only its own trials."""
    ours, shared = group(tmp_path, "ours", 0)
    study = _study(shared, BASELINE)
    study.enqueue_trial({"actor_lr": 0.9})
    before = content(ours)
    code, out = run("import", str(shared), "--storage", ours)
    assert code == 2 and "actor_lr = 0.9 is outside the search space" in out, out
    assert content(ours) == before


def test_a_queued_trial_of_an_unknown_parameter_is_refused(tmp_path):
    ours, shared = group(tmp_path, "ours", 0)
    _study(shared, BASELINE).enqueue_trial({"log2_num_envs": 14, "outer_lr": 2.0})
    code, out = run("import", str(shared), "--storage", ours)
    assert code == 2 and (
        "not of the study's search space" in out or "outside the search space" in out
    ), out
    assert "nothing was imported" in out, out


def test_unfinished_trials_of_a_file_are_imported_failed_and_never_trained(tmp_path):
    """A WAITING trial inside the space and a RUNNING one: copied FAIL with the reason, without
    runs; the next baseline asks TPE for new trials instead of training them."""
    ours, shared = group(tmp_path, "ours", 0)
    study = _study(shared, BASELINE)
    template = study.get_trials()[0]
    study.enqueue_trial(dict(template.params))
    study.add_trial(
        optuna.trial.create_trial(
            state=TrialState.RUNNING, params=template.params, distributions=template.distributions
        )
    )
    fresh = f"sqlite:///{tmp_path / 'fresh.db'}"
    code, out = run("import", str(shared), "--storage", fresh)
    assert code == 0 and "imported as FAIL" in out, out
    imported = optuna.load_study(study_name=BASELINE, storage=db.resolve_url(fresh)).get_trials()
    states = [t.state for t in imported]
    assert (
        states.count(TrialState.FAIL) == 2
        and TrialState.WAITING not in states
        and TrialState.RUNNING not in states
    )
    assert all(
        "unfinished in the imported file" in t.user_attrs["failure"]
        for t in imported
        if t.state == TrialState.FAIL
    )
    code, out = run("baseline", *SMOKE, "--trials", "4", "--storage", fresh)
    assert code == 0, out
    after = optuna.load_study(study_name=BASELINE, storage=db.resolve_url(fresh)).get_trials()
    assert sum(t.state == TrialState.COMPLETE for t in after) == 4
    assert [t.state for t in after[: len(imported)]] == states  # the FAIL ones stayed FAIL


@pytest.mark.parametrize(
    "column,value,expected",
    [
        (
            "total_timesteps",
            2**63 - 1,
            "total_timesteps 9223372036854775807 is too large; allowed: 0 to 1,000,000,000,000",
        ),
        (
            "diverged_step",
            2**63 - 1,
            "diverged_step 9223372036854775807 is too large; allowed: 0 to 1,000,000,000,000",
        ),
        ("diverged_step", "total_timesteps + 1", "is after its total_timesteps"),
        (
            "wall_seconds",
            1e308,
            "wall_seconds 1e+308 is out of range; allowed: 0 to 100,000,000 seconds",
        ),
        ("wall_seconds", -1.0, "wall_seconds -1.0 is out of range"),
    ],
)
def test_steps_and_seconds_beyond_what_a_run_can_take_are_refused(
    tmp_path, column, value, expected
):
    """``total_timesteps`` and ``diverged_step`` up to 1e12 (a run diverges within its steps),
    ``wall_seconds`` 0 to 1e8: anything else is refused in one line naming the column, the value
    and what is allowed, and nothing is written."""
    _, shared = group(tmp_path, "theirs", 1)
    edit(shared, f"UPDATE runs SET {column} = {value} WHERE id = (SELECT min(id) FROM runs)")
    fresh = f"sqlite:///{tmp_path / 'fresh.db'}"
    code, out = run("import", str(shared), "--storage", fresh)
    assert code == 2 and expected in out, out
    assert len(out.strip().splitlines()) == 1 and "Traceback" not in out
    assert content(fresh) == ({}, [])
