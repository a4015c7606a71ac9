"""The bisection of issue 32: this trainer at gymnax-blines' hyperparameters, one piece of its PPO
at a time, beside the peer's own curve (``run.sh``).

Every arm is ``sweeper train --task breakout --preset paper --timesteps STEPS --seeds N --seed
FIRST`` with gymnax-blines' hyperparameters (``HYPERPARAMETERS``: its ``config.yaml`` under this
project's names) and the arm's own trainer options (``ARMS``). ``forward`` arms start from this
trainer's defaults (as they were before issue 32) and add gymnax-blines' pieces one at a time;
``match`` is all of them, and the ``match-no-*`` arms take one piece back out each. An arm's JSON
(``sweeper train --out``) goes to ``ours_<arm>.json`` in the output folder; an arm already there
is skipped, and a stopped arm resumes from its checkpoint (``--checkpoint``), so the command
resumes after any stop.

    .venv/bin/python benchmarks/peers/gymnax_blines/bisection.py                 # every arm, 1M steps, seeds 21-24
    .venv/bin/python benchmarks/peers/gymnax_blines/bisection.py --arms match relu --seeds 2
    .venv/bin/python benchmarks/peers/gymnax_blines/bisection.py --list          # the arms and their flags
    .venv/bin/python benchmarks/peers/gymnax_blines/bisection.py --args match > benchmarks/peers/gymnax_blines/matching.args
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]

# gymnax-blines' config.yaml (MLGym data/rlBreakoutMinAtar/src) in this project's names
HYPERPARAMETERS = {
    "num_envs": 64,
    "rollout_length": 128,
    "num_epochs": 4,
    "num_minibatches": 8,
    "actor_lr": 5e-4,
    "critic_lr": 5e-4,
    "gamma": 0.999,
    "gae_lambda": 0.95,
    "clip_eps": 0.2,
    "max_grad_norm": 0.5,
    "ent_coef": 0.01,
    "reward_scale": 1,
    "num_layers": 2,
    "hidden_size": 256,
}
# this trainer as it was before issue 32, whatever today's defaults are
OURS = {
    "activation": "silu",
    "kernel_init": "orthogonal",
    "bias_init": "zeros",
    "optimizer": "separate",
    "vf_coef": 1.0,
    "lr_schedule": "iteration",
    "adv_norm": "batch",
}
# gymnax-blines' PPO as trainer options (its networks.py and policy.py)
BLINES = {
    "activation": "relu",
    "kernel_init": "lecun_normal",
    "bias_init": "uniform",
    "optimizer": "joint",
    "vf_coef": 0.5,
    "lr_schedule": "constant",
    "adv_norm": "minibatch",
}
# the pieces, each one or more options that only make sense together
PIECES = {
    "relu": ("activation",),
    "constant": ("lr_schedule",),
    "init": ("kernel_init", "bias_init"),
    "joint": ("optimizer", "vf_coef"),
    "minibatch": ("adv_norm",),
}


def _arm(base: dict, source: dict, pieces: tuple[str, ...]) -> dict:
    return {**base, **{k: source[k] for p in pieces for k in PIECES[p]}}


def arms() -> dict[str, dict]:
    """Arm name -> trainer options: forward (ours + pieces, cumulative; 'relu' is today's defaults),
    match (``matching.args``), match less one piece, two pairs."""
    out = {"ours": dict(OURS)}
    order = tuple(PIECES)
    for i in range(1, len(order) + 1):
        name = "+".join(order[:i]) if i < len(order) else "match"
        out[name] = _arm(OURS, BLINES, order[:i])
    for piece in order:
        out[f"match-no-{piece}"] = _arm(BLINES, OURS, (piece,))
    out["ours+relu+init"] = _arm(OURS, BLINES, ("relu", "init"))
    out["ours+relu+joint"] = _arm(OURS, BLINES, ("relu", "joint"))
    return out


def flags(options: dict) -> list[str]:
    out = []
    for k, v in {**HYPERPARAMETERS, **options}.items():
        out += ["--set", f"{k}={v}"]
    return out


def _compare_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("peer_compare", HERE.parent / "compare.py")
    compare = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(compare)
    return compare


def table(folder: Path) -> None:
    """One markdown row per curve: seeds, the last evaluation (each seed and the mean), the mean of
    every evaluation (the area under the curve over the run, less noisy than one point) and the
    final (absolute) returns."""
    import numpy as np

    curves = _compare_module().load(folder)
    print(
        "| arm | seeds | last evaluation per seed | mean | mean over the run | final returns (mean) |"
    )
    print("|---|---|---|---|---|---|")
    for label, c in sorted(curves.items(), key=lambda kv: -kv[1]["returns"][:, -1].mean()):
        last = c["returns"][:, -1]
        finals = ", ".join(f"{f:.1f}" for f in c["finals"])
        print(
            f"| {label} | {len(last)} | {', '.join(f'{x:.1f}' for x in last)} | {last.mean():.1f} "
            f"| {c['returns'].mean():.1f} | {finals} ({np.nanmean(c['finals']):.1f}) |"
        )


def figure(folder: Path, path: Path) -> None:
    """Every arm in one figure, beside the peer (every peer seed thin, its mean thick black): the
    forward arms on the left, the match and its leave-one-out arms on the right; each arm's mean
    over its seeds, labelled with its mean final (absolute) return."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    curves = _compare_module().load(folder)
    order = tuple(PIECES)
    panels = (
        (
            "this trainer + gymnax-blines' pieces, one at a time",
            ["ours"]
            + ["+".join(order[:i]) for i in range(1, len(order))]
            + ["match", "ours+relu+init", "ours+relu+joint"],
        ),
        ("gymnax-blines' pieces less one", ["match"] + [f"match-no-{p}" for p in order]),
    )
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    for ax, (title, names) in zip(axes, panels):
        if "blines" in curves:
            c = curves["blines"]
            for r in c["returns"]:
                ax.plot(c["steps"], r, color="black", alpha=0.25, lw=0.7)
            ax.plot(
                c["steps"],
                c["returns"].mean(0),
                color="black",
                lw=2.5,
                label=f"gymnax-blines ({len(c['returns'])} seeds, last eval {c['returns'][:, -1].mean():.1f})",
            )
        for i, name in enumerate(n for n in names if f"ours_{n}" in curves):
            c = curves[f"ours_{name}"]
            ax.plot(
                c["steps"],
                c["returns"].mean(0),
                color=f"C{i}",
                lw=1.6,
                label=f"{name} ({len(c['returns'])} seeds, final {np.nanmean(c['finals']):.1f})",
            )
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("environment steps per agent")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    axes[0].set_ylabel("evaluation return (sampled actions), mean over seeds")
    fig.suptitle("Breakout-MinAtar at gymnax-blines' hyperparameters: the bisection", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"figure: {path}")


def main(argv=None) -> None:
    all_arms = arms()
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--arms", nargs="*", default=list(all_arms), help=f"default: all ({', '.join(all_arms)})"
    )
    p.add_argument("--timesteps", type=int, default=1_000_000)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--seed", type=int, default=21, help="first seed (seeds FIRST..FIRST+N-1)")
    p.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks/results/peers/gymnax_blines/breakout"
    )
    p.add_argument("--list", action="store_true", help="print each arm's trainer options and stop")
    p.add_argument(
        "--figure",
        type=Path,
        metavar="PNG",
        help="draw every arm found in --out beside the peer and stop",
    )
    p.add_argument(
        "--table", action="store_true", help="print every curve found in --out as a table and stop"
    )
    p.add_argument(
        "--args",
        metavar="ARM",
        help="print ARM's --set flags, one per line (matching.args), and stop",
    )
    args = p.parse_args(argv)
    unknown = [a for a in args.arms if a not in all_arms]
    if unknown:
        p.error(f"unknown arm(s) {', '.join(unknown)}; allowed: {', '.join(all_arms)}")
    if args.figure or args.table:
        if args.table:
            table(args.out)
        if args.figure:
            figure(args.out, args.figure)
        return
    if args.args:
        if args.args not in all_arms:
            p.error(f"unknown arm {args.args}; allowed: {', '.join(all_arms)}")
        f = flags(all_arms[args.args])
        print("\n".join(f"{a} {b}" for a, b in zip(f[::2], f[1::2])))
        return
    if args.list:
        for name in args.arms:
            print(name, " ".join(f"{k}={v}" for k, v in all_arms[name].items()))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    sweeper = ROOT / ".venv/bin/sweeper"
    for name in args.arms:
        out = args.out / f"ours_{name}.json"
        if out.exists():
            print(f"{name}: done already ({out.relative_to(ROOT)})", flush=True)
            continue
        cmd = [
            str(sweeper),
            "train",
            "--task",
            "breakout",
            "--method",
            "baseline",
            "--preset",
            "paper",
            "--timesteps",
            str(args.timesteps),
            "--seeds",
            str(args.seeds),
            "--seed",
            str(args.seed),
            *flags(all_arms[name]),
            "--no-record",
            "--quiet",
            "--checkpoint",
            str(out) + ".ckpt.npz",
            "--out",
            str(out),
        ]
        start = time.time()
        print(
            f"{name}: {args.seeds} seeds from {args.seed}, {args.timesteps} steps, start "
            f"{time.strftime('%H:%M:%S')}",
            flush=True,
        )
        done = subprocess.run(cmd, env=os.environ.copy())
        if done.returncode != 0:
            sys.exit(f"{name}: sweeper train exited {done.returncode}")
        Path(str(out) + ".ckpt.npz").unlink(missing_ok=True)
        print(f"{name}: {time.time() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
