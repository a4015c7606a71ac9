"""How this process's XLA:CPU client uses the cores, decided before any JAX work.

By default a process uses every core it may run on, as one XLA host device per core
(``--xla_force_host_platform_device_count``), and ``agents.run`` shards the agents axis over them.
A sweep worker or test worker takes one core instead: its CPU client is created pinned to that
core, and the importing thread and XLA's compile helpers are unpinned again at once
(``agents.cpu_affinity.release_helper_threads``), so a background compile uses another core. The
core is ``SWEEPER_XLA_CPU_CORE`` where set, else the one the fewest threads are pinned to.

``SWEEPER_XLA_CPU_DEVICES``: ``auto`` (the default: one device per usable core, or 1 where
``SWEEPER_XLA_CPU_CORE`` is set) or a positive integer; 1 is the pinned one-core mode. An
``XLA_FLAGS`` that already sets the host device count wins. On a GPU or TPU none of this matters.
docs/decisions/agents.md, "agents/_xla.py", has the measurements and the history.
"""

import os as _os
from collections.abc import Mapping as _Mapping

_COUNT_FLAG = "--xla_force_host_platform_device_count"


def cpu_devices(env: _Mapping[str, str] | None = None, cores: int | None = None) -> int:
    """The number of XLA host devices this process should have (see the module docstring);
    ``ValueError`` names what ``SWEEPER_XLA_CPU_DEVICES`` allows."""
    env = _os.environ if env is None else env
    if cores is None:
        cores = (
            len(_os.sched_getaffinity(0))
            if hasattr(_os, "sched_getaffinity")
            else (_os.cpu_count() or 1)
        )
    for flag in env.get("XLA_FLAGS", "").split():
        if flag.startswith(_COUNT_FLAG + "="):
            return max(1, int(flag.split("=", 1)[1]))
    text = env.get("SWEEPER_XLA_CPU_DEVICES", "auto").strip().lower()
    if text == "auto":
        return 1 if env.get("SWEEPER_XLA_CPU_CORE") is not None else max(1, cores)
    if text.isdigit() and int(text) > 0:
        return int(text)
    raise ValueError(
        f"SWEEPER_XLA_CPU_DEVICES={text!r} is not allowed; allowed: auto or a positive integer"
    )


def _configure() -> None:
    devices = cpu_devices()
    if devices > 1:
        if _COUNT_FLAG not in _os.environ.get("XLA_FLAGS", ""):
            _os.environ["XLA_FLAGS"] = (
                _os.environ.get("XLA_FLAGS", "") + f" {_COUNT_FLAG}={devices}"
            ).strip()
        return
    if not hasattr(_os, "sched_setaffinity"):
        return
    import jax

    from agents.cpu_affinity import choose_core, machine_lock, release_helper_threads, thread_ids

    previous = _os.sched_getaffinity(0)
    with machine_lock():  # processes starting together see each other's pinned pool
        core = choose_core(previous)
        before = thread_ids()
        try:
            _os.sched_setaffinity(0, {core})
            jax.devices("cpu")  # creates the CPU client (and its thread pool) now
        finally:
            _os.sched_setaffinity(0, previous)
        release_helper_threads(before, previous)  # compiling may use the other cores (--prefetch)


_configure()
