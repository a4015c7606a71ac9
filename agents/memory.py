"""What a compiled program holds on a device, from XLA's memory analysis, against what the
device can hold.

``program_bytes`` is what one device holds while a compiled program runs (arguments, outputs and
temporaries, less the outputs that reuse donated arguments). ``device_budget`` is what a program
may use on each of this process's devices: on an accelerator its allocator's limit less what is
in use (``Device.memory_stats``), on a CPU the memory available to the process, shared by its XLA
devices; both with a margin for fragmentation and the evaluation's buffers. Plain integers, so
choosing a batch (``sweeper.stages.grids.fitting_units``) needs no JAX.
"""

from __future__ import annotations

import jax

from agents.results import DeviceBudget

MARGIN = 0.8  # of the free memory: fragmentation, the evaluation's buffers, XLA's scratch
MEMINFO = "/proc/meminfo"


def program_bytes(compiled: jax.stages.Compiled) -> int:
    """Bytes one device holds while ``compiled`` runs (per device for a sharded program)."""
    m = compiled.memory_analysis()
    if m is None:  # a backend without the analysis
        return 0
    return int(
        m.argument_size_in_bytes
        + m.output_size_in_bytes
        + m.temp_size_in_bytes
        - m.alias_size_in_bytes
    )


def available_memory(meminfo: str = MEMINFO) -> int | None:
    """Bytes of memory available to new work (``MemAvailable``), None where not known."""
    try:
        with open(meminfo) as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def device_budget() -> DeviceBudget:
    """Bytes a program may use on each of this process's devices (see the module docstring)."""
    devices = jax.local_devices()
    device = devices[0]
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        limit = int(stats.get("bytes_limit", 0))
        if limit:
            free = max(0, limit - int(stats.get("bytes_in_use", 0)))
            return DeviceBudget(
                device.platform,
                len(devices),
                int(free * MARGIN),
                f"{MARGIN:.0%} of {free >> 20} MiB free on {device.device_kind}",
            )
        return DeviceBudget(
            device.platform, len(devices), 0, f"no memory statistics for {device.device_kind}"
        )
    available = available_memory()
    if available is None:
        return DeviceBudget("cpu", len(devices), 0, "available memory unknown")
    return DeviceBudget(
        "cpu",
        len(devices),
        int(available * MARGIN) // len(devices),
        f"{MARGIN:.0%} of {available >> 20} MiB available, over {len(devices)} device(s)",
    )
