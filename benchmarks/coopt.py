"""Beyond the paper, small and real: co-optimisation against the frozen-base protocol, and
outer-Adam against outer-LR, on one task with the real trainer (issue 26).

On one new SQLite storage, with the same TPE seed and the same fixed settings for every study:

1. ``sweeper baseline --task T --trials N``: the frozen-base protocol's TPE study;
2. ``sweeper coopt outer-lr --task T --trials N``: the co-optimised study of the same size
   (the baseline's space plus outer-LR's sigma interval, 0.1..4.0);
3. ``sweeper grid outer-lr`` and ``sweeper grid outer-adam`` on the base frozen at N (the
   preset's grid stride: every 5th value along each axis at ``quick``);
4. ``sweeper final --seeds S`` for baseline, outer-lr, outer-adam and coopt-outer-lr.

Then reads the studies and the final agents: best value against trials for the two TPE studies,
each grid's best point, and each method's final returns (raw returns: mean, IQM, min, max;
``sweeper report --storage`` on the kept storage normalises them).

    .venv/bin/python benchmarks/coopt.py --task breakout --preset quick --trials 12 --seeds 4 \\
        --set num_envs=64 --set rollout_length=16 --set num_epochs=4 --set num_minibatches=4 \\
        --out benchmarks/results/coopt_breakout.json

``--set`` fixes the static shapes so that one compiled program serves every trial (the compile
would otherwise cost more than the training at this budget); both TPE studies then search the
same seven traced base dimensions (and the co-optimised one sigma too).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def sweeper(args: list[str], log: Path) -> float:
    """Run ``sweeper ARGS`` (exit on failure); returns its wall seconds. Its stderr goes to ``log``."""
    cmd = [sys.executable, "-m", "sweeper.cli", *args]
    start = time.perf_counter()
    with open(log, "a") as err:
        err.write(f"$ sweeper {' '.join(args)}\n")
        err.flush()
        out = subprocess.run(
            cmd,
            stdout=subprocess.DEVNULL,
            stderr=err,
            cwd=REPO,
            env={**os.environ, "SWEEPER_STORAGE": ""},
        )
    if out.returncode != 0:
        sys.exit(f"sweeper {' '.join(args)} failed ({out.returncode}); see {log}")
    return time.perf_counter() - start


def history(url: str, name: str) -> list[float]:
    """The best COMPLETE value so far after each COMPLETE trial, in completion order."""
    import optuna
    from optuna.trial import TrialState

    study = optuna.load_study(study_name=name, storage=url)
    done = sorted(
        study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)),
        key=lambda t: t.datetime_complete,
    )
    best, out = None, []
    for t in done:
        best = t.value if best is None else max(best, t.value)
        out.append(best)
    return out


def grid_best(url: str, name: str) -> dict:
    import optuna
    from optuna.trial import TrialState

    study = optuna.load_study(study_name=name, storage=url)
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    best = max(done, key=lambda t: t.value)
    return {
        "points": len(done),
        "best_value": best.value,
        "best_params": best.params,
        "values": sorted(t.value for t in done),
    }


def iqm(values: list[float]) -> float:
    v = sorted(values)
    cut = len(v) // 4
    return statistics.fmean(v[cut : len(v) - cut] or v)


def finals(url: str, task: str) -> dict[str, dict]:
    from db.results import ResultsDB

    with ResultsDB.open(url) as db:
        frame = db.runs_frame(task=task, phase="final")
    out = {}
    for method, rows in frame.groupby("method"):
        returns = [float(r) for r in rows["final_return"] if r == r]
        out[method] = {
            "agents": len(rows),
            "mean": statistics.fmean(returns),
            "iqm": iqm(returns),
            "min": min(returns),
            "max": max(returns),
            "hyperparameters": rows["hyperparameters"].iloc[0],
        }
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", default="breakout")
    p.add_argument("--preset", default="quick")
    p.add_argument("--trials", type=int, default=12)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", dest="sets", action="append", default=[])
    p.add_argument(
        "--work",
        type=Path,
        default=Path("/tmp/coopt_bench"),
        help="folder of the storage and the log",
    )
    p.add_argument("--out", type=Path, default=REPO / "benchmarks/results/coopt.json")
    a = p.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    url, log = f"sqlite:///{a.work / 'sweeps.db'}", a.work / "commands.log"
    common = ["--task", a.task, "--storage", url, "--quiet"]
    sets = [x for s in a.sets for x in ("--set", s)]
    walls = {
        "baseline": sweeper(
            [
                "baseline",
                *common,
                "--preset",
                a.preset,
                "--trials",
                str(a.trials),
                "--seed",
                str(a.seed),
                *sets,
            ],
            log,
        ),
        "coopt-outer-lr": sweeper(
            [
                "coopt",
                "outer-lr",
                *common,
                "--preset",
                a.preset,
                "--trials",
                str(a.trials),
                "--seed",
                str(a.seed),
                *sets,
            ],
            log,
        ),
    }
    for method in ("outer-lr", "outer-adam"):
        walls[f"grid {method}"] = sweeper(
            ["grid", method, *common, "--freeze-at", str(a.trials)], log
        )
    for method in ("baseline", "outer-lr", "outer-adam", "coopt-outer-lr"):
        walls[f"final {method}"] = sweeper(
            [
                "final",
                *common,
                "--method",
                method,
                "--seeds",
                str(a.seeds),
                "--trials",
                str(a.trials),
            ],
            log,
        )
    result = {
        "task": a.task,
        "preset": a.preset,
        "trials": a.trials,
        "final_seeds": a.seeds,
        "seed": a.seed,
        "sets": a.sets,
        "machine": f"{platform.node()}, {os.cpu_count()} CPU cores",
        "command": " ".join(sys.argv),
        "history": {
            "baseline": history(url, f"{a.task}/baseline"),
            "coopt-outer-lr": history(url, f"{a.task}/coopt-outer-lr"),
        },
        "grids": {m: grid_best(url, f"{a.task}/{m}") for m in ("outer-lr", "outer-adam")},
        "finals": finals(url, a.task),
        "wall_seconds": walls,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"best value after k trials ({a.trials} each):")
    for name, h in result["history"].items():
        print(f"  {name:16s} " + " ".join(f"{v:.2f}" for v in h))
    for m, g in result["grids"].items():
        print(f"grid {m}: {g['points']} points, best {g['best_value']:.2f} at {g['best_params']}")
    print("| method | agents | mean | IQM | min | max |\n|---|---|---|---|---|---|")
    for m, f in result["finals"].items():
        print(
            f"| {m} | {f['agents']} | {f['mean']:.2f} | {f['iqm']:.2f} | {f['min']:.2f} | {f['max']:.2f} |"
        )


if __name__ == "__main__":
    main()
