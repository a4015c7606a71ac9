"""Peer measurement: rejax PPO training throughput, for a side-by-side with this project's trainer.

Runs inside ``.venv-rejax/`` (made by ``benchmarks/peers/setup_rejax.sh``), never the project's
``.venv``. Trains ``--seeds`` rejax PPO agents in one program, ``jax.jit(jax.vmap(algo.train))``
over PRNG keys as rejax's README does, and prints ONE JSON line. Compilation (``.lower().compile()``)
is timed apart from the compiled call (``block_until_ready``); ``steps_per_second`` counts every
agent's environment steps over the compiled call's wall time.

Evaluation is out of the timed program: rejax's ``eval_callback`` (128 evaluation episodes per
call) is replaced by a no-op, the initial evaluation is skipped, and ``--eval-freq`` defaults to
the whole budget, so training is one ``fori_loop`` of PPO iterations. rejax rounds the budget up
to whole iterations (``num_envs * num_steps`` steps): ``timesteps_per_agent`` is what ran.

Threads: as in the project's trainer (``agents/_xla.py``), XLA:CPU's client is created while the
process is pinned to one core, so its thread pool inherits a one-core affinity, and the main
thread's affinity is restored at once. The core is the project's own choice
(``agents/cpu_affinity.py``, loaded by file path, pure Python: the core fewest threads are pinned
to; ``SWEEPER_XLA_CPU_CORE=N``, ``--cpu-core N`` or ``taskset -c N`` pick it). ``--threads all``
leaves XLA's pool on every core.

    .venv-rejax/bin/python benchmarks/peers/rejax_ppo.py --task breakout --seeds 4 --timesteps 1000000
    .venv-rejax/bin/python benchmarks/peers/rejax_ppo.py --task hopper --smoke
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings

# gymnax 0.0.9's MinAtar writes ints into bool arrays; jax 0.10 warns on every trace
warnings.filterwarnings(
    "ignore", message="scatter inputs have incompatible types", category=FutureWarning
)

TASKS = {
    # rejax env string, env kwargs (rejax.compat.create passes them on to the env's maker)
    "breakout": ("Breakout-MinAtar", {}),  # gymnax MinAtar, obs 10x10x4 float32, 3 actions
    "hopper": (
        "brax/hopper",
        {"backend": "spring"},
    ),  # brax.envs.create("hopper", backend="spring")
}


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", choices=sorted(TASKS), required=True)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument(
        "--timesteps", type=int, default=1_000_000, help="per agent; rounded up to whole iterations"
    )
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--num-steps", type=int, default=128)
    p.add_argument("--num-epochs", type=int, default=4)
    p.add_argument("--num-minibatches", type=int, default=8)
    p.add_argument(
        "--hidden",
        default="256,256",
        help="hidden layer sizes of actor and critic, comma-separated",
    )
    p.add_argument(
        "--activation",
        default="relu",
        help="a flax.linen activation name (actor and critic; relu, as this "
        "trainer's default since issue 32)",
    )
    p.add_argument(
        "--eval-freq",
        type=int,
        default=0,
        help="steps between rejax evaluation callbacks; 0 (default) = the whole budget, i.e. one segment",
    )
    p.add_argument(
        "--eval",
        action="store_true",
        help="keep rejax's default evaluation callback (128 episodes) instead of a no-op; off for timing",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="timed calls of the compiled program; train_seconds is the best",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="base PRNG seed; agents get jax.random.split(key, seeds)",
    )
    p.add_argument("--threads", choices=["1", "all"], default="1")
    p.add_argument("--cpu-core", type=int, default=None, help="core to pin to with --threads 1")
    p.add_argument(
        "--smoke",
        action="store_true",
        help="tiny budget (2 iterations of a 16x16 batch), for checking",
    )
    args = p.parse_args(argv)
    if args.smoke:
        args.num_envs, args.num_steps, args.num_minibatches = 16, 16, 4
        args.timesteps = 2 * args.num_envs * args.num_steps
    return args


def _cpu_affinity_module():
    """The project's ``agents/cpu_affinity.py`` (pure Python), loaded by path: no project install needed."""
    import importlib.util

    path = os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "..", "..", "agents", "cpu_affinity.py"
    )
    spec = importlib.util.spec_from_file_location("_sweeper_cpu_affinity", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def create_cpu_client(args) -> tuple[int, int | None]:
    """Create JAX's CPU client with its pool pinned to one core (as ``agents/_xla.py``); (threads, core)."""
    import jax

    if args.threads == "all" or not hasattr(os, "sched_setaffinity"):
        jax.devices("cpu")
        return (
            len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        ), None
    aff = _cpu_affinity_module()
    previous = os.sched_getaffinity(0)
    with aff.machine_lock():  # processes starting together see each other's pinned pool
        if args.cpu_core is not None:
            if args.cpu_core not in previous:
                raise SystemExit(
                    f"--cpu-core {args.cpu_core} is not allowed; allowed: {sorted(previous)}"
                )
            core = args.cpu_core
        else:
            core = aff.choose_core(previous)
        try:
            os.sched_setaffinity(0, {core})
            jax.devices("cpu")  # creates the CPU client (and its thread pool) now
        finally:
            os.sched_setaffinity(0, previous)
    return 1, core


def main(argv=None) -> None:
    args = parse_args(argv)
    threads, core = create_cpu_client(args)  # before any other JAX work

    from importlib.metadata import version

    import jax
    import rejax

    env_id, env_kwargs = TASKS[args.task]
    hidden = tuple(int(h) for h in args.hidden.split(","))
    iteration_steps = args.num_envs * args.num_steps
    iterations = math.ceil(args.timesteps / iteration_steps)
    eval_freq = args.eval_freq or iterations * iteration_steps
    # what rejax's OnPolicyMixin.train runs: ceil(total / eval_freq) segments of
    # ceil(eval_freq / iteration_steps) iterations each
    segments = math.ceil(args.timesteps / eval_freq)
    steps_per_agent = segments * math.ceil(eval_freq / iteration_steps) * iteration_steps

    config = {
        "env": env_id,
        "env_params": env_kwargs,
        "agent_kwargs": {"hidden_layer_sizes": hidden, "activation": args.activation},
        "total_timesteps": args.timesteps,
        "eval_freq": eval_freq,
        "skip_initial_evaluation": True,
        "num_envs": args.num_envs,
        "num_steps": args.num_steps,
        "num_epochs": args.num_epochs,
        "num_minibatches": args.num_minibatches,
        "learning_rate": 2.5e-4,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip_eps": 0.2,
        "ent_coef": 0.01,
        "vf_coef": 0.5,
        "max_grad_norm": 0.5,
        "normalize_observations": False,
        "normalize_rewards": False,
    }
    algo = rejax.PPO.create(**config)
    if not args.eval:
        algo = algo.replace(eval_callback=lambda algo, ts, rng: ())

    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.seeds)
    train = jax.jit(jax.vmap(algo.train))

    t0 = time.perf_counter()
    compiled = train.lower(keys).compile()
    compile_seconds = time.perf_counter() - t0

    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        out = compiled(keys)
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    train_seconds = min(times)

    ts, _ = out
    global_step = [int(s) for s in jax.device_get(ts.global_step)]
    assert all(s == steps_per_agent for s in global_step), (global_step, steps_per_agent)

    obs_shape = tuple(int(d) for d in algo.obs_space.shape)
    action_space = algo.action_space
    actions = int(action_space.n) if algo.discrete else int(math.prod(action_space.shape))
    json_config = {
        k: v for k, v in config.items() if k not in ("env", "env_params", "agent_kwargs")
    }
    json_config.update(
        {
            "env_kwargs": env_kwargs,
            "hidden_layer_sizes": list(hidden),
            "activation": args.activation,
            "separate_actor_critic": True,
            "lr_schedule": "constant",
            "optimizer": "clip_by_global_norm+adam(eps=1e-8), one per network",
            "value_clipping": True,
            "advantage_normalization": "per minibatch",
            "eval_callback": "rejax default" if args.eval else "none",
        }
    )
    result = {
        "peer": "rejax",
        "version": version("rejax"),
        "jax": jax.__version__,
        "jaxlib": version("jaxlib"),
        "gymnax": version("gymnax"),
        "brax": version("brax") if args.task == "hopper" else None,
        "backend": jax.default_backend(),
        "task": args.task,
        "env_id": env_id,
        "obs_shape": list(obs_shape),
        "obs_dim": math.prod(obs_shape),
        "actions": actions,
        "discrete": bool(algo.discrete),
        "seeds": args.seeds,
        "timesteps_requested": args.timesteps,
        "timesteps_per_agent": steps_per_agent,
        "iterations": segments * math.ceil(eval_freq / iteration_steps),
        "num_envs": args.num_envs,
        "num_steps": args.num_steps,
        "num_epochs": args.num_epochs,
        "num_minibatches": args.num_minibatches,
        "minibatch_size": iteration_steps // args.num_minibatches,
        "compile_seconds": round(compile_seconds, 3),
        "train_seconds": round(train_seconds, 3),
        "train_seconds_all": [round(t, 3) for t in times],
        "steps_per_second": round(args.seeds * steps_per_agent / train_seconds, 1),
        "threads": threads,
        "cpu_core": core,
        "smoke": args.smoke,
        "config": json_config,
    }
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    sys.exit(main())
