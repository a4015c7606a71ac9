"""``agents.memory``: the bytes a compiled program holds, and the memory a device offers."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from agents import memory


def test_available_memory_from_meminfo(tmp_path):
    info = tmp_path / "meminfo"
    info.write_text(
        "MemTotal:       24683776 kB\nMemFree:         1000 kB\nMemAvailable:   16777216 kB\n"
    )
    assert memory.available_memory(str(info)) == 16 * 2**30
    info.write_text("MemTotal: 1 kB\n")
    assert memory.available_memory(str(info)) is None
    assert memory.available_memory(str(tmp_path / "missing")) is None


def test_a_cpu_budget_is_the_available_memory_over_its_devices():
    budget = memory.device_budget()
    assert budget.platform == "cpu" and budget.devices == len(jax.local_devices())
    assert 0 < budget.bytes_per_device <= memory.available_memory() // budget.devices


def test_program_bytes_count_arguments_outputs_and_temporaries_once():
    x = jax.ShapeDtypeStruct((1024,), jnp.float32)
    kept = jax.jit(lambda a: (a * 2.0, a + 1.0)).lower(x).compile()
    donated = jax.jit(lambda a: a * 2.0, donate_argnums=0).lower(x).compile()
    assert memory.program_bytes(kept) >= 3 * 4096  # one argument, two outputs
    assert (
        4096 <= memory.program_bytes(donated) < 2 * 4096
    )  # the output reuses the donated argument
