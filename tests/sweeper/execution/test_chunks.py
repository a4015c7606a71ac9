"""``--chunk auto``: the points (or final agents) per program come from the devices that train
them, asked once per stage, through the executor (a worker process answers for its devices)."""

from __future__ import annotations

import os

import pytest

from agents.results import Capacity, DeviceBudget
from studies import search_space as S
from sweeper.config import resolve
from sweeper.errors import UsageError
from sweeper.execution import runner
from sweeper.execution.chunks import fitting_units, parse_chunk
from sweeper.execution.pool import ProcessExecutor
from tests.sweeper.conftest import with_sets
from tests.sweeper.fake_trainer import fake_capacity, fake_train

MIB = 2**20


def test_fitting_units_fill_every_device():
    # 240 MiB per device holds 24 agents of 10 MiB; 2 devices hold 48, i.e. 12 points of 4 seeds
    assert fitting_units(10 * MIB, 4, 240 * MIB, 2) == 12
    assert fitting_units(10 * MIB, 4, 240 * MIB, 1) == 6
    assert fitting_units(10 * MIB, 1, 25 * MIB, 1) == 2
    assert fitting_units(10 * MIB, 4, 5 * MIB, 1) == 1  # never less than one
    assert (
        fitting_units(0, 4, 240 * MIB, 1) == 1 and fitting_units(10 * MIB, 4, 0, 1) == 1
    )  # unknown


def test_parse_chunk():
    assert parse_chunk("auto") is None and parse_chunk(None) is None and parse_chunk("AUTO") is None
    assert parse_chunk("5") == 5 and parse_chunk(3) == 3
    for bad in ("0", "-2", "many", "1.5"):
        with pytest.raises(UsageError, match="allowed: a positive integer or auto"):
            parse_chunk(bad)


@pytest.mark.integration
def test_an_auto_grid_asks_once_and_trains_chunks_that_fit(cli, tmp_path, monkeypatch):
    url = f"sqlite:///{tmp_path / 's.db'}"
    sizes, asked, shares = [], [], []

    def train(cfgs, seeds, on_segment=None, checkpoint_path=None, program_steps=None, **kw):
        sizes.append(len(seeds))
        shares.append(
            None if program_steps is None else program_steps / runner.used_timesteps(cfgs[0])
        )
        return fake_train(cfgs, seeds, on_segment)

    def capacity(cfg, agents_per_unit):
        asked.append(agents_per_unit)
        return Capacity(7, agents_per_unit, MIB, DeviceBudget("cpu", 1, 28 * MIB, "test"))

    monkeypatch.setattr(runner, "train", train)
    monkeypatch.setattr(runner, "capacity", capacity)
    code, out = cli(
        *with_sets(
            "baseline",
            "--task",
            "cartpole",
            "--trials",
            "2",
            "--preset",
            "smoke",
            "--storage",
            url,
            "--quiet",
        )
    )
    assert code == 0, out
    sizes.clear()
    code, out = cli(
        "grid", "outer-lr", "--task", "cartpole", "--freeze-at", "2", "--storage", url, "--quiet"
    )
    assert code == 0, out
    assert asked == [S.SEEDS_PER_TRIAL]
    assert (
        sum(sizes) == 40 * 4 and max(sizes) <= 7 * 4 and len(sizes) == 6
    )  # 40 points in 6 balanced chunks
    assert "7 point(s) per program" in out
    assert set(shares[-6:]) == {
        160
    }  # the compile level is chosen for all 40 points' agents (one program)
    # finals: as many agents per program as fit (7 units of 4 agents), asked once per shape group
    asked.clear()
    sizes.clear()
    code, out = cli(
        "final",
        "--task",
        "cartpole",
        "--method",
        "baseline",
        "--seeds",
        "60",
        "--trials",
        "2",
        "--storage",
        url,
        "--quiet",
    )
    assert code == 0, out
    assert (
        asked == [S.SEEDS_PER_TRIAL] and sum(sizes) == 60 and max(sizes) <= 28 and len(sizes) == 3
    )
    assert set(shares[-3:]) == {60}
    # a fixed --chunk asks nothing
    asked.clear()
    code, out = cli(
        "grid",
        "outer-nesterov",
        "--task",
        "cartpole",
        "--freeze-at",
        "2",
        "--storage",
        url,
        "--quiet",
        "--chunk",
        "45",
    )
    assert code == 0 and asked == []


@pytest.mark.integration
def test_a_worker_process_answers_for_its_own_devices():
    cfg = resolve("cartpole", "outer-lr", "smoke", {})
    with ProcessExecutor(1, train=fake_train, capacity=_capacity_here) as ex:
        got = ex.capacity(cfg, 4)
    assert got.units == 40 and got.agents_per_unit == 4
    assert got.budget.source != f"pid {os.getpid()}"  # measured in the worker, not here


def _capacity_here(cfg, agents_per_unit):
    base = fake_capacity(cfg, agents_per_unit)
    return Capacity(
        base.units,
        agents_per_unit,
        base.agent_bytes,
        DeviceBudget("cpu", 1, base.budget.bytes_per_device, f"pid {os.getpid()}"),
    )
