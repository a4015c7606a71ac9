"""The paper's rows with ReLU against SiLU (``activation.sh``): one table and one figure.

Reads the runs ``activation.sh`` writes (``sweeper train --out`` JSON: ``eval_steps`` [E],
``eval_returns`` [seeds, E], ``final_returns`` [seeds]) and groups them by (task, budget,
activation); runs of one group on other seeds (``ours_s23.json`` beside ``ours.json``) are pooled.
Prints a Markdown table (final returns per seed, their mean, and the mean normalised with the
paper's bounds, ``studies.reference.NORMALISATION_BOUNDS``) and draws every group's mean
evaluation curve, one panel per (task, budget), each seed thin.

    .venv/bin/python benchmarks/activation_figure.py --figure benchmarks/results/activation/activation.png
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from studies.reference import NORMALISATION_BOUNDS

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / "results"
# (file, activation when the file does not record one: runs from before the option existed were SiLU)
RUNS: tuple[tuple[str, str], ...] = (
    ("peers/stoix/breakout/ours.json", "silu"),
    ("peers/stoix/breakout/ours_s23.json", "silu"),
    ("peers/stoix/breakout/ours_relu.json", "relu"),
    ("repro/breakout_baseline_library-defaults.json", "silu"),
    ("repro/breakout_baseline_relu.json", "relu"),
    *(
        (f"activation/{task}_2M_{a}.json", a)
        for task in ("asterix", "freeway", "space_invaders")
        for a in ("relu", "silu")
    ),
    ("peers/stoix/hopper/ours.json", "silu"),
    ("peers/stoix/hopper/ours_s23.json", "silu"),
    ("peers/stoix/hopper/ours_relu.json", "relu"),
    ("peers/stoix/game_2048/ours.json", "silu"),
    ("peers/stoix/game_2048/ours_s23.json", "silu"),
    ("peers/stoix/game_2048/ours_relu.json", "relu"),
)


def _budget(steps: int) -> str:
    return f"{round(steps / 1e6)}M" if steps < 5e6 else "1e7"


def load(results: Path) -> dict[tuple[str, str, str], dict]:
    """{(task, budget, activation): {"seeds": [...], "finals": [...], "steps": [E], "returns": [[E]...]}}."""
    groups: dict[tuple[str, str, str], dict] = defaultdict(
        lambda: {"seeds": [], "finals": [], "returns": []}
    )
    for name, default in RUNS:
        path = results / name
        if not path.exists():
            continue
        run = json.loads(path.read_text())
        activation = run["hyperparameters"].get("activation", default)
        group = groups[(run["task"], _budget(run["total_timesteps"]), activation)]
        group["seeds"] += run["seeds"]
        group["finals"] += run["final_returns"]
        group["returns"] += run["eval_returns"]
        group["steps"] = run["eval_steps"]
    return dict(groups)


def table(groups: dict[tuple[str, str, str], dict]) -> str:
    lines = [
        "| task | budget | activation | seeds | final returns | mean | normalised |",
        "|---|---|---|---|---|---|---|",
    ]
    for (task, budget, activation), g in sorted(groups.items()):
        mean = float(np.mean(g["finals"]))
        lo, hi = NORMALISATION_BOUNDS.get(task, (None, None))
        norm = "-" if lo is None else f"{(mean - lo) / (hi - lo):.3f}"
        seeds = ", ".join(str(s) for s in g["seeds"])
        finals = ", ".join(f"{f:.2f}" for f in g["finals"])
        lines.append(
            f"| {task} | {budget} | {activation} | {seeds} | {finals} | {mean:.2f} | {norm} |"
        )
    return "\n".join(lines)


def figure(groups: dict[tuple[str, str, str], dict], out: Path) -> None:
    panels = sorted({(task, budget) for task, budget, _ in groups})
    cols = min(4, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    colours = {"relu": "tab:green", "silu": "tab:blue"}
    for ax, (task, budget) in zip(axes.flat, panels):
        for (t, b, activation), g in sorted(groups.items()):
            if (t, b) != (task, budget):
                continue
            steps, returns = np.asarray(g["steps"]), np.asarray(g["returns"])
            colour = colours.get(activation, "tab:gray")
            for r in returns:
                ax.plot(steps, r, color=colour, lw=0.6, alpha=0.35)
            ax.plot(
                steps,
                returns.mean(0),
                color=colour,
                lw=2,
                label=f"{activation} ({len(g['finals'])} seeds, final {np.mean(g['finals']):.1f})",
            )
        ax.set_title(f"{task}, {budget} steps, the paper's row", fontsize=10)
        ax.set_xlabel("environment steps per agent")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("evaluation return (sampled actions)")
    fig.suptitle(
        "ReLU against SiLU at the paper's published rows (`sweeper train --hparams paper`)"
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--figure", type=Path, help="draw the curves to this PNG")
    args = parser.parse_args()
    groups = load(args.results)
    print(table(groups))
    if args.figure:
        figure(groups, args.figure)


if __name__ == "__main__":
    main()
