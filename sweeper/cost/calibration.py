"""This machine's cost of a task's program, measured once and cached with the host tag.

``calibration_for(task, sets)`` returns the cached ``Calibration`` or measures one: a child process
(compilation cache off, so compiling is timed as a sweep meets it) trains 4 agents for 16 PPO
iterations, evaluated as the smoke preset does, with the task's defaults and ``sets``. The cache is
``sweeper.execution.calibrations``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

from sweeper.errors import SweepError
from sweeper.execution.caches import CACHE_ENV_VAR, host_tag
from sweeper.execution.calibrations import (
    CALIBRATION_AGENTS,
    CALIBRATION_ITERATIONS,
    CALIBRATION_PRESET,
    FIELDS,
    Calibration,
    cache_file,
    key_of,
    load,
    save,
)


def _measure(task: str, sets: dict[str, Any]) -> dict:
    payload = json.dumps({"task": task, "sets": sets}, default=str)
    env = dict(
        os.environ, **{CACHE_ENV_VAR: "off", "SWEEPER_XLA_CPU_DEVICES": "1"}
    )  # one core (sweeper.cost.plan)
    out = subprocess.run(
        [sys.executable, "-m", "sweeper.cost.calibration", payload],
        capture_output=True,
        text=True,
        env=env,
    )
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        tail = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise SweepError(f"calibration of {task} failed (exit {out.returncode}): {tail}")
    return json.loads(lines[-1])


def calibration_for(
    task: str, sets: dict[str, Any], recalibrate: bool = False, on_measure=lambda task: None
) -> Calibration:
    """The cached calibration of ``task`` with ``sets`` on this host, measured when missing."""
    path = cache_file()
    key = key_of(task, sets)
    data = load(path)
    row = None if recalibrate else data.get(key)
    if not isinstance(row, dict) or not all(
        k in row for k in FIELDS
    ):  # absent or damaged: measure again
        on_measure(task)
        row = _measure(task, sets)
        data = load(path)  # another plan may have written meanwhile
        data[key] = row
        try:
            save(path, data)
        except OSError:
            pass  # an unwritable cache costs a re-measure next time, nothing more
    return Calibration(task=task, host=host_tag(), key=key, **{k: row[k] for k in FIELDS})


def _child(payload: str) -> None:
    from sweeper.config import resolve
    from sweeper.execution import runner

    args = json.loads(payload)
    cfg = resolve(args["task"], "baseline", CALIBRATION_PRESET, args["sets"])
    batch = cfg.values["num_envs"] * cfg.values["rollout_length"]
    # enough iterations that per-call overheads do not dominate the measured rate
    cfg = resolve(
        args["task"],
        "baseline",
        CALIBRATION_PRESET,
        args["sets"],
        timesteps=CALIBRATION_ITERATIONS * batch,
    )
    sys.stdout.write(json.dumps(runner.calibrate(cfg, CALIBRATION_AGENTS)) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    _child(sys.argv[1])
