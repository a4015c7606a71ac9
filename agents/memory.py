"""How many agents fit one compiled program: the bytes an agent takes on a device, from XLA's
memory analysis of the compiled programs, against what the device can hold.

``program_bytes`` is what one device holds while a compiled program runs (arguments, outputs and
temporaries, less the outputs that reuse donated arguments). ``device_budget`` is what this
process's devices offer per device:

* an accelerator: its allocator's limit less what is in use (``Device.memory_stats``);
* a CPU: the cache that keeps a device's working set close, the last-level cache's share per core.
  Memory is never what limits a CPU's batch: each minibatch's Adam step streams every agent's
  parameters and moments, and a batch whose working set overflows the cache runs slower than its
  agents one after another (``benchmarks/README.md``, "Grids").

Both are plain integers, so the choice of a batch size (``sweeper.grids.fitting_units``) needs no
JAX.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

from agents.results import DeviceBudget

ACCELERATOR_MARGIN = 0.8  # of the free memory: fragmentation, the evaluation's buffers, XLA's scratch
SYSFS_CACHE = "/sys/devices/system/cpu/cpu{core}/cache"


def program_bytes(compiled: jax.stages.Compiled) -> int:
    """Bytes one device holds while ``compiled`` runs (per device for a sharded program)."""
    m = compiled.memory_analysis()
    if m is None:  # a backend without the analysis
        return 0
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes)


def _size(text: str) -> int:
    """``'2048K'``, ``'32M'``, ``'1G'`` (sysfs) as bytes."""
    text = text.strip().upper()
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(text[-1:], 1)
    return int(text.rstrip("KMG")) * scale


def cpu_cache_per_core(core: int = 0, root: str = SYSFS_CACHE) -> tuple[int, str] | None:
    """(bytes, description) of the last-level data cache's share per core that shares it, read
    from sysfs; None where sysfs does not say."""
    best: tuple[int, int, int] | None = None  # (level, size, sharing cores)
    base = Path(root.format(core=core))
    for index in sorted(base.glob("index*")):
        try:
            kind = (index / "type").read_text().strip()
            if kind not in ("Data", "Unified"):
                continue
            level = int((index / "level").read_text())
            size = _size((index / "size").read_text())
            sharing = _count_cpus((index / "shared_cpu_list").read_text())
        except (OSError, ValueError):
            continue
        if best is None or level > best[0]:
            best = (level, size, max(1, sharing))
    if best is None:
        return None
    level, size, sharing = best
    return size // sharing, f"L{level} cache {size >> 10} KiB / {sharing} core(s)"


def _count_cpus(text: str) -> int:
    """CPUs in a sysfs list such as ``0-3,8``."""
    count = 0
    for part in text.strip().split(","):
        if "-" in part:
            lo, hi = part.split("-")
            count += int(hi) - int(lo) + 1
        elif part:
            count += 1
    return count


def device_budget() -> DeviceBudget:
    """Bytes a program may use on each of this process's devices (see the module docstring)."""
    devices = jax.local_devices()
    device = devices[0]
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        limit = int(stats.get("bytes_limit", 0))
        if limit:
            free = max(0, limit - int(stats.get("bytes_in_use", 0)))
            return DeviceBudget(device.platform, len(devices), int(free * ACCELERATOR_MARGIN),
                                f"{ACCELERATOR_MARGIN:.0%} of {free >> 20} MiB free on {device.device_kind}")
    core = min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 0
    cache = cpu_cache_per_core(core)
    if cache is None:
        return DeviceBudget(device.platform, len(devices), 0, "no cache size in sysfs")
    return DeviceBudget(device.platform, len(devices), cache[0], cache[1])
