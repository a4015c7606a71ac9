"""This machine's cost of a task's program, measured once and cached with the host tag.

``calibration_for(task, sets)`` returns the cached ``Calibration`` or measures one: a child process
(compilation cache off, so compiling is timed as a sweep meets it) trains 4 agents for 16 PPO
iterations, evaluated as the smoke preset does, with the task's defaults and ``sets``. The cache lives in
``$XDG_CACHE_HOME/sweeper/calibration/<host tag>.json`` (default ``~/.cache``), keyed by task,
settings and software versions, and is rewritten atomically.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

from sweeper.errors import SweepError
from sweeper.plan import Calibration
from sweeper.runner import CACHE_ENV_VAR, cache_root, host_tag

CALIBRATION_PRESET = "smoke"
CALIBRATION_AGENTS = 4
CALIBRATION_ITERATIONS = 16  # PPO iterations (num_envs x rollout_length steps each) per agent
FORMAT = 3  # the fields a cached row has (2: the bytes per agent and the device budget; 3: the low
# level without XLA:CPU's fusion emitters, so rows of 2 timed another low level)
FIELDS = ("device", "compile_seconds", "train_rate", "episode_cost", "agents", "timesteps", "agent_bytes",
          "budget_bytes", "budget", "low_compile_seconds", "low_train_rate")


def cache_file(env: dict[str, str] | None = None) -> Path:
    return Path(cache_root(env)) / "calibration" / f"{host_tag()}.json"


def _versions() -> str:
    return ",".join(f"{p}={_version(p)}" for p in ("jax", "jaxlib", "brax", "jumanji", "gymnax"))


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "-"


def key_of(task: str, sets: dict[str, Any]) -> str:
    return json.dumps({"task": task, "sets": sorted(sets.items()), "preset": CALIBRATION_PRESET,
                       "agents": CALIBRATION_AGENTS, "iterations": CALIBRATION_ITERATIONS, "versions": _versions(),
                       "format": FORMAT}, sort_keys=True, default=str)


def _load(path: Path) -> dict[str, dict]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}  # absent or broken: measure again (it is a cache)
    return data if isinstance(data, dict) else {}


def _save(path: Path, data: dict[str, dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".calibration-", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1, sort_keys=True)
    os.replace(tmp, path)


def _measure(task: str, sets: dict[str, Any]) -> dict:
    payload = json.dumps({"task": task, "sets": sets}, default=str)
    env = dict(os.environ, **{CACHE_ENV_VAR: "off", "SWEEPER_XLA_CPU_DEVICES": "1"})  # one core (sweeper.plan)
    out = subprocess.run([sys.executable, "-m", "sweeper.calibration", payload], capture_output=True, text=True,
                         env=env)
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        tail = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise SweepError(f"calibration of {task} failed (exit {out.returncode}): {tail}")
    return json.loads(lines[-1])


def calibration_for(task: str, sets: dict[str, Any], recalibrate: bool = False,
                    on_measure=lambda task: None) -> Calibration:
    """The cached calibration of ``task`` with ``sets`` on this host, measured when missing."""
    path = cache_file()
    key = key_of(task, sets)
    data = _load(path)
    row = None if recalibrate else data.get(key)
    if not isinstance(row, dict) or not all(k in row for k in FIELDS):  # absent or damaged: measure again
        on_measure(task)
        row = _measure(task, sets)
        data = _load(path)  # another plan may have written meanwhile
        data[key] = row
        try:
            _save(path, data)
        except OSError:
            pass  # an unwritable cache costs a re-measure next time, nothing more
    return Calibration(task=task, host=host_tag(), key=key, **{k: row[k] for k in FIELDS})


def cached(task: str) -> Calibration | None:
    """This host's cached calibration of ``task`` with the fewest ``--set`` settings (the task's
    defaults where there is one), for the installed software; None when there is none. Never
    measures."""
    rows = []
    for key, row in _load(cache_file()).items():
        try:
            k = json.loads(key)
        except ValueError:
            continue
        if not isinstance(k, dict) or not isinstance(row, dict) or not all(f in row for f in FIELDS):
            continue
        if k.get("task") == task and key == key_of(task, dict(k.get("sets") or [])):
            rows.append((len(k.get("sets") or []), key, row))
    if not rows:
        return None
    _, key, row = min(rows, key=lambda r: r[:2])
    return Calibration(task=task, host=host_tag(), key=key, **{f: row[f] for f in FIELDS})


def _child(payload: str) -> None:
    from sweeper import runner
    from sweeper.config import resolve

    args = json.loads(payload)
    cfg = resolve(args["task"], "baseline", CALIBRATION_PRESET, args["sets"])
    batch = cfg.values["num_envs"] * cfg.values["rollout_length"]
    # enough iterations that per-call overheads do not dominate the measured rate
    cfg = resolve(args["task"], "baseline", CALIBRATION_PRESET, args["sets"], timesteps=CALIBRATION_ITERATIONS * batch)
    print(json.dumps(runner.calibrate(cfg, CALIBRATION_AGENTS)), flush=True)


if __name__ == "__main__":
    _child(sys.argv[1])

