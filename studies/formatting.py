"""How durations read, one way for every command and report (no JAX, no I/O)."""

from __future__ import annotations


def duration(seconds: float, short: bool = False) -> str:
    """``42 s``, ``7 min 5 s``, ``3 h 12 min``, ``4.5 days``; short: ``42s``, ``7m05s``, ``3h12m``, ``4.5d``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s}s" if short else f"{s} s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s" if short else f"{s // 60} min {s % 60} s"
    if s < 48 * 3600:
        return (
            f"{s // 3600}h{s % 3600 // 60:02d}m" if short else f"{s // 3600} h {s % 3600 // 60} min"
        )
    return f"{seconds / 86400:.1f}d" if short else f"{seconds / 86400:.1f} days"
