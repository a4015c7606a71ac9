"""Where a PPO iteration's time goes, its FLOPs per env step, and the share of the cores' peak.

For each task, trains 4 agents with the performance issue's shape (64 envs x 128 rollout steps,
8 minibatches, SiLU MLPs of ``--layers`` x 256) twice, with 1 and with ``--epochs`` update epochs,
so that the difference is the update epochs' cost and the rest is the rollout (policy, critic
and environment steps) plus GAE. The evaluation (``--eval-episodes`` episodes per agent) is timed
on its own, and so are the environment's steps under random actions (``env_throughput``'s
measure: the rollout's floor).

FLOPs are counted from the network shapes (2 per multiply-add): the rollout runs actor and critic
forward once per env step; each update epoch runs them forward and backward (about 3x forward) once
per env step. The cores' practical peak is what XLA reaches on a 2048 x 2048 float32 matmul on the
same devices; the nominal one is the FMA units' at the nominal clock (``nominal_peak_gflops``). Compilation is excluded everywhere.

    .venv/bin/python benchmarks/profile.py [--tasks breakout hopper] [--iterations 8]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from agents import _xla  # noqa: E402,F401  (one XLA device per core, before any JAX work)

# isort: split
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from agents.config import StaticConfig  # noqa: E402
from agents.run import train_batch  # noqa: E402
from sweeper.config import env_options, resolve, traced_values  # noqa: E402
from sweeper.execution.runner import describe_env  # noqa: E402


def macs_per_forward(obs: int, out: int, layers: int, width: int) -> int:
    sizes = [obs] + [width] * layers + [out]
    return sum(a * b for a, b in zip(sizes, sizes[1:]))


def peak_gflops(n: int = 2048, repeats: int = 5) -> float:
    """float32 matmul GFLOP/s on every local device at once (one n x n product per device)."""
    devices = jax.local_devices()
    mesh = jax.sharding.Mesh(devices, ("d",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("d"))
    a = jax.device_put(jnp.ones((len(devices), n, n), jnp.float32), sharding)
    f = jax.jit(lambda x: jnp.einsum("bij,bjk->bik", x, x))
    f(a).block_until_ready()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        f(a).block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return 2 * n**3 * len(devices) / best / 1e9


def nominal_peak_gflops(cpuinfo: str = "/proc/cpuinfo") -> float | None:
    """fp32 FMA peak of this process's cores at the nominal clock: 2 FMA units x 16 lanes x 2 FLOP
    per cycle with AVX-512 (8 lanes with AVX2 only), times MHz, times cores; None if unknown."""
    try:
        text = open(cpuinfo).read()
    except OSError:
        return None
    mhz = [float(line.split(":")[1]) for line in text.splitlines() if line.startswith("cpu MHz")]
    if not mhz:
        return None
    lanes = 16 if " avx512f" in text else 8
    return 2 * lanes * 2 * mhz[0] / 1e3 * len(os.sched_getaffinity(0))


def timed(task: str, epochs: int, iterations: int, layers: int, eval_episodes: int) -> dict:
    cfg = resolve(task, "baseline", "smoke", {})
    static = StaticConfig(
        num_envs=64,
        rollout_length=128,
        num_epochs=epochs,
        num_minibatches=8,
        total_timesteps=64 * 128 * iterations,
        num_evals=1,
        eval_episodes=eval_episodes,
        final_eval_episodes=eval_episodes,
        num_layers=layers,
        hidden_size=256,
    )
    rows = [traced_values(cfg.values)] * 4
    r = train_batch(task, static, rows, [0, 1, 2, 3], env_options(cfg))
    return {
        "learn_seconds": r.train_seconds - r.eval_seconds,
        "eval_seconds": r.eval_seconds,
        "steps": 4 * r.total_timesteps,
        "compile_seconds": r.compile_seconds,
    }


def profile(task: str, epochs: int, iterations: int, layers: int, eval_episodes: int) -> dict:
    env = describe_env(task)
    one = timed(task, 1, iterations, layers, eval_episodes)
    full = timed(task, epochs, iterations, layers, eval_episodes)
    per_epoch = (full["learn_seconds"] - one["learn_seconds"]) / (epochs - 1)
    rollout = one["learn_seconds"] - per_epoch
    obs = int(jnp.prod(jnp.array(env["obs_shape"])))
    action = env["action"]
    out = int(action.split("(")[1].split(")")[0].split(",")[0])
    actor, critic = macs_per_forward(obs, out, layers, 256), macs_per_forward(obs, 1, layers, 256)
    flop = 2 * (actor + critic) * (1 + 3 * epochs)
    rate = full["steps"] / full["learn_seconds"]
    return {
        "task": task,
        "agents": 4,
        "epochs": epochs,
        "steps": full["steps"],
        "env_steps_per_second": round(rate),
        "learn_seconds": round(full["learn_seconds"], 2),
        "rollout_and_gae_seconds": round(rollout, 2),
        "update_epochs_seconds": round(per_epoch * epochs, 2),
        "eval_seconds": round(full["eval_seconds"], 2),
        "eval_episodes_per_agent": eval_episodes,
        "mflop_per_env_step": round(flop / 1e6, 2),
        "gflops": round(flop * rate / 1e9, 1),
        "compile_seconds": round(full["compile_seconds"], 1),
    }


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--tasks", nargs="+", default=["breakout", "hopper"])
    p.add_argument(
        "--iterations", type=int, default=8, help="PPO iterations of 64 x 128 steps per agent"
    )
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--eval-episodes", type=int, default=8)
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "profile.json"))
    args = p.parse_args()
    peak = peak_gflops()
    rows = []
    for task in args.tasks:
        layers = (
            4
            if task in ("hopper", "walker2d", "ant", "halfcheetah", "humanoid", "humanoidstandup")
            else 2
        )
        rows.append(profile(task, args.epochs, args.iterations, layers, args.eval_episodes))
        rows[-1]["share_of_peak"] = round(rows[-1]["gflops"] / peak, 2)
        print(json.dumps(rows[-1]), flush=True)
    nominal = nominal_peak_gflops()
    result = {
        "devices": [str(d) for d in jax.local_devices()],
        "cores": len(os.sched_getaffinity(0)),
        "matmul_peak_gflops": round(peak, 1),
        "nominal_peak_gflops": nominal and round(nominal, 1),
        "rows": rows,
    }
    for r in rows:
        r["share_of_nominal_peak"] = nominal and round(r["gflops"] / nominal, 2)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"| task | env steps/s | rollout + GAE | {args.epochs} update epochs | MFLOP/step | GFLOP/s | "
        f"of the {peak:.0f} GFLOP/s matmul peak |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        total = r["rollout_and_gae_seconds"] + r["update_epochs_seconds"]
        print(
            f"| {r['task']} | {r['env_steps_per_second']:,} | {r['rollout_and_gae_seconds']} s "
            f"({r['rollout_and_gae_seconds'] / total:.0%}) | {r['update_epochs_seconds']} s "
            f"({r['update_epochs_seconds'] / total:.0%}) | {r['mflop_per_env_step']} | {r['gflops']} | "
            f"{r['share_of_peak']:.0%} |"
        )


if __name__ == "__main__":
    main()
