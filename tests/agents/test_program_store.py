"""Whole compiled programs on disk (``agents/program_store.py``): keys, a round trip, a broken
entry, and a second process that trains from the stored programs without tracing or compiling."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents import compile_cache, program_store
from tests.sweeper.workers import REPO


@pytest.fixture
def store(tmp_path, monkeypatch):
    """The store inside a compilation cache directory of this test only."""
    monkeypatch.setattr(compile_cache, "enabled_path", lambda: str(tmp_path / "xla"))
    return tmp_path / "xla" / "programs"


def _compiled(scale: float):
    return (
        jax.jit(lambda x: x * scale + 1.0).lower(jax.ShapeDtypeStruct((3,), jnp.float32)).compile()
    )


def test_keys_differ_by_every_part_and_by_the_xla_flags(monkeypatch):
    assert program_store.key("cartpole", 4) == program_store.key("cartpole", 4)
    assert (
        len(
            {
                program_store.key("cartpole", 4),
                program_store.key("cartpole", 8),
                program_store.key("hopper", 4),
            }
        )
        == 3
    )
    before = program_store.fingerprint.__wrapped__()
    monkeypatch.setenv(
        "XLA_FLAGS", os.environ.get("XLA_FLAGS", "") + " --xla_cpu_enable_fast_math=true"
    )
    assert program_store.fingerprint.__wrapped__() != before


def test_saved_programs_load_and_compute_the_same(store):
    programs = [_compiled(2.0), _compiled(3.0)]
    assert program_store.save("k", programs)
    assert [p.name for p in store.iterdir()] == ["k.pkl"]  # no temporary file left
    loaded = program_store.load("k")
    x = jnp.arange(3.0)
    for p, q in zip(programs, loaded):
        np.testing.assert_array_equal(np.asarray(p(x)), np.asarray(q(x)))
    assert program_store.load("other") is None


def test_a_broken_entry_is_a_miss_and_is_removed(store):
    assert program_store.save("k", [_compiled(2.0)])
    (store / "k.pkl").write_bytes(b"not a pickle")
    assert program_store.load("k") is None
    assert not (store / "k.pkl").exists()


def test_no_compilation_cache_means_no_store(monkeypatch):
    monkeypatch.setattr(compile_cache, "enabled_path", lambda: None)
    assert program_store.directory() is None
    assert program_store.save("k", [_compiled(2.0)]) is False and program_store.load("k") is None


_TRAIN = r"""
import json
import jax
events = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: events.append(event) if event.endswith("backend_compile_duration") else None)
jax.monitoring.register_event_listener(
    lambda event, **kw: events.append(event) if "compilation_cache" in event else None)
from sweeper.execution import runner
from sweeper.config import resolve
sets = ["num_envs=4", "rollout_length=8", "num_epochs=1", "num_minibatches=2", "num_layers=1", "hidden_size=8"]
cfg = resolve("cartpole", "baseline", "smoke", sets)
res = runner.train([cfg, cfg], [0, 1])
print(json.dumps({"events": events, "returns": [a.final_return for a in res.agents]}))
"""


@pytest.mark.integration
def test_a_second_process_trains_from_the_stored_programs_without_compiling(tmp_path):
    """First: compiles (and fills both caches). Second: the trainer's programs are neither compiled
    nor asked of JAX's cache (only small ops around them are), the same returns. With the store
    emptied: JAX's cache again, and nothing stored from it. JAX writes every program to its cache
    here (a minimum compile time of 0 s: at its default, 1 s, a tiny trainer that compiles faster on
    a quiet machine was never written, and the test failed)."""
    env = {
        **os.environ,
        "SWEEPER_COMPILE_CACHE": str(tmp_path / "xla"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    }

    def run() -> dict:
        out = subprocess.run(
            [sys.executable, "-c", _TRAIN],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    def count(r: dict, suffix: str) -> int:
        return sum(e.endswith(suffix) for e in r["events"])

    first = run()
    assert (
        count(first, "cache_misses") > 0 and count(first, "cache_hits") == 0
    )  # written to JAX's cache
    assert len(os.listdir(tmp_path / "xla" / "programs")) == 1
    second = run()
    # the 5 programs: not compiled, nor looked up in JAX's cache
    assert (
        count(second, "compile_requests_use_cache")
        <= count(first, "compile_requests_use_cache") - 5
    )
    assert count(second, "backend_compile_duration") <= count(first, "backend_compile_duration") - 5
    assert second["returns"] == first["returns"]
    for entry in (tmp_path / "xla" / "programs").iterdir():
        entry.unlink()
    third = run()
    assert count(third, "compile_requests_use_cache") == count(first, "compile_requests_use_cache")
    assert count(third, "cache_hits") >= 5 and third["returns"] == first["returns"]
    # programs loaded from JAX's cache are not stored: on XLA:CPU they serialize without their
    # compiled functions, and a later process failed with "Function ... not found" on them
    assert not list((tmp_path / "xla" / "programs").iterdir())
    assert run()["returns"] == first["returns"]


def test_the_store_keeps_to_its_size_dropping_the_least_recently_used(store, monkeypatch):
    for k in ("a", "b", "c"):
        assert program_store.save(k, [_compiled(2.0)])
    size = (store / "a.pkl").stat().st_size
    for age, k in enumerate(("b", "a", "c")):  # b used longest ago, then a, then c
        os.utime(store / f"{k}.pkl", (1000 + age, 1000 + age))
    program_store.load("a")  # used now
    program_store.prune(store, 2 * size)
    assert sorted(p.name for p in store.iterdir()) == ["a.pkl", "c.pkl"]
    monkeypatch.setenv(program_store.MAX_BYTES_ENV_VAR, "0")
    assert program_store.save("d", [_compiled(2.0)]) is False and not list(store.iterdir())


def test_the_size_limit_reads_megabytes():
    assert program_store.max_bytes({}) == program_store.DEFAULT_MAX_BYTES
    assert program_store.max_bytes({"SWEEPER_PROGRAM_STORE_MB": "3"}) == 3 * 1024**2
    for bad in ("lots", "-1", "nan", "inf"):
        with pytest.raises(ValueError, match="SWEEPER_PROGRAM_STORE_MB.*megabytes >= 0"):
            program_store.max_bytes({"SWEEPER_PROGRAM_STORE_MB": bad})


@pytest.mark.integration
def test_a_bad_size_limit_is_a_one_line_usage_error():
    env = dict(os.environ, SWEEPER_PROGRAM_STORE_MB="lots")
    out = subprocess.run(
        [sys.executable, "-m", "sweeper.commands.app", "tasks"],
        cwd=REPO,
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "error: SWEEPER_PROGRAM_STORE_MB='lots' is not allowed; allowed: a number of megabytes >= 0"
    ]


def test_one_builder_at_a_time_per_key_and_the_others_wait_then_find_it(store):
    """``building``: a second holder of the same key enters only when the first has left (its
    programs stored by then), another key's does not wait, and one that waits longer than its
    bound builds anyway."""
    import threading

    events: list[str] = []
    entered = threading.Event()
    release = threading.Event()

    def first() -> None:
        with program_store.building("k"):
            events.append("first in")
            entered.set()
            release.wait(10)
            assert program_store.save("k", [_compiled(2.0)])
            events.append("first out")

    thread = threading.Thread(target=first)
    thread.start()
    entered.wait(10)
    with program_store.building("other"):  # another key: no wait
        events.append("other in")
    with program_store.building("k", wait_seconds=0.2):  # held: waits its bound, then goes on
        events.append("impatient in")
    threading.Timer(0.3, release.set).start()
    with program_store.building("k"):
        events.append("second in")
        assert program_store.load("k") is not None  # the first one's, to load instead of building
    thread.join()
    assert events == ["first in", "other in", "impatient in", "first out", "second in"]
    assert [p.name for p in store.iterdir()] == ["k.pkl"]
    assert sorted(p.name for p in (store.parent / "program-locks").iterdir()) == ["k", "other"]
