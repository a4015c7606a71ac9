"""Persistent XLA compilation cache: a program compiled once is loaded from disk next time.

Compilation dominates short runs on CPU (tens of seconds per static configuration), and a sweep
starts many processes that compile the same programs: every TPE trial that revisits a shape, a
resumed or re-run command, every final seed batch. With the cache such a program loads in a
fraction of its compile time, with the same results (benchmarks/README.md has the figures).

JAX keys entries on the program, the compile options, the XLA flags and the backend; the
directory passed here should also separate hosts whose CPUs differ (see
``sweeper.execution.caches.compile_cache_dir``), since XLA:CPU code targets the host's instruction set.
"""

from __future__ import annotations

import os

from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

# isort: split
import jax


def enable(path: str) -> None:
    """Cache compiled programs under ``path`` (created if needed).

    Call before the first compilation of the process; JAX sets its cache up on first use.
    Raises OSError if the directory cannot be created.
    """
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)


def enabled_path() -> str | None:
    """The directory in use, or None when the cache is off."""
    # jax declares its options as attributes at run time; its stubs do not list them
    return jax.config.jax_compilation_cache_dir  # type: ignore[attr-defined]
