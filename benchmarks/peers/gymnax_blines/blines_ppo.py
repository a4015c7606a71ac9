"""Peer run: gymnax-blines' PPO on Breakout-MinAtar, as MLGym packages it, one seed per process.

Runs inside the peer's venv (``benchmarks/peers/gymnax_blines/setup.sh``), never the project's
``.venv``; the project never imports this code. The PPO's source is not part of this repository:
the driver puts a checkout of MLGym's ``data/rlBreakoutMinAtar/src`` (``--src``, or
``$BLINES_SRC``: the folder holding ``config.yaml``, ``networks.py``, ``policy.py``, ``helpers.py``)
on ``sys.path`` and calls its own ``load_config``, ``get_model_ready`` and ``train_ppo`` unchanged:
its network (separate 2 x 256 ReLU actor and critic, flax's default kernel init, uniform(0.05)
biases), its loss (one optimizer, value coefficient 0.5, advantages standardised per minibatch),
its rollout loop and its evaluation (``--eval-episodes`` sampled-action episodes, the env's 1000-step
limit). What the driver sets, and nothing else:

* **Budget and evaluation cadence**: ``num_train_steps`` = ``--timesteps`` and
  ``evaluate_every_epochs`` so that ``--evals`` evaluations fall evenly over the run (the package's
  config evaluates every 5000 loop steps of 64 envs, i.e. every 320k env steps).
  ``num_test_rollouts`` = ``--eval-episodes`` (the package's 164 by default). Every other value is
  the package's ``config.yaml``, as printed in the JSON.
* **Seeds**: MLGym's ``train.py`` trains five models from seed 42, each initialised from its own
  split key but all trained from the same key; here one model per process: ``PRNGKey(seed)`` split
  once into the training key and the initialisation key, so two seeds differ in both.

Output (``--out``): one JSON file, ``{"peer": "gymnax-blines", "seed", "evals": [{"step",
"mean_return"}], "absolute": the last evaluation's mean, "config", "wall_seconds", "versions"}``,
the format ``benchmarks/peers/compare.py`` reads beside ``sweeper train --out``.

    .venv-blines/bin/python benchmarks/peers/gymnax_blines/blines_ppo.py --seed 21 --timesteps 1000000 \
        --src .blines-src/data/rlBreakoutMinAtar/src --out benchmarks/results/peers/gymnax_blines/breakout/blines_s21.json
"""

from __future__ import annotations

import argparse
import importlib.metadata as metadata
import json
import os
import sys
import time
import warnings
from pathlib import Path

# gymnax 0.0.8's MinAtar writes ints into bool arrays, and jax 0.4.38 warns of jax.tree_map: on every trace
warnings.filterwarnings("ignore", category=FutureWarning)
warnings.filterwarnings("ignore", category=DeprecationWarning)

LOOP_ENVS = 64  # the package's num_train_envs: env steps per step of its Python loop


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--seed", type=int, default=21)
    p.add_argument(
        "--timesteps", type=int, default=1_000_000, help="env steps (the package's num_train_steps)"
    )
    p.add_argument("--evals", type=int, default=10, help="evaluations spread evenly over the run")
    p.add_argument("--eval-episodes", type=int, default=164, help="the package's num_test_rollouts")
    p.add_argument(
        "--src",
        default=os.environ.get("BLINES_SRC"),
        help="MLGym's data/rlBreakoutMinAtar/src (default $BLINES_SRC)",
    )
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    if not args.src or not (Path(args.src) / "policy.py").is_file():
        p.error(
            f"--src (or $BLINES_SRC) must name MLGym's data/rlBreakoutMinAtar/src holding policy.py; got {args.src!r}"
        )
    if args.timesteps < LOOP_ENVS or args.evals < 1:
        p.error("--timesteps must be at least 64 and --evals at least 1")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    src = Path(args.src).resolve()
    sys.path.insert(0, str(src))
    import jax
    from helpers import load_config
    from networks import get_model_ready
    from policy import train_ppo

    config = load_config(str(src / "config.yaml"), args.seed).train_config
    loop_steps = args.timesteps // config.num_train_envs + 1  # what train_ppo iterates over
    config.num_train_steps = args.timesteps
    config.evaluate_every_epochs = max(1, loop_steps // args.evals)
    config.num_test_rollouts = args.eval_episodes

    rng, rng_init = jax.random.split(jax.random.PRNGKey(args.seed))
    model, params = get_model_ready(rng_init, config)
    start = time.time()
    steps, returns, _ = train_ppo(rng, config, model, params, None)
    wall = time.time() - start
    evals = [{"step": int(s), "mean_return": float(r)} for s, r in zip(steps, returns)]
    versions = {
        k: metadata.version(k)
        for k in ("jax", "jaxlib", "flax", "optax", "gymnax", "tensorflow-probability")
    }
    out = {
        "peer": "gymnax-blines",
        "task": "breakout",
        "seed": args.seed,
        "evals": evals,
        "absolute": evals[-1]["mean_return"] if evals else None,
        "config": config.toDict(),
        "wall_seconds": wall,
        "versions": versions,
        "source": str(src),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(args.out).with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(args.out)
    print(
        f"[gymnax-blines seed {args.seed}] last evaluation {out['absolute']} at {evals[-1]['step'] if evals else 0} "
        f"steps, {wall:.0f} s -> {args.out}",
        flush=True,
    )


if __name__ == "__main__":
    main()
