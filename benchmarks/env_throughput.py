"""Raw environment throughput: steps per second of each task's adapter under jit + vmap + scan.

Uniformly random actions (restricted to legal actions where the adapter returns a mask; uniform in
[low, high] for continuous tasks), auto-resets included, no network. Compilation is excluded: the
rollout is compiled and run once, then a second call with a different key is timed with
``block_until_ready``.

    PYTHONPATH=. python benchmarks/env_throughput.py --tasks hopper maze --num-envs 64 --steps 200

Writes ``{task: steps_per_second}`` as JSON to ``--out`` and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from agents.envs import make_env
from studies import tasks as task_registry


def _random_action(env, key: jax.Array, mask: jax.Array) -> jax.Array:
    space = env.action_space
    if hasattr(space, "n"):  # Discrete: uniform over the legal actions
        logits = jnp.where(mask, 0.0, -jnp.inf)
        logits = jnp.where(jnp.any(mask), logits, 0.0)  # no legal action: uniform over all
        return jax.random.categorical(key, logits).astype(jnp.int32)
    return jax.random.uniform(key, (space.dim,), jnp.float32, space.low, space.high)


def make_rollout(env, num_envs: int, steps: int):
    """A jitted function key -> total reward (a value to block on) running ``steps`` steps."""

    def rollout(key: jax.Array) -> jax.Array:
        key, reset_key = jax.random.split(key)
        first = jax.vmap(env.reset)(jax.random.split(reset_key, num_envs))

        def body(carry, _):
            es, key = carry
            key, act_key, step_key = jax.random.split(key, 3)
            actions = jax.vmap(lambda k, m: _random_action(env, k, m))(
                jax.random.split(act_key, num_envs), es.action_mask
            )
            nxt = jax.vmap(env.step)(jax.random.split(step_key, num_envs), es.state, actions)
            return (nxt, key), nxt.reward.sum()

        _, rewards = jax.lax.scan(body, (first, key), None, steps)
        return rewards.sum()

    return jax.jit(rollout)


def measure(task_name: str, num_envs: int, steps: int) -> tuple[float, float]:
    """(steps per second, compile + first-run seconds) of ``task_name``."""
    env = make_env(task_registry.get(task_name))
    rollout = make_rollout(env, num_envs, steps)
    start = time.perf_counter()
    jax.block_until_ready(rollout(jax.random.PRNGKey(0)))
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    jax.block_until_ready(rollout(jax.random.PRNGKey(1)))
    elapsed = time.perf_counter() - start
    return num_envs * steps / elapsed, compile_s


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--tasks",
        nargs="+",
        default=list(task_registry.TASKS),
        help="task names (default: all tasks of studies.tasks.TASKS)",
    )
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/env_throughput.json"))
    args = parser.parse_args(argv)
    for name in args.tasks:
        task_registry.get(name)  # fail fast on unknown names

    results: dict[str, float] = {}
    rows = []
    for name in args.tasks:
        sps, compile_s = measure(name, args.num_envs, args.steps)
        results[name] = sps
        task = task_registry.get(name)
        rows.append(f"| {name} | {task.suite} | {sps:,.0f} | {compile_s:.1f} |")
        print(f"{name}: {sps:,.0f} steps/s (compile {compile_s:.1f} s)", flush=True)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print()
    print(
        f"Raw env throughput: {args.num_envs} envs x {args.steps} steps, "
        f"{jax.default_backend()} ({jax.device_count()} device)"
    )
    print()
    print("| task | suite | steps/s | compile s |")
    print("|---|---|---:|---:|")
    print("\n".join(rows))
    print(f"\nwrote {args.out}")
    return results


if __name__ == "__main__":
    main()
