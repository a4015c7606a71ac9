"""`sweeper plan`: the stage counts follow the protocol, the cost model adds up, the calibration is
cached per host, and bad input is refused in one line."""

from __future__ import annotations

import json

import pytest

from studies.presets import PRESETS
from sweeper.config import get_task, parse_sets
from sweeper.cost import calibration as C
from sweeper.cost.plan import _split, plan_pipeline
from sweeper.execution import calibrations as store
from sweeper.execution.calibrations import Calibration
from tests.sweeper.conftest import TINY_SETS

FIXED = {"num_envs": 64, "rollout_length": 16, "num_epochs": 4, "num_minibatches": 4}
CAL = Calibration(
    "breakout",
    "host",
    "cpu x1",
    compile_seconds=20.0,
    train_rate=10_000.0,
    episode_cost=0.01,
    agents=4,
    timesteps=4096,
)


def _paper(workers=1, sets=None, **kw):
    args = dict(trials=600, freeze_at=500, final_seeds=64, chunk=40, workers=workers)
    args.update(kw)
    return plan_pipeline("breakout", PRESETS["paper"], sets or {}, CAL, **args)


def test_paper_stage_counts_follow_the_protocol():
    plan = _paper()
    by = {s.stage: s for s in plan.stages}
    assert [s.agents for s in plan.stages] == [
        2400,
        160,
        360,
        400,
        256,
    ]  # 600x4, (40, 90, 100)x4, 4x64
    assert plan.agents == 3576 and plan.env_steps == 3576 * 10_000_000
    assert by["baseline"].programs == 600  # TPE searches the shapes
    assert (
        by["outer-lr grid"].jobs == 1
        and by["outer-nesterov grid"].jobs == 3
        and by["biased-init grid"].jobs == 3
    )
    assert by["baseline"].eval_episodes == 2400 * (20 * 128 + 1280)


def test_the_cost_model_adds_up_and_workers_share_it():
    one = _paper(sets=FIXED)
    base = one.stages[0]
    assert base.programs == 1
    per_agent = 10_000_000 / CAL.train_rate + (20 * 128 + 1280) * CAL.episode_cost
    assert base.train_seconds + base.eval_seconds == pytest.approx(2400 * per_agent, rel=1e-3)
    assert base.wall_seconds == pytest.approx(
        CAL.compile_seconds + 2400 * per_agent + 600 * 0.5, rel=1e-3
    )
    two = _paper(workers=2, sets=FIXED)
    # two workers take 300 trials each, and compile the one program side by side
    assert two.stages[0].wall_seconds == pytest.approx(
        CAL.compile_seconds + 300 * (4 * per_agent + 0.5), rel=1e-3
    )
    assert two.stages[0].wall_seconds < 0.51 * base.wall_seconds
    assert two.agents == one.agents and two.env_steps == one.env_steps
    # one worker on 2 cores (one XLA device per core) trains and evaluates twice as fast; compiles do not
    wide = _paper(sets=FIXED, cores=2)
    assert wide.stages[0].wall_seconds == pytest.approx(
        CAL.compile_seconds + 2400 * per_agent / 2 + 600 * 0.5, rel=1e-3
    )
    assert (
        _paper(workers=2, sets=FIXED, cores=2).stages[0].wall_seconds == two.stages[0].wall_seconds
    )


def test_with_zero_adds_the_zero_axes():
    plain, zero = _paper(), _paper(with_zero=True)
    assert [s.agents for s in zero.stages][1:4] == [
        160,
        400,
        440,
    ]  # nesterov 10x10, biased-init 11x10
    assert plain.stages[2].agents == 360


def test_auto_chunk_from_the_calibrated_bytes_per_agent():
    from dataclasses import replace

    def plan(cal, workers):
        p = plan_pipeline(
            "breakout",
            PRESETS["paper"],
            {},
            cal,
            trials=600,
            freeze_at=500,
            final_seeds=64,
            chunk=None,
            workers=workers,
        )
        return p, {s.stage: s for s in p.stages}

    gpus = replace(
        CAL,
        device="gpu x2",
        agent_bytes=10 * 2**20,
        budget_bytes=240 * 2**20,
        budget="80% of 300 MiB",
    )
    one, by = plan(gpus, 1)
    # 2 devices x 24 agents of 10 MiB = 12 points of 4 seeds per program: 40 points in 4 jobs
    assert (
        by["outer-lr grid"].jobs == 4
        and by["biased-init grid"].jobs == 9
        and by["finals"].jobs == 6
    )
    assert any("--chunk auto: 12 grid point(s)" in n for n in one.notes)
    _, by = plan(gpus, 2)  # a worker of several has one device: 6 points per program
    assert by["outer-lr grid"].jobs == 7
    # a CPU trains one point per program: a baseline trial's program
    cpu, by = plan(replace(gpus, device="cpu x1"), 1)
    assert (
        by["outer-lr grid"].jobs == 40 and by["outer-lr grid"].programs == 1
    )  # 4 agents, as a trial
    assert any("--chunk auto: 1 grid point(s)" in n for n in cpu.notes)


def test_the_plan_prices_the_compile_level_the_sweep_would_choose():
    from dataclasses import replace

    cal = replace(CAL, low_compile_seconds=12.0, low_train_rate=6_000.0)
    smoke = plan_pipeline(
        "breakout",
        PRESETS["smoke"],
        {},
        cal,
        trials=6,
        freeze_at=3,
        final_seeds=4,
        chunk=1,
        workers=1,
    )
    by = {s.stage: s for s in smoke.stages}
    # a TPE trial's own program, 4 x 4096 steps: 12 + 2.7 s against 20 + 1.6 s
    assert by["baseline"].level == "low" and by["baseline"].compile_seconds == 6 * 12.0
    # the grid's points share one program: 40 x 4 x 4096 steps, 12 + 109 s against 20 + 66 s
    assert by["outer-lr grid"].agents == 160 and by["outer-lr grid"].level == "default"
    assert {s.level for s in _paper().stages} == {"default"}  # and 1e7 steps never are
    fixed = plan_pipeline(
        "breakout",
        PRESETS["smoke"],
        {},
        cal,
        trials=6,
        freeze_at=3,
        final_seeds=4,
        chunk=1,
        workers=1,
        level="default",
    )
    assert {s.level for s in fixed.stages} == {"default"} and fixed.stages[
        0
    ].compile_seconds == 6 * 20.0
    assert fixed.wall_seconds > smoke.wall_seconds


def test_split_mirrors_how_the_grid_hands_out_points():
    assert _split(40, 40, 1) == [40]
    assert _split(40, 40, 2) == [20, 20]
    assert _split(90, 40, 1) == [30, 30, 30]
    assert _split(8, 40, 3) == [3, 3, 2]
    assert sum(_split(100, 7, 4)) == 100


def _seed_cache(monkeypatch, tmp_path, task, sets):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    row = {
        "device": "cpu x1",
        "compile_seconds": 20.0,
        "train_rate": 10_000.0,
        "episode_cost": 0.01,
        "agents": 4,
        "timesteps": 4096,
        "agent_bytes": 10 * 2**20,
        "budget_bytes": 20 * 2**20,
        "budget": "test",
        "low_compile_seconds": 12.0,
        "low_train_rate": 6_000.0,
    }
    path = store.cache_file()
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({store.key_of(task, sets): row}))
    return path


def test_with_prices_an_opt_in_grid_and_its_finals():
    plan = _paper(
        grids=("outer-lr", "outer-nesterov", "biased-init", "outer-adam"), final_methods=5
    )
    assert [s.stage for s in plan.stages] == [
        "baseline",
        "outer-lr grid",
        "outer-nesterov grid",
        "biased-init grid",
        "outer-adam grid",
        "finals",
    ]
    assert [s.agents for s in plan.stages] == [
        2400,
        160,
        360,
        400,
        360,
        320,
    ]  # outer-adam 10 x 9 points; 5 x 64
    co = _paper(coopts=("coopt-outer-lr",), final_methods=5)
    assert [s.stage for s in co.stages][-2:] == ["coopt-outer-lr", "finals"]
    by = {s.stage: s for s in co.stages}
    assert (
        by["coopt-outer-lr"].agents == 2400
        and by["coopt-outer-lr"].programs == by["baseline"].programs == 600
    )
    assert by["coopt-outer-lr"].wall_seconds == pytest.approx(by["baseline"].wall_seconds)
    fixed = {s.stage: s for s in _paper(sets=FIXED, coopts=("coopt-outer-lr",)).stages}
    assert fixed["coopt-outer-lr"].programs == 0  # the baseline's one program, compiled already


def test_plan_json_from_the_cached_calibration(cli, monkeypatch, tmp_path):
    _seed_cache(monkeypatch, tmp_path, "breakout", FIXED)
    monkeypatch.setattr(
        C, "_measure", lambda task, sets: pytest.fail("the cached calibration was not used")
    )
    sets = [a for k, v in FIXED.items() for a in ("--set", f"{k}={v}")]
    code, out = cli(
        "plan", "--task", "breakout", "--preset", "quick", "--workers", "2", "--json", *sets
    )
    assert code == 0, out
    d = json.loads(out)
    assert d["agents"] == 92 and d["workers"] == 2 and d["trials"] == 3 and d["final_seeds"] == 4
    assert [s["agents"] for s in d["stages"]] == [12, 32, 16, 16, 16]  # the demo's counts
    assert [s["jobs"] for s in d["stages"]][1:4] == [
        8,
        4,
        4,
    ]  # --chunk auto on a CPU: one point per program
    assert d["wall_seconds_by_workers"]["2"] == d["wall_seconds"] and set(
        d["wall_seconds_by_workers"]
    ) >= {"1", "2"}
    code, out = cli("plan", "--task", "breakout", "--preset", "quick", *sets)
    assert code == 0 and "estimated wall time with --workers 1" in out and "biased-init" in out
    code, out = cli(
        "plan",
        "--task",
        "breakout",
        "--preset",
        "quick",
        "--json",
        "--with",
        "outer-rmsprop",
        *sets,
    )
    assert code == 0, out
    d = json.loads(out)
    assert [s["stage"] for s in d["stages"]][-2:] == ["outer-rmsprop grid", "finals"]
    assert [s["agents"] for s in d["stages"]][-2:] == [
        4 * 4,
        5 * 4,
    ]  # 2 x 2 points at stride 5; 5 methods x 4


@pytest.mark.integration
def test_calibration_measures_once_and_is_cached(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    sets = parse_sets(TINY_SETS, get_task("cartpole"))
    measured = []
    first = C.calibration_for("cartpole", sets, on_measure=measured.append)
    assert measured == ["cartpole"]
    assert first.compile_seconds > 0 and first.train_rate > 0 and first.episode_cost > 0
    assert first.timesteps > 0 and first.agents == 4
    assert (
        first.agent_bytes > 4 * 8 * 4 and first.budget_bytes > 0 and first.budget
    )  # the memory analysis ran
    assert first.low_compile_seconds > 0 and first.low_train_rate > 0  # both compile levels timed
    again = C.calibration_for("cartpole", sets, on_measure=measured.append)
    assert measured == ["cartpole"] and again == first
    assert (
        store.cached("cartpole") == first and store.cached("breakout") is None
    )  # what sweeper.execution.levels reads
    store.cache_file().write_text("{broken")  # a broken cache is measured again, not an error
    row = {f: getattr(first, f) for f in store.FIELDS}
    monkeypatch.setattr(C, "_measure", lambda task, s: row)  # (measuring itself ran above)
    assert C.calibration_for("cartpole", sets, on_measure=measured.append) == first
    assert measured == ["cartpole", "cartpole"]


def test_plan_bad_input_exit_2_one_line(cli, monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    for args in (
        ["--task", "pong"],
        ["--task", "breakout", "--preset", "huge"],
        ["--task", "breakout", "--workers", "0"],
        ["--task", "breakout", "--trials", "0"],
        ["--task", "breakout", "--trials", "3", "--freeze-at", "4"],
        ["--task", "breakout", "--chunk", "0"],
        ["--task", "breakout", "--set", "gamma=2"],
        ["--task", "breakout", "--with", "outer-lr"],
        ["--task", "breakout", "--with", "baseline"],
    ):
        code, msg = cli("plan", *args)
        assert code == 2, (args, msg)
        assert len(msg.strip().splitlines()) == 1, msg
    assert not store.cache_file().exists()  # nothing measured for refused input
