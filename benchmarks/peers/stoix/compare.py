"""Side by side: Stoix's ff_ppo (``stoix_ppo.py``) and this project's trainer on one task and row.

Reads the peer's runs (``stoix_*.json``, one per seed, written by ``stoix_ppo.py``) and the
project's runs (``ours*.json``, written by ``sweeper train --out``) from one folder, prints a
table of evaluation returns by step and the final (absolute) returns, and draws the mean
evaluation curve of each side (every seed thin, the mean thick) in ``--figure``.

    .venv/bin/python benchmarks/peers/stoix/compare.py benchmarks/results/peers/stoix/breakout \
        --figure benchmarks/results/peers/stoix/breakout.png

A folder may hold several project variants (``ours.json``, ``ours_<variant>.json``; more seeds of
one as ``ours_s23.json``) and several peer variants (``stoix_s21.json``, ``stoix_<variant>_s21.json``);
each variant is a curve of its own.
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from studies.reference import NORMALISATION_BOUNDS  # noqa: E402


def load(folder: Path) -> dict[str, dict]:
    """{curve label: {"steps": [E], "returns": [seeds, E], "finals": [seeds]}}."""
    peers: dict[str, list[dict]] = defaultdict(list)
    curves: dict[str, dict] = {}
    for path in sorted(folder.glob("*.json")):
        data = json.loads(path.read_text())
        if data.get("peer") == "stoix":
            variant = re.sub(r"_s\d+$", "", path.stem)  # stoix_s21 -> stoix, stoix_x_s21 -> stoix_x
            peers[variant].append(data)
        elif "eval_returns" in data:
            variant = re.sub(r"_s\d+$", "", path.stem)  # ours_s23 (seeds 23, 24) joins ours
            c = curves.setdefault(variant, {"steps": np.asarray(data["eval_steps"]), "returns": np.zeros((0, 0)),
                                            "finals": np.zeros(0), "seeds": []})
            returns = np.asarray(data["eval_returns"], float)
            c["returns"] = returns if c["returns"].size == 0 else np.concatenate([c["returns"], returns])
            c["finals"] = np.concatenate([c["finals"], np.asarray(data["final_returns"], float)])
            c["seeds"] = c["seeds"] + list(data["seeds"])
    for variant, runs in peers.items():
        steps = np.asarray([e["step"] for e in runs[0]["evals"]])
        curves[variant] = {"steps": steps,
                           "returns": np.asarray([[e["mean_return"] for e in r["evals"]] for r in runs]),
                           "finals": np.asarray([r.get("absolute", np.nan) for r in runs]),
                           "seeds": [r["seed"] for r in runs]}
    return curves


def normalised(task: str, value: float) -> float:
    lo, hi = NORMALISATION_BOUNDS[task]
    return (value - lo) / (hi - lo)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", type=Path)
    p.add_argument("--task", help="task name (default: the folder's name)")
    p.add_argument("--figure", type=Path)
    p.add_argument("--title", default="")
    args = p.parse_args(argv)
    task = args.task or args.folder.name
    curves = load(args.folder)
    if not curves:
        raise SystemExit(f"error: no runs in {args.folder}")
    print(f"| {task} | seeds | final returns | mean final | normalised | last eval (mean) |")
    print("|---|---|---|---|---|---|")
    for label, c in curves.items():
        finals = ", ".join(f"{f:.2f}" for f in c["finals"])
        mean = float(np.nanmean(c["finals"]))
        print(f"| {label} | {c['seeds']} | {finals} | {mean:.2f} | {normalised(task, mean):.3f} "
              f"| {c['returns'][:, -1].mean():.2f} |")
    if args.figure:
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for i, (label, c) in enumerate(curves.items()):
            colour = f"C{i}"
            for r in c["returns"]:
                ax.plot(c["steps"], r, color=colour, alpha=0.3, lw=0.8)
            ax.plot(c["steps"], c["returns"].mean(0), color=colour, lw=2,
                    label=f"{label} ({len(c['returns'])} seeds, final {np.nanmean(c['finals']):.1f})")
        ax.set_xlabel("environment steps per agent")
        ax.set_ylabel("evaluation return (sampled actions)")
        ax.set_title(args.title or f"{task}: Stoix ff_ppo and this project, the paper's row")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.figure, dpi=120)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
