"""Where this package keeps its per-user caches: compiled programs (JAX's persistent cache and
``agents.program_store``) and this host's calibrations (``sweeper.execution.calibrations``).
Plain paths from the environment; nothing is imported or created here.
"""

from __future__ import annotations

import hashlib
import os
import platform
from collections.abc import Mapping

CACHE_ENV_VAR = "SWEEPER_COMPILE_CACHE"
_CACHE_OFF = ("off", "0", "false", "no", "none")


def host_tag(cpuinfo: str = "/proc/cpuinfo") -> str:
    """``<machine>-<hash of the CPU feature flags>``: hosts with different instruction sets differ."""
    flags = ""
    try:
        with open(cpuinfo) as f:
            flags = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        pass
    return f"{platform.machine() or 'cpu'}-{hashlib.sha256(flags.encode()).hexdigest()[:12]}"


def compile_cache_dir(env: Mapping[str, str] | None = None) -> str | None:
    """Where compiled programs are cached, or None when ``SWEEPER_COMPILE_CACHE`` turns it off.

    ``SWEEPER_COMPILE_CACHE=DIR`` uses DIR as is; ``off`` (or 0/false/no/none) disables; unset,
    ``$XDG_CACHE_HOME/sweeper/xla/<host tag>`` (default ``~/.cache``), the tag separating CPUs
    with different instruction sets, so a home directory shared by a cluster stays safe.
    """
    env = os.environ if env is None else env
    value = env.get(CACHE_ENV_VAR, "").strip()
    if value.lower() in _CACHE_OFF:
        return None
    if value:
        return os.path.abspath(os.path.expanduser(value))
    return os.path.join(cache_root(env), "xla", host_tag())


def cache_root(env: Mapping[str, str] | None = None) -> str:
    """``$XDG_CACHE_HOME/sweeper`` (default ``~/.cache/sweeper``): this package's per-user caches."""
    env = os.environ if env is None else env
    base = env.get("XDG_CACHE_HOME", "").strip() or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "sweeper")


CHECKPOINT_ENV_VAR = "SWEEPER_JOB_CHECKPOINTS"


def job_checkpoint_dir(env: Mapping[str, str] | None = None) -> str | None:
    """Where sweep jobs checkpoint their training state after every evaluation, or None (the
    default: a job stopped mid-way is trained again from its start by whichever worker claims it).
    ``SWEEPER_JOB_CHECKPOINTS=DIR`` turns it on: a job of the same agents (configurations, seeds,
    code) resumes from its last evaluation, on this machine or one that shares DIR."""
    env = os.environ if env is None else env
    value = env.get(CHECKPOINT_ENV_VAR, "").strip()
    if not value or value.lower() in _CACHE_OFF:
        return None
    return os.path.abspath(os.path.expanduser(value))
