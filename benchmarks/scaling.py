"""Scaling of one compiled program with the number of agents: env steps/s of A agents together.

For each agent count A, trains A agents of one task in one compiled, vmapped program
(``agents.run.train_batch``, which also shards the agents over the local devices where there are
several) with the batch shape of the performance issue: 64 envs x 128 rollout steps, 4 epochs x 8
minibatches, an MLP of 2 x 256 SiLU units (actor and critic; ``--num-layers`` / ``--hidden-size``
to change it, e.g. 4 for the Brax tasks' own default network). Agents use the task's default
hyperparameters (``sweeper.config.resolve``, method baseline) with seeds 0..A-1; the outer
hyperparameters do not change the cost of a step, so the agents stand for A points x seeds of a grid.

Evaluation is kept minimal and reported separately: ``--evals`` intermediate evaluations (default
1) of ``--eval-episodes`` episodes (default 2), and a final evaluation of as many episodes. The
steps/s column is learning only: the batch's time less its evaluations, compilation excluded
(AOT-compiled first and timed on its own; every agent count compiles its own program).

``--row-seconds S`` bounds the training time of each row after the first: a row's steps per agent
become min(--timesteps, S x (the previous row's steps/s) / A), since throughput does not fall as
agents are added. With agent counts in increasing order this keeps each row near or under S
seconds on an unknown device. Rows are written to ``--out`` as they finish, so a run stopped by a
time limit keeps the rows it completed.

    .venv/bin/python benchmarks/scaling.py --task breakout --agents 4 160 400 [--timesteps 1000000]
    .venv/bin/python benchmarks/scaling.py --task hopper --agents 4 160 400 --timesteps 200000 --row-seconds 30
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import jax  # noqa: E402
import jaxlib  # noqa: E402

from agents.run import train_batch  # noqa: E402  (imports agents._xla first: the pinned CPU client)
from agents.static import StaticConfig  # noqa: E402
from sweeper.config import env_options, resolve, traced_values  # noqa: E402

SHAPE = dict(num_envs=64, rollout_length=128, num_epochs=4, num_minibatches=8)


def machine() -> dict:
    return {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "device_kinds": sorted({getattr(d, "device_kind", "?") for d in jax.devices()}),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
    }


def static_config(args: argparse.Namespace, timesteps: int) -> StaticConfig:
    return StaticConfig(
        **SHAPE,
        total_timesteps=timesteps,
        num_evals=args.evals,
        eval_episodes=args.eval_episodes,
        final_eval_episodes=args.eval_episodes,
        num_layers=args.num_layers,
        hidden_size=args.hidden_size,
    )


def measure(task: str, static: StaticConfig, agents: int) -> dict:
    cfg = resolve(
        task, "baseline", "smoke"
    )  # the task's default hyperparameters (the preset is not used here)
    rows = [traced_values(cfg.values)] * agents
    wall0 = time.perf_counter()
    r = train_batch(task, static, rows, list(range(agents)), env_options(cfg))
    wall = time.perf_counter() - wall0
    learn_s = max(r.train_seconds - r.eval_seconds, 1e-9)
    finite = [a.final_return for a in r.agents if a.final_return is not None]
    return {
        "task": task,
        "agents": agents,
        "timesteps_per_agent": r.total_timesteps,
        "iterations": static.evals * static.iters_per_eval,
        "evals": static.evals,
        "eval_episodes": static.eval_episodes,
        "final_eval_episodes": static.final_eval_episodes,
        "compile_seconds": round(r.compile_seconds, 2),
        "train_seconds": round(learn_s, 2),  # learning only (init included), evaluations excluded
        "eval_seconds": round(r.eval_seconds, 2),
        "wall_seconds": round(wall, 2),  # compile + train + evaluations: what the call cost
        "steps_per_second": round(agents * r.total_timesteps / learn_s),
        "steps_per_second_with_eval": round(
            agents * r.total_timesteps / max(r.train_seconds, 1e-9)
        ),
        "diverged": sum(a.status != "ok" for a in r.agents),
        "mean_final_return": round(sum(finite) / len(finite), 3) if finite else None,
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| task | agents | steps/agent | compile s | train s | eval s | env steps/s (all agents) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['agents']} | {r['timesteps_per_agent']:,} | {r['compile_seconds']:.1f} | "
            f"{r['train_seconds']:.1f} | {r['eval_seconds']:.1f} | {r['steps_per_second']:,} |"
        )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--task",
        default="breakout",
        help="task name (see `sweeper tasks`), e.g. breakout or hopper",
    )
    p.add_argument(
        "--agents",
        type=int,
        nargs="+",
        default=[4, 160, 400],
        help="agent counts, one program each",
    )
    p.add_argument(
        "--timesteps",
        type=int,
        default=1_000_000,
        help="transitions per agent (rounded down to whole iterations of 64 x 128 = 8,192, at least one)",
    )
    p.add_argument(
        "--row-seconds",
        type=float,
        default=None,
        help="bound each later row's training time near this many seconds by lowering its steps per "
        "agent from the previous row's throughput (default: every row trains --timesteps)",
    )
    p.add_argument(
        "--evals", type=int, default=1, help="intermediate evaluations (evaluation intervals)"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=2, help="episodes per evaluation, and of the final one"
    )
    p.add_argument("--num-layers", type=int, default=2)
    p.add_argument("--hidden-size", type=int, default=256)
    p.add_argument(
        "--out", default=None, help="JSON output (default benchmarks/results/scaling_<task>.json)"
    )
    args = p.parse_args()
    out = Path(args.out or REPO / "benchmarks" / "results" / f"scaling_{args.task}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    if min(args.agents) <= 0 or args.timesteps <= 0 or args.evals <= 0 or args.eval_episodes <= 0:
        sys.exit("--agents, --timesteps, --evals and --eval-episodes must be positive")

    batch = SHAPE["num_envs"] * SHAPE["rollout_length"]
    result = {
        "machine": machine(),
        "shape": {
            **SHAPE,
            "num_layers": args.num_layers,
            "hidden_size": args.hidden_size,
            "activation": "silu",
        },
        "args": vars(args),
        "rows": [],
    }
    print(
        f"devices: {result['machine']['devices']} (jax {jax.__version__}, jaxlib {jaxlib.__version__})",
        flush=True,
    )
    timesteps, prev = args.timesteps, None
    for agents in args.agents:
        if args.row_seconds is not None and prev is not None:
            budget = int(args.row_seconds * prev["steps_per_second"] / agents)
            timesteps = max(batch, min(args.timesteps, budget // batch * batch))
        row = measure(args.task, static_config(args, timesteps), agents)
        result["rows"].append(row)
        out.write_text(
            json.dumps(result, indent=2) + "\n"
        )  # after every row: a stopped run keeps its rows
        print(
            f"{args.task}: {agents} agents x {row['timesteps_per_agent']:,} steps: compile {row['compile_seconds']:.1f} s, "
            f"train {row['train_seconds']:.1f} s, eval {row['eval_seconds']:.1f} s, "
            f"{row['steps_per_second']:,} env steps/s",
            flush=True,
        )
        prev = row
    print()
    print(table(result["rows"]))
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
