"""Peer run: the paper's own library, Stoix, training its ``ff_ppo`` with one of the paper's rows.

Runs inside the Stoix peer venv (``benchmarks/peers/stoix/setup.sh``), never the project's
``.venv``; the project never imports Stoix. Stoix's source is not part of this repository: the
driver puts a checkout of it (``--stoix-src``, or ``$STOIX_SRC``) on ``sys.path`` and runs its
own ``run_experiment``, learner, evaluator and absolute metric unchanged. What the driver adds:

* **Config**: Stoix's own Hydra defaults (``default_ff_ppo.yaml``, or
  ``default_ff_ppo_continuous.yaml`` for Brax) composed with the paper's row for the task, read
  from the project's ``studies/reference.py`` (pure Python, no JAX) and mapped onto Stoix's keys:
  num_envs -> ``arch.total_num_envs`` (one device, ``update_batch_size`` 1), rollout_length,
  num_epochs -> ``system.epochs``, num_minibatches, both learning rates, gamma, gae_lambda,
  clip_eps, max_grad_norm; ``system.decay_learning_rates=True`` (the paper annealed), 20
  evaluations of 128 sampled-action episodes, the absolute metric on 10 x 128 episodes.
* **Reward scale**: Stoix's ff_ppo of 2024 has no reward scale (the paper's fork had one; the
  library's later ff_ppo multiplies the rollout's rewards by ``system.reward_scale`` before GAE).
  The driver multiplies the *training* environment's rewards by the row's reward_scale, which is
  the same thing; the evaluation environment is left unscaled.
* **Time limit** (Jumanji's 2048 only): Game2048 has none, and Stoix's evaluator steps each episode
  until it ends (a ``while_loop`` without a bound), so an evaluation hangs once the policy repeats
  a move that changes nothing (masks are off, as in the library); seen here, seed 21 evaluated for
  25 min after 100k steps before it was stopped. ``--time-limit`` (default 4000 for game_2048, the
  limit this project imposes) ends an episode there with discount 0 (a termination, as the
  project's default), by a jumanji wrapper under Stoix's own wrappers, so training resets there too.
* **Stubs** for libraries that Stoix's ``make_env`` and logger import at module level but an
  ff_ppo run on gymnax / Jumanji / Brax never calls (jaxmarl, pgx, popjym, xminigrid, neptune,
  wandb, marl_eval): stand-in modules, only for those not installed, so the venv holds what the
  run uses and nothing else.
* **Logging**: Stoix's ``StoixLogger`` is swapped for a recorder of the evaluation returns, the
  absolute metric and the training entropy; one JSON file per run (``--out``).

    .venv-stoix/bin/python benchmarks/peers/stoix/stoix_ppo.py --task breakout --seed 21 \
        --timesteps 2000000 --out benchmarks/results/peers/stoix/breakout_s21.json
"""

from __future__ import annotations

import argparse
import importlib.abc
import importlib.machinery
import importlib.metadata as metadata
import importlib.util
import json
import os
import sys
import time
import types
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
# gymnax 0.0.8's MinAtar writes ints into bool arrays; jax warns on every trace
warnings.filterwarnings(
    "ignore", message="scatter inputs have incompatible types", category=FutureWarning
)
STUBBED = ("jaxmarl", "pgx", "popjym", "xminigrid", "neptune", "wandb", "marl_eval")

# Stoix defaults file -> its system module (stoix/systems/ppo/)
SYSTEMS = {"default_ff_ppo": "ff_ppo", "default_ff_ppo_continuous": "ff_ppo_continuous"}

# episode length imposed where the environment has none (see the module docstring), per task
TIME_LIMITS = {"game_2048": 4000}

# task -> (Stoix defaults file, env config group, scenario overrides)
TASKS = {
    "breakout": ("default_ff_ppo", "gymnax/breakout", []),
    "game_2048": ("default_ff_ppo", "jumanji/2048", []),
    # Stoix of 2024 ships Brax configs for ant, halfcheetah and humanoid; hopper is the same file
    # with the scenario renamed (brax.envs.create("hopper", backend="spring"))
    "hopper": (
        "default_ff_ppo_continuous",
        "brax/ant",
        ["env.scenario.name=hopper", "env.scenario.task_name=hopper"],
    ),
}


class _StubMeta(type):
    """A stand-in class: registry look-ups find nothing, attribute access finds more stand-ins."""

    def __contains__(cls, item):
        return False

    def __iter__(cls):
        return iter(())

    def __getattr__(cls, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _StubMeta(name, (), {})


class _StubModule(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        if name in ("available_envs",):
            return lambda *a, **k: ()
        return _StubMeta(name, (), {})


class _StubFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def __init__(self, names):
        self.names = set(names)

    def find_spec(self, fullname, path, target=None):
        if fullname.split(".")[0] in self.names:
            return importlib.machinery.ModuleSpec(fullname, self, is_package=True)
        return None

    def create_module(self, spec):
        module = _StubModule(spec.name)
        module.__path__ = []
        return module

    def exec_module(self, module):
        pass


def install_stubs() -> list[str]:
    """Stand-ins for the libraries in ``STUBBED`` that are not installed; returns their names."""
    missing = [n for n in STUBBED if importlib.util.find_spec(n) is None]
    sys.meta_path.insert(0, _StubFinder(missing))
    return missing


def paper_row(task: str) -> dict:
    sys.path.insert(0, str(ROOT))
    try:
        from studies.reference import PAPER_BASE
    finally:
        sys.path.pop(0)
    return dict(PAPER_BASE[task])


def overrides(
    task: str, row: dict, seed: int, timesteps: int, evals: int, episodes: int
) -> list[str]:
    _, env_group, scenario = TASKS[task]
    return [
        f"env={env_group}",
        *scenario,
        f"arch.seed={seed}",
        f"arch.total_timesteps={timesteps}",
        f"arch.total_num_envs={row['num_envs']}",
        "arch.update_batch_size=1",
        f"arch.num_evaluation={evals}",
        f"arch.num_eval_episodes={episodes}",
        "arch.evaluation_greedy=False",
        "arch.absolute_metric=True",
        f"system.rollout_length={row['rollout_length']}",
        f"system.epochs={row['num_epochs']}",
        f"system.num_minibatches={row['num_minibatches']}",
        f"system.actor_lr={row['actor_lr']}",
        f"system.critic_lr={row['critic_lr']}",
        f"system.gamma={row['gamma']}",
        f"system.gae_lambda={row['gae_lambda']}",
        f"system.clip_eps={row['clip_eps']}",
        f"system.max_grad_norm={row['max_grad_norm']}",
        "system.decay_learning_rates=True",
        "logger.use_console=False",
    ]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", choices=sorted(TASKS), required=True)
    p.add_argument("--seed", type=int, default=21)
    p.add_argument("--timesteps", type=int, default=2_000_000)
    p.add_argument("--evals", type=int, default=20)
    p.add_argument("--eval-episodes", type=int, default=128)
    p.add_argument(
        "--obs",
        choices=("flat", "image"),
        default="flat",
        help="flat: the task config's FlattenObservationWrapper (Stoix's MinAtar default, for "
        "its MLP); image: no flattening, observations cast to float32 [H, W, C] (for "
        "--set network=cnn)",
    )
    p.add_argument(
        "--time-limit",
        type=int,
        default=None,
        help="end Jumanji episodes after this many steps, discount 0 (default: game_2048 4000, "
        "else none; 0: none)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="extra Hydra override, e.g. system.standardize_advantages=False (repeatable)",
    )
    p.add_argument(
        "--stoix-src",
        default=os.environ.get("STOIX_SRC"),
        help="a checkout of EdanToledo/Stoix (the directory holding stoix/); default $STOIX_SRC",
    )
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    src = Path(args.stoix_src or "")
    if not args.stoix_src or not (src / "stoix" / "systems" / "ppo").is_dir():
        sys.exit(
            f"error: --stoix-src (or $STOIX_SRC) must name a Stoix checkout holding stoix/systems/ppo; got {args.stoix_src!r}"
        )

    stubbed = install_stubs()
    sys.path.insert(0, str(src))
    import importlib

    import jax
    import jax.numpy as jnp
    import numpy as np
    from hydra import compose, initialize_config_dir
    from jumanji.wrappers import Wrapper
    from omegaconf import OmegaConf

    ff_ppo = importlib.import_module(f"stoix.systems.ppo.{SYSTEMS[TASKS[args.task][0]]}")
    from stoix.utils import make_env
    from stoix.utils.logger import LogEvent

    row = paper_row(args.task)
    defaults = TASKS[args.task][0]
    if args.obs == "image":
        args.set = ["~env.wrapper", *args.set]
    with initialize_config_dir(config_dir=str(src / "stoix" / "configs"), version_base="1.2"):
        cfg = compose(
            defaults,
            overrides=overrides(
                args.task, row, args.seed, args.timesteps, args.evals, args.eval_episodes
            )
            + args.set,
        )
    OmegaConf.set_struct(cfg, False)

    class RewardScale(Wrapper):
        """Training rewards times the row's reward_scale (the later Stoix's ``r_t * reward_scale``)."""

        def step(self, state, action):
            state, ts = self._env.step(state, action)
            return state, ts.replace(reward=ts.reward * jnp.float32(row["reward_scale"]))

    class FloatObservation(Wrapper):
        """agent_view cast to float32, unflattened (``--obs image``; gymnax's MinAtar boards are bool)."""

        def _cast(self, ts):
            obs = ts.observation
            return ts.replace(
                observation=obs._replace(agent_view=obs.agent_view.astype(jnp.float32))
            )

        def reset(self, key):
            state, ts = self._env.reset(key)
            return state, self._cast(ts)

        def step(self, state, action):
            state, ts = self._env.step(state, action)
            return state, self._cast(ts)

        def observation_spec(self):
            spec = self._env.observation_spec()
            from jumanji.specs import Array

            return spec.replace(agent_view=Array(shape=spec.agent_view.shape, dtype=jnp.float32))

    limit = TIME_LIMITS.get(args.task, 0) if args.time_limit is None else args.time_limit
    if limit and args.task in ("game_2048",):
        from jumanji.types import StepType

        class StepLimit(Wrapper):
            """The episode ends (LAST, discount 0) at ``limit`` steps: jumanji's own ``step_count``."""

            def step(self, state, action):
                state, ts = self._env.step(state, action)
                cut = (state.step_count >= limit) & ~ts.last()
                return state, ts.replace(
                    step_type=jnp.where(cut, StepType.LAST, ts.step_type),
                    discount=jnp.where(cut, 0.0, ts.discount).astype(ts.discount.dtype),
                )

        jumanji_make = make_env.jumanji.make
        make_env.jumanji = types.SimpleNamespace(
            make=lambda *a, **k: StepLimit(jumanji_make(*a, **k))
        )

    made = make_env.make

    def make_scaled(config):
        env, eval_env = made(config)
        if args.obs == "image":
            env, eval_env = FloatObservation(env), FloatObservation(eval_env)
        return RewardScale(env), eval_env

    ff_ppo.environments.make = make_scaled

    record: dict = {"evals": [], "train": []}
    started = time.time()

    class Recorder:
        """Stands in for StoixLogger: keeps what the comparison needs."""

        def __init__(self, config):
            pass

        def log(self, metrics, t, t_eval, event):
            if event == LogEvent.EVAL:
                ret = float(np.mean(metrics["episode_return"]))
                record["evals"].append(
                    {
                        "step": int(t),
                        "mean_return": ret,
                        "episodes": int(np.size(metrics["episode_return"])),
                    }
                )
                print(
                    f"[stoix {args.task} seed {args.seed}] step {t}: eval {ret:.3f} "
                    f"({time.time() - started:.0f} s)",
                    flush=True,
                )
            elif event == LogEvent.ABSOLUTE:
                record["absolute"] = float(np.mean(metrics["episode_return"]))
                record["absolute_episodes"] = int(np.size(metrics["episode_return"]))
            elif event == LogEvent.TRAIN:
                record["train"].append(
                    {"step": int(t), **{k: float(np.mean(v)) for k, v in metrics.items()}}
                )

        def stop(self):
            pass

    ff_ppo.StoixLogger = Recorder
    ff_ppo.pprint = lambda *a, **k: None
    t0 = time.time()
    ff_ppo.run_experiment(cfg)
    out = {
        "peer": "stoix",
        "stoix_src": str(src),
        "task": args.task,
        "seed": args.seed,
        "paper_row": row,
        "overrides": overrides(
            args.task, row, args.seed, args.timesteps, args.evals, args.eval_episodes
        )
        + args.set,
        "obs": args.obs,
        "time_limit": limit or None,
        "stubbed_modules": stubbed,
        "versions": {
            m: metadata.version(m)
            for m in (
                "jax",
                "jaxlib",
                "flax",
                "optax",
                "distrax",
                "gymnax",
                "jumanji",
                "brax",
                "tensorflow-probability",
            )
        },
        "devices": [str(d) for d in jax.devices()],
        "wall_seconds": time.time() - t0,
        **record,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(
        f"[stoix {args.task} seed {args.seed}] absolute {out.get('absolute')} -> {args.out}",
        flush=True,
    )


if __name__ == "__main__":
    main()
