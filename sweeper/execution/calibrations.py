"""This host's calibrations of tasks' programs, as cached: the store that ``sweeper.cost.calibration``
measures into and the compile-level choice (``sweeper.execution.levels``) reads.

One JSON file per host, ``$XDG_CACHE_HOME/sweeper/calibration/<host tag>.json`` (default
``~/.cache``), keyed by task, settings and software versions, rewritten atomically. Reading it
never measures.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studies.versions import signature
from sweeper.execution.caches import cache_root, host_tag

CALIBRATION_PRESET = "smoke"
CALIBRATION_AGENTS = 4
CALIBRATION_ITERATIONS = 16  # PPO iterations (num_envs x rollout_length steps each) per agent
FORMAT = 3  # the fields a cached row has (2: the bytes per agent and the device budget; 3: the low
# level without XLA:CPU's fusion emitters, so rows of 2 timed another low level)
FIELDS = (
    "device",
    "compile_seconds",
    "train_rate",
    "episode_cost",
    "agents",
    "timesteps",
    "agent_bytes",
    "budget_bytes",
    "budget",
    "low_compile_seconds",
    "low_train_rate",
)


def cache_file(env: dict[str, str] | None = None) -> Path:
    return Path(cache_root(env)) / "calibration" / f"{host_tag()}.json"


VERSIONED = (
    "jax",
    "jaxlib",
    "brax",
    "jumanji",
    "gymnax",
)  # a calibration is kept per their versions


def key_of(task: str, sets: dict[str, Any]) -> str:
    return json.dumps(
        {
            "task": task,
            "sets": sorted(sets.items()),
            "preset": CALIBRATION_PRESET,
            "agents": CALIBRATION_AGENTS,
            "iterations": CALIBRATION_ITERATIONS,
            "versions": signature(VERSIONED),
            "format": FORMAT,
        },
        sort_keys=True,
        default=str,
    )


def load(path: Path) -> dict[str, dict]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}  # absent or broken: measure again (it is a cache)
    return data if isinstance(data, dict) else {}


def save(path: Path, data: dict[str, dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".calibration-", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1, sort_keys=True)
    os.replace(tmp, path)


@dataclass(frozen=True)
class Calibration:
    """This machine's cost of one task's program, measured by training one small batch.

    compile_seconds: compiling the trainer's programs once (no compilation cache).
    train_rate: env steps per second of all agents together, evaluations excluded.
    episode_cost: seconds per agent-episode of evaluation.
    agents, timesteps: the calibration batch (agents x env steps each); host: the host tag.
    agent_bytes: what one agent takes on a device (the compiled programs' memory analysis);
    budget_bytes: what a program may hold on one device (``agents.memory``), described by budget.
    """

    task: str
    host: str
    device: str
    compile_seconds: float
    train_rate: float
    episode_cost: float
    agents: int
    timesteps: int
    key: str = ""
    agent_bytes: int = 0
    budget_bytes: int = 0
    budget: str = ""
    low_compile_seconds: float = (
        0.0  # the same at the low compile level (``sweeper.execution.levels``)
    )
    low_train_rate: float = 0.0


def cached(task: str) -> Calibration | None:
    """This host's cached calibration of ``task`` with the fewest ``--set`` settings (the task's
    defaults where there is one), for the installed software; None when there is none. Never
    measures."""
    rows = []
    for key, row in load(cache_file()).items():
        try:
            k = json.loads(key)
        except ValueError:
            continue
        if (
            not isinstance(k, dict)
            or not isinstance(row, dict)
            or not all(f in row for f in FIELDS)
        ):
            continue
        if k.get("task") == task and key == key_of(task, dict(k.get("sets") or [])):
            rows.append((len(k.get("sets") or []), key, row))
    if not rows:
        return None
    _, key, row = min(rows, key=lambda r: r[:2])
    return Calibration(task=task, host=host_tag(), key=key, **{f: row[f] for f in FIELDS})
