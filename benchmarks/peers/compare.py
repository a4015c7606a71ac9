"""Side by side: a peer's PPO (Stoix's ff_ppo, ``stoix/stoix_ppo.py``; gymnax-blines',
``gymnax_blines/blines_ppo.py``) and this project's trainer on one task.

Reads the peer's runs (one JSON per seed with a ``peer`` key, e.g. ``stoix_s21.json``,
``blines_s21.json``) and the project's runs (``ours*.json``, written by ``sweeper train --out``)
from one folder, prints a table of the final (absolute) returns and the last evaluation, and
draws the evaluation curve of each (every seed thin, the mean thick) in ``--figure``.

    .venv/bin/python benchmarks/peers/compare.py benchmarks/results/peers/stoix/breakout \
        --figure benchmarks/results/peers/stoix/breakout.png

A folder may hold several project variants (``ours.json``, ``ours_<variant>.json``; more seeds of
one as ``ours_s23.json``) and several peer variants (``stoix_s21.json``, ``stoix_<variant>_s21.json``);
each variant is a curve of its own. A peer's ``absolute`` is its own final score: Stoix's absolute
metric, gymnax-blines' last evaluation.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from studies.reference import NORMALISATION_BOUNDS


def load(folder: Path) -> dict[str, dict]:
    """{curve label: {"steps": [E], "returns": [seeds, E], "finals": [seeds]}}."""
    peers: dict[str, list[dict]] = defaultdict(list)
    curves: dict[str, dict] = {}
    for path in sorted(folder.glob("*.json")):
        data = json.loads(path.read_text())
        if "peer" in data:
            variant = re.sub(r"_s\d+$", "", path.stem)  # stoix_s21 -> stoix, stoix_x_s21 -> stoix_x
            peers[variant].append(data)
        elif "eval_returns" in data:
            variant = re.sub(r"_s\d+$", "", path.stem)  # ours_s23 (seeds 23, 24) joins ours
            c = curves.setdefault(
                variant,
                {
                    "steps": np.asarray(data["eval_steps"]),
                    "returns": np.zeros((0, 0)),
                    "finals": np.zeros(0),
                    "seeds": [],
                },
            )
            returns = np.asarray(data["eval_returns"], float)
            c["returns"] = (
                returns if c["returns"].size == 0 else np.concatenate([c["returns"], returns])
            )
            c["finals"] = np.concatenate([c["finals"], np.asarray(data["final_returns"], float)])
            c["seeds"] = c["seeds"] + list(data["seeds"])
    for variant, runs in peers.items():
        steps = np.asarray([e["step"] for e in runs[0]["evals"]])
        curves[variant] = {
            "steps": steps,
            "returns": np.asarray([[e["mean_return"] for e in r["evals"]] for r in runs]),
            "finals": np.asarray([r.get("absolute", np.nan) for r in runs]),
            "seeds": [r["seed"] for r in runs],
        }
    return curves


def normalised(task: str, value: float) -> float:
    lo, hi = NORMALISATION_BOUNDS[task]
    return (value - lo) / (hi - lo)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("folder", type=Path)
    p.add_argument("--task", help="task name (default: the folder's name)")
    p.add_argument("--figure", type=Path)
    p.add_argument("--title", default="")
    p.add_argument(
        "--only",
        nargs="*",
        metavar="LABEL",
        help="these curves, in this order (default: every one)",
    )
    args = p.parse_args(argv)
    task = args.task or args.folder.name
    curves = load(args.folder)
    if args.only:
        curves = {label: curves[label] for label in args.only if label in curves}
    if not curves:
        raise SystemExit(f"error: no runs in {args.folder}")
    print(f"| {task} | seeds | final returns | mean final | normalised | last eval (mean) |")
    print("|---|---|---|---|---|---|")
    for label, c in curves.items():
        finals = ", ".join(f"{f:.2f}" for f in c["finals"])
        mean = float(np.nanmean(c["finals"]))
        print(
            f"| {label} | {c['seeds']} | {finals} | {mean:.2f} | {normalised(task, mean):.3f} "
            f"| {c['returns'][:, -1].mean():.2f} |"
        )
    if args.figure:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for i, (label, c) in enumerate(curves.items()):
            colour = f"C{i}"
            for r in c["returns"]:
                ax.plot(c["steps"], r, color=colour, alpha=0.3, lw=0.8)
            ax.plot(
                c["steps"],
                c["returns"].mean(0),
                color=colour,
                lw=2,
                label=f"{label} ({len(c['returns'])} seeds, final {np.nanmean(c['finals']):.1f})",
            )
        ax.set_xlabel("environment steps per agent")
        ax.set_ylabel("evaluation return (sampled actions)")
        ax.set_title(args.title or f"{task}: the peer and this project")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=120)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
