"""The XLA:CPU client of this process, created pinned to one core before any JAX work.

XLA:CPU's runtime can deadlock (every thread asleep, the result never arrives) when it executes
the large vmapped programs of this package on a small thread pool: we saw it here on 2 cores in
most breakout runs, with ``--xla_cpu_multi_thread_eigen=false`` or XNNPACK disabled too; a pool
of one thread never deadlocked. So the CPU client is created with a one-core affinity (its pool
threads inherit it), and the affinity of the importing thread is restored at once. The core is
the one fewest threads on the machine are already pinned to (``agents.cpu_affinity``), so
several processes (pytest-xdist workers, one sweep worker per core) spread over the cores;
``SWEEPER_XLA_CPU_CORE=N`` picks it. On a GPU or TPU machine the accelerator does the work and
this changes nothing that matters. Set ``SWEEPER_XLA_CPU_THREADS=all`` to let XLA:CPU use every
core (at the risk above).
"""

import os as _os


def _create_cpu_client_single_threaded() -> None:
    if _os.environ.get("SWEEPER_XLA_CPU_THREADS", "1") == "all" or not hasattr(_os, "sched_setaffinity"):
        return
    import jax

    from agents.cpu_affinity import choose_core, machine_lock

    previous = _os.sched_getaffinity(0)
    with machine_lock():  # processes starting together see each other's pinned pool
        core = choose_core(previous)
        try:
            _os.sched_setaffinity(0, {core})
            jax.devices("cpu")  # creates the CPU client (and its thread pool) now
        finally:
            _os.sched_setaffinity(0, previous)


_create_cpu_client_single_threaded()
