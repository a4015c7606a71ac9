"""Learning evidence with the paper's tuned hyperparameters (`--hparams paper`).

For each task, trains ``--seeds`` agents with the paper's base row for ``--timesteps`` steps and
``--evals`` intermediate evaluations, measures a uniformly random policy (legal actions where
masked) on the same evaluation protocol, and writes a JSON file and a learning-curve figure.

    .venv/bin/python benchmarks/learning.py --tasks hopper breakout game_2048 snake --timesteps 1000000

Results accumulate per task in ``--out``/learning.json (a task run again replaces its entry), so
tasks can be run one at a time, or in parallel with different ``--out`` folders.
"""

from __future__ import annotations

import argparse
import json
import os

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.distributions import CategoricalHead
from agents.envs import Box, make_env
from analysis.plots import steps_axis
from studies import tasks
from sweeper.config import env_options, resolve
from sweeper.execution import runner


def random_return(task: str, episodes: int, options: dict | None = None, seed: int = 0) -> float:
    """Mean return of a uniformly random policy over ``episodes`` episodes (legal actions only
    where the env's ``options`` apply action masks, as the trained agent's)."""
    env = make_env(tasks.get(task), options or {})

    def run(key):
        k0, key = jax.random.split(key)
        start = jax.vmap(env.reset)(jax.random.split(k0, episodes))

        def body(c):
            es, key, ret, done, t = c
            key, ka, ke = jax.random.split(key, 3)
            if isinstance(env.action_space, Box):
                a = jax.random.uniform(
                    ka,
                    (episodes, env.action_space.dim),
                    minval=env.action_space.low,
                    maxval=env.action_space.high,
                )
            else:
                a, _ = CategoricalHead(env.action_space.n).sample(
                    ka, jnp.zeros((episodes, env.action_space.n)), es.action_mask
                )
            nxt = jax.vmap(env.step)(jax.random.split(ke, episodes), es.state, a)
            return (
                nxt,
                key,
                ret + jnp.where(done, 0.0, nxt.reward),
                done | nxt.terminated | nxt.truncated,
                t + 1,
            )

        def cond(c):
            return (~jnp.all(c[3])) & (c[4] <= env.time_limit)

        c = (start, key, jnp.zeros(episodes), jnp.zeros(episodes, bool), 0)
        return jax.lax.while_loop(cond, body, c)[2].mean()

    return float(jax.jit(run)(jax.random.PRNGKey(seed)))


def _finish(ax, title: str) -> None:
    steps_axis(ax)
    ax.set_title(title)
    ax.set_ylabel("mean evaluation return")


def _write(fig, path: str) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot(results: dict, path: str) -> None:
    """One panel per task: each seed's evaluation curve, their mean, and the random policy."""
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.4), squeeze=False)
    for ax, (task, r) in zip(axes[0], results.items()):
        curves = np.array(r["eval_returns"], dtype=float)
        for c in curves:
            ax.plot(r["eval_steps"], c, color="tab:blue", alpha=0.35, lw=1)
        ax.plot(
            r["eval_steps"],
            np.nanmean(curves, axis=0),
            color="tab:blue",
            lw=2,
            label=f"PPO, paper hparams ({len(curves)} seeds)",
        )
        ax.axhline(r["random_return"], color="tab:red", ls="--", label="random policy")
        _finish(ax, task)
        ax.legend(fontsize=8)
    _write(fig, path)


def plot_compare(task: str, variants: dict[str, dict], path: str) -> None:
    """One panel: the seed-mean evaluation curve of ``task`` in each variant (label -> results),
    with each distinct random-policy return as a dashed line."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for i, (label, r) in enumerate(variants.items()):
        curves = np.array(r["eval_returns"], dtype=float)
        ax.plot(
            r["eval_steps"],
            np.nanmean(curves, axis=0),
            lw=2,
            marker="o",
            ms=3,
            color=plt.cm.tab10(i % 10),
            label=label,
        )
    for value in sorted({round(r["random_return"], 2) for r in variants.values()}):
        ax.axhline(value, color="grey", ls="--", lw=1)
        ax.annotate(
            f"random policy {value:g}",
            (0.01, value),
            xycoords=("axes fraction", "data"),
            fontsize=7,
            color="grey",
            va="bottom",
        )
    _finish(ax, f"{task}: mean evaluation return (seed mean)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    _write(fig, path)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--tasks", nargs="+", default=["hopper", "breakout", "game_2048", "snake"])
    p.add_argument("--timesteps", type=int, default=1_000_000)
    p.add_argument("--evals", type=int, default=10)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--episodes", type=int, default=32)
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a hyperparameter on top of the paper's row (repeatable), e.g. action_masks=false",
    )
    p.add_argument("--out", default="benchmarks/results/learning")
    p.add_argument(
        "--replot", action="store_true", help="only redraw learning.png from --out's learning.json"
    )
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="LABEL=JSON",
        help="only draw one panel comparing the first of --tasks across result files; writes --out/compare.png",
    )
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    if args.compare:
        variants = {}
        for item in args.compare:
            label, _, file = item.partition("=")
            with open(file) as f:
                variants[label] = json.load(f)[args.tasks[0]]
        plot_compare(args.tasks[0], variants, os.path.join(args.out, "compare.png"))
        return
    path = os.path.join(args.out, "learning.json")
    if args.replot:
        with open(path) as f:
            plot(json.load(f), os.path.join(args.out, "learning.png"))
        return
    results = {}
    if os.path.exists(path):  # tasks run separately accumulate in one file (a rerun replaces)
        with open(path) as f:
            results = json.load(f)
    for task in args.tasks:
        cfg = resolve(task, "baseline", "paper", args.sets, args.timesteps, "paper")
        cfg = type(cfg)(
            cfg.task,
            cfg.method,
            type(cfg.preset)(
                f"learning-{args.evals}",
                args.timesteps,
                args.evals,
                args.episodes,
                4 * args.episodes,
            ),
            args.timesteps,
            cfg.values,
        )
        res = runner.train([cfg] * args.seeds, list(range(args.seeds)))
        results[task] = {
            "random_return": random_return(task, 4 * args.episodes, env_options(cfg)),
            "eval_steps": list(res.agents[0].eval_steps),
            "eval_returns": [list(a.eval_returns) for a in res.agents],
            "final_returns": [a.final_return for a in res.agents],
            "steps_per_second": res.steps_per_second,
            "hyperparameters": cfg.hyperparameters(),
        }
        print(
            f"{task}: random {results[task]['random_return']:.2f}; final {results[task]['final_returns']}; "
            f"curve {np.round(np.nanmean(np.array(results[task]['eval_returns'], dtype=float), axis=0), 2).tolist()}",
            flush=True,
        )
        with open(path + ".tmp", "w") as f:
            json.dump(results, f, indent=2)
        os.replace(path + ".tmp", path)
    plot(results, os.path.join(args.out, "learning.png"))


if __name__ == "__main__":
    main()
