"""Pure-JAX agents: environment adapters, networks, losses, the outer optimizer, the trainer.

XLA:CPU's multi-threaded Eigen pool can wedge (all threads asleep, the result never arrives) on
the large vmapped programs this package builds; we saw it here on 2 cores, and it is reported
upstream. On CPU we therefore run Eigen single-threaded and dispatch synchronously, unless
``SWEEPER_XLA_CPU_MULTITHREAD=1``. Neither setting affects GPU or TPU backends.
"""

import os as _os

if _os.environ.get("SWEEPER_XLA_CPU_MULTITHREAD", "0") != "1":
    _flags = _os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in _flags:
        _os.environ["XLA_FLAGS"] = (_flags + " --xla_cpu_multi_thread_eigen=false").strip()
    import jax as _jax

    _jax.config.update("jax_cpu_enable_async_dispatch", False)
