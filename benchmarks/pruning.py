"""``baseline --pruner``: TPE with and without pruning on one task, the real trainer.

Runs ``sweeper baseline --task TASK --preset P --trials N --pruner X`` once per pruner, each on a
new SQLite storage with the same TPE seed, then reads each study: trials started, COMPLETE and
PRUNED, agents trained (4 per trial), env steps trained (each agent up to its trial's last
evaluation: a COMPLETE trial's whole budget, a PRUNED one's part), wall time, the best COMPLETE
value, and the best value each arm had reached within the env steps of the cheapest arm (trials
in completion order). ``--set`` fixes settings for every trial, e.g. the static shapes, so that one
compiled program serves every trial and the compile does not drown the training time.

    .venv/bin/python benchmarks/pruning.py --task cartpole --preset demo --trials 30 \\
        --pruners none median hyperband --set num_envs=16 --set rollout_length=64 \\
        --out benchmarks/results/pruning.json

``--trials`` counts COMPLETE trials (as in a sweep), so a pruning arm also trains its PRUNED
trials' partial budgets on top of N full ones: it spends *more* env steps for N trials, and what it
can buy is a better best value (each COMPLETE trial is one that beat the median so far). One TPE
seed per arm: the best values differ by sampling luck as much as by pruning.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def arm(task: str, preset: str, trials: int, pruner: str, sets: list[str], seed: int) -> dict:
    import optuna
    from optuna.trial import TrialState

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/sweeps.db"
        cmd = [
            sys.executable,
            "-m",
            "sweeper.cli",
            "baseline",
            "--task",
            task,
            "--preset",
            preset,
            "--trials",
            str(trials),
            "--pruner",
            pruner,
            "--seed",
            str(seed),
            "--storage",
            url,
            "--quiet",
        ]
        for s in sets:
            cmd += ["--set", s]
        start = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
        wall = time.perf_counter() - start
        if out.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
        study = optuna.load_study(study_name=f"{task}/baseline", storage=url)
        done = sorted(
            (t for t in study.get_trials(deepcopy=False) if t.state.is_finished()),
            key=lambda t: t.datetime_complete,
        )
    history, steps, best = (
        [],
        0,
        None,
    )  # (env steps so far, best COMPLETE value so far) in completion order
    for t in done:
        agents = len(t.user_attrs.get("seeds") or ())
        if (
            t.intermediate_values
        ):  # the env step (per agent) of its last evaluation: what it trained
            steps += agents * max(t.intermediate_values)
        if t.state == TrialState.COMPLETE:
            best = t.value if best is None else max(best, t.value)
        history.append((steps, best))
    count = {
        s.name: sum(t.state == s for t in done)
        for s in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)
    }
    return {
        "pruner": pruner,
        "trials": len(done),
        "complete": count["COMPLETE"],
        "pruned": count["PRUNED"],
        "failed": count["FAIL"],
        "agents_trained": sum(len(t.user_attrs.get("seeds") or ()) for t in done),
        "env_steps": steps,
        "wall_seconds": round(wall, 1),
        "best_value": best,
        "history": history,
        "command": " ".join(["sweeper"] + cmd[3:-3] + ["--quiet"]),
    }


def best_within(history: list, steps: int) -> float | None:
    """The best COMPLETE value an arm had once it had trained at most ``steps`` env steps."""
    best = None
    for s, b in history:
        if s > steps:
            break
        best = b
    return best


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default="cartpole")
    p.add_argument("--preset", default="demo")
    p.add_argument("--trials", type=int, default=30, help="COMPLETE trials per arm")
    p.add_argument("--pruners", nargs="+", default=["none", "median", "hyperband"])
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        help="fixed for every trial, e.g. hidden_size=16",
    )
    p.add_argument(
        "--seeds", type=int, nargs="+", default=[0], help="TPE seeds: every pruner runs with each"
    )
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    runs = []
    for seed in args.seeds:
        arms = []
        for pruner in args.pruners:
            a = arm(args.task, args.preset, args.trials, pruner, args.sets, seed)
            arms.append(a)
            print(
                f"seed {seed} {pruner:>9}: {a['trials']} trials ({a['complete']} complete, {a['pruned']} pruned), "
                f"{a['agents_trained']} agents, {a['env_steps']:,} env steps, {a['wall_seconds']} s, "
                f"best {a['best_value']}",
                file=sys.stderr,
            )
        budget = min(a["env_steps"] for a in arms)
        for a in arms:
            a["best_within_common_steps"] = best_within(a["history"], budget)
        runs.append({"seed": seed, "common_env_steps": budget, "arms": arms})
    doc = {
        "task": args.task,
        "preset": args.preset,
        "trials": args.trials,
        "sets": args.sets,
        "runs": runs,
        "host": platform.node(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d"),
    }
    text = json.dumps(doc, indent=2)
    if args.out:
        args.out.write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
