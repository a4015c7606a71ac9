"""The compile level of a job's program: XLA's default, or the low level where compiling faster
and training slower costs less in total for the job's budget.

The low level (``agents.run.LOW_LEVEL_OPTIONS``) compiles in about half the time and trains
markedly slower (``benchmarks/README.md``, "Where an iteration's time goes"), so it wins only for
programs that train for seconds: the smoke and demo budgets and short TPE trials on a CPU, never
at the paper's 1e7 steps. Which side a job is on comes from this host's calibration of the task
(``sweeper.execution.calibrations``, measured by ``sweeper plan``), which times both levels;
without one, the default level. That choice is ``SWEEPER_COMPILE_LEVEL=auto``; the default setting
is ``default`` (``DEFAULT_SETTING``: auto lost end to end), and ``low`` fixes the low level.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

from sweeper.execution.calibrations import cached

ENV_VAR = "SWEEPER_COMPILE_LEVEL"
SETTINGS = ("auto", "default", "low")
# not ``auto``: measured end to end on breakout's TPE trials it lost to the default level, though
# the calibration predicted it would win (benchmarks/README.md, "The compile level end to end")
DEFAULT_SETTING = "default"


def setting(env: Mapping[str, str] | None = None) -> str:
    """``SWEEPER_COMPILE_LEVEL`` checked: ValueError names what is allowed."""
    env = os.environ if env is None else env
    value = env.get(ENV_VAR, DEFAULT_SETTING).strip().lower() or DEFAULT_SETTING
    if value not in SETTINGS:
        raise ValueError(f"{ENV_VAR}={value!r} is not allowed; allowed: {', '.join(SETTINGS)}")
    return value


def faster_level(
    agent_steps: float,
    compile_default: float,
    rate_default: float,
    compile_low: float,
    rate_low: float,
) -> str:
    """``'low'`` when compiling at the low level and then training ``agent_steps`` env steps (all
    agents together) at its rate takes less time than at the default level, else ``'default'``.
    Seconds and env steps per second; a rate of 0 (not measured) gives ``'default'``."""
    if rate_default <= 0 or rate_low <= 0:
        return "default"
    low = compile_low + agent_steps / rate_low
    return "low" if low < compile_default + agent_steps / rate_default else "default"


def level_for(task: str, agent_steps: float, speedup: float = 1.0) -> str:
    """The level of a job of ``task`` that trains ``agent_steps`` env steps (all agents) on devices
    ``speedup`` times as fast as the calibration's one (see the module docstring)."""
    chosen = setting()
    if chosen != "auto":
        return chosen
    cal = cached(task)
    if cal is None:
        return "default"
    return faster_level(
        agent_steps / max(speedup, 1e-9),
        cal.compile_seconds,
        cal.train_rate,
        cal.low_compile_seconds,
        cal.low_train_rate,
    )
