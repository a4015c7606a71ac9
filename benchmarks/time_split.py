"""Where a paper-preset run's wall time goes: start-up, compilation, training, the evaluations.

Runs ``sweeper train --preset paper`` once per (task, timesteps) as a user would, in its own
process, and splits the process's wall time with the figures the run reports about itself:

* compile: building the trainer's programs (``compile_seconds``);
* training: the program's run less its evaluations;
* evaluations: the intermediate evaluations (20 x 128 episodes at the paper preset);
* final: the final evaluation of the best parameters (1280 episodes);
* start-up and recording: the rest (imports, the environment's build, the results written).

    python benchmarks/time_split.py --tasks breakout hopper game_2048 --timesteps 1000000
    python benchmarks/time_split.py --tasks breakout --timesteps 1000000 \\
        --set num_envs=64 --set rollout_length=128 --set num_epochs=4 --set num_minibatches=8

Prints one table and writes ``benchmarks/results/time_split.json`` (``--out``).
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
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEPER = ROOT / ".venv" / "bin" / "sweeper"


@dataclass(frozen=True)
class Split:
    """One run's wall seconds by part, and its end-to-end throughput (env steps of all agents per
    wall second of the whole process)."""

    task: str
    timesteps: int
    seeds: int
    wall: float
    startup_and_recording: float
    compile: float
    training: float
    evaluations: float
    final: float
    steps_per_second_end_to_end: float

    @property
    def eval_share(self) -> float:
        return (self.evaluations + self.final) / self.wall


def measure(task: str, timesteps: int, seeds: int, sets: list[str]) -> Split:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.json"
        cmd = [str(SWEEPER), "train", "--task", task, "--preset", "paper"]
        cmd += ["--timesteps", str(timesteps), "--seeds", str(seeds), "--quiet", "--no-record"]
        cmd += ["--out", str(out)] + [a for s in sets for a in ("--set", s)]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        d = json.loads(out.read_text())
    program, evals, final = d["program_seconds"], d["eval_seconds"], d["final_eval_seconds"]
    return Split(
        task=task,
        timesteps=timesteps,
        seeds=seeds,
        wall=wall,
        startup_and_recording=wall - d["compile_seconds"] - program,
        compile=d["compile_seconds"],
        training=program - evals - final,
        evaluations=evals,
        final=final,
        steps_per_second_end_to_end=d["total_timesteps"] * seeds / wall,
    )


def table(splits: list[Split]) -> str:
    head = "| task | steps | wall s | start-up + recording | compile | training | evaluations | final | evals share | env steps/s end to end |"
    rows = [head, "|" + "---|" * 10]
    for s in splits:

        def part(x: float) -> str:
            return f"{x:,.1f} ({x / s.wall:.0%})"  # noqa: B023

        rows.append(
            f"| {s.task} | {s.timesteps:,} | {s.wall:,.1f} | {part(s.startup_and_recording)} | "
            f"{part(s.compile)} | {part(s.training)} | {part(s.evaluations)} | {part(s.final)} | "
            f"{s.eval_share:.0%} | {s.steps_per_second_end_to_end:,.0f} |"
        )
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", nargs="+", default=["breakout", "hopper", "game_2048"])
    ap.add_argument("--timesteps", nargs="+", type=int, default=[1_000_000])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--set", action="append", default=[], help="a hyperparameter, as train's --set")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/time_split.json")
    args = ap.parse_args()
    if not SWEEPER.exists():
        sys.exit(f"time_split.py: {SWEEPER} is missing: run 'make install' first")
    splits = []
    for timesteps in args.timesteps:
        for task in args.tasks:
            splits.append(measure(task, timesteps, args.seeds, args.set))
            print(table(splits[-1:]).splitlines()[-1], flush=True)
    print(table(splits))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "host": platform.node(),
        "cpus": os.cpu_count(),
        "sets": args.set,
        "runs": [asdict(s) | {"eval_share": s.eval_share} for s in splits],
    }
    args.out.write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
