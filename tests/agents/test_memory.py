"""``agents.memory``: the bytes a compiled program holds and the device budget read from sysfs."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from agents import memory


def _cache(root, index: int, level: int, kind: str, size: str, cpus: str) -> None:
    d = root / "cpu0" / "cache" / f"index{index}"
    d.mkdir(parents=True)
    for name, value in (("level", str(level)), ("type", kind), ("size", size), ("shared_cpu_list", cpus)):
        (d / name).write_text(value + "\n")


def test_the_last_level_cache_is_shared_among_its_cores(tmp_path):
    _cache(tmp_path, 0, 1, "Data", "48K", "0")
    _cache(tmp_path, 1, 1, "Instruction", "64K", "0")
    _cache(tmp_path, 2, 2, "Unified", "2048K", "0")
    _cache(tmp_path, 3, 3, "Unified", "32M", "0-3,8-11")
    size, text = memory.cpu_cache_per_core(0, str(tmp_path / "cpu{core}" / "cache"))
    assert size == 32 * 2**20 // 8 and text == "L3 cache 32768 KiB / 8 core(s)"
    assert memory.cpu_cache_per_core(0, str(tmp_path / "missing{core}")) is None


def test_program_bytes_count_arguments_outputs_and_temporaries_once():
    x = jax.ShapeDtypeStruct((1024,), jnp.float32)
    kept = jax.jit(lambda a: (a * 2.0, a + 1.0)).lower(x).compile()
    donated = jax.jit(lambda a: a * 2.0, donate_argnums=0).lower(x).compile()
    assert memory.program_bytes(kept) >= 3 * 4096  # one argument, two outputs
    assert 4096 <= memory.program_bytes(donated) < 2 * 4096  # the output reuses the donated argument
