"""Training throughput per task against the raw-environment ceiling.

For each task: 4 seeds of `sweeper train`'s default configuration for the task (library defaults
with task overrides, the task's default network), ``--iterations`` PPO iterations in 2 evaluation
intervals, compilation excluded. The ceiling is the raw adapter throughput with random actions
from ``benchmarks/env_throughput.py`` (its JSON, ``--ceiling``), measured with 64 environments.

    .venv/bin/python benchmarks/task_throughput.py [--tasks hopper breakout] [--iterations 8]
"""

from __future__ import annotations

import argparse
import json
import os

from studies.tasks import TASKS
from sweeper.config import resolve
from sweeper.execution import runner


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--iterations", type=int, default=8)
    p.add_argument("--ceiling", default="benchmarks/results/env_throughput.json")
    p.add_argument("--out", default="benchmarks/results/task_throughput.json")
    args = p.parse_args()
    ceiling = json.load(open(args.ceiling)) if os.path.exists(args.ceiling) else {}
    results = json.load(open(args.out)) if os.path.exists(args.out) else {}
    for task in args.tasks:
        probe = resolve(task, "baseline", "quick")
        steps = args.iterations * probe.values["num_envs"] * probe.values["rollout_length"]
        cfg = resolve(task, "baseline", "smoke", {}, steps)
        res = runner.train([cfg] * 4, [0, 1, 2, 3])
        results[task] = {
            "train_steps_per_second": round(res.steps_per_second),
            "compile_seconds": round(res.compile_seconds, 1),
            "raw_env_steps_per_second": round(ceiling[task]) if task in ceiling else None,
            "network": f"{cfg.values['num_layers']}x{cfg.values['hidden_size']}",
            "num_envs": cfg.values["num_envs"],
            "rollout_length": cfg.values["rollout_length"],
            "num_epochs": cfg.values["num_epochs"],
        }
        print(task, results[task], flush=True)
        with open(args.out, "w") as f:
            json.dump(results, f, indent=2)
    print("| task | network | train steps/s (4 seeds) | raw env steps/s (ceiling) | compile s |")
    print("|---|---|---:|---:|---:|")
    for task, r in results.items():
        raw = f"{r['raw_env_steps_per_second']:,}" if r["raw_env_steps_per_second"] else "-"
        print(
            f"| {task} | MLP {r['network']} | {r['train_steps_per_second']:,} | {raw} | {r['compile_seconds']} |"
        )


if __name__ == "__main__":
    main()
