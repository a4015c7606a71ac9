"""How much work one program or job takes: units per program on a device budget, the next job's
share of what is free, and ``--chunk`` (plain arithmetic, no JAX)."""

from __future__ import annotations

import math

from sweeper.errors import UsageError


def fitting_units(agent_bytes: int, agents_per_unit: int, budget_bytes: int, devices: int) -> int:
    """The most units (grid points, final seeds) of ``agents_per_unit`` agents whose agents fit
    ``budget_bytes`` on each of ``devices`` devices (the agents axis is split evenly over them), at
    agent_bytes each; at least 1. An unknown size (0) gives 1."""
    if agent_bytes <= 0 or budget_bytes <= 0:
        return 1
    per_device = budget_bytes // agent_bytes  # agents one device holds
    return max(1, per_device * max(1, devices) // max(1, agents_per_unit))


def parse_chunk(text: str | int | None) -> int | None:
    """``--chunk``: a positive integer, or ``auto`` (None: as many as fit, ``sweeper.execution.runner.capacity``)."""
    if text is None or str(text).strip().lower() == "auto":
        return None
    value = str(text).strip()
    if value.lstrip("-").isdigit() and int(value) > 0:
        return int(value)
    raise UsageError(f"--chunk {text} is not allowed; allowed: a positive integer or auto")


def chunk_size(free: int, chunk: int, slots: int) -> int:
    """Points for the next job: balanced chunks of at most ``chunk``, split over ``slots`` workers."""
    jobs = min(free, max(math.ceil(free / chunk), slots))
    return math.ceil(free / max(jobs, 1))
