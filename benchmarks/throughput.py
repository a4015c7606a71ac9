"""Training throughput of the trainer: env steps per second of all agents together.

Measures breakout training with the default network (MLP 2x256 SiLU) for 4 seeds in one program
and for 160 agents (40 configurations x 4 seeds, as one outer-LR grid chunk) in one program;
compilation is excluded (AOT-compiled first, reported separately). Also measures the cost of
segmenting: the same budget in 1 segment against 20 segments.

    .venv/bin/python benchmarks/throughput.py [--timesteps N] [--out benchmarks/results/throughput.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform

import jax

from agents.config import StaticConfig
from agents.run import train_batch
from studies import hparams as H
from studies import tasks


def row(outer_lr: float = 1.0) -> dict:
    values = {h.name: h.default for h in H.HPARAMS if not h.static}
    values["outer_lr"] = outer_lr
    return values


def measure(task: str, static: StaticConfig, n_configs: int, seeds: int) -> dict:
    rows = [row(round(0.1 * (i + 1), 1)) for i in range(n_configs) for _ in range(seeds)]
    agent_seeds = list(range(len(rows)))
    result = train_batch(task, static, rows, agent_seeds)
    return {
        "task": task,
        "agents": len(rows),
        "timesteps_per_agent": result.total_timesteps,
        "evals": static.evals,
        "steps_per_second": round(result.steps_per_second),
        "compile_seconds": round(result.compile_seconds, 1),
        "train_seconds": round(result.train_seconds, 1),
    }


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--timesteps", type=int, default=64 * 64 * 8, help="transitions per agent")
    p.add_argument("--out", default="benchmarks/results/throughput.json")
    args = p.parse_args()
    t = tasks.get("breakout")
    base = dict(
        num_envs=64,
        rollout_length=64,
        num_epochs=4,
        num_minibatches=8,
        total_timesteps=args.timesteps,
        eval_episodes=8,
        final_eval_episodes=8,
        num_layers=t.num_layers,
        hidden_size=t.hidden_size,
    )
    results = {
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.devices()],
        },
        "4 seeds": measure("breakout", StaticConfig(num_evals=2, **base), 1, 4),
        "160 agents (40 configs x 4 seeds)": measure(
            "breakout", StaticConfig(num_evals=2, **base), 40, 4
        ),
        "4 seeds, 1 segment": measure("breakout", StaticConfig(num_evals=1, **base), 1, 4),
        "4 seeds, 8 segments": measure("breakout", StaticConfig(num_evals=8, **base), 1, 4),
    }
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(results, f, indent=2)
    print("| run | agents | steps/agent | evals | env steps/s | compile s |")
    print("|---|---|---|---|---|---|")
    for name, r in results.items():
        if name != "machine":
            print(
                f"| {name} | {r['agents']} | {r['timesteps_per_agent']:,} | {r['evals']} | {r['steps_per_second']:,} | {r['compile_seconds']} |"
            )


if __name__ == "__main__":
    main()
