"""``--workers K`` and ``--prefetch`` against one process: the wall time of a smoke-budget baseline sweep.

Runs ``sweeper baseline --task TASK --preset P --trials N`` (default smoke) once per variant, each on a new
SQLite storage, with the compilation cache off so that every run compiles what it trains (each
TPE trial changes the shapes, so each compiles its own program, as a real sweep does). A variant
is ``--workers`` K, optionally with ``+prefetch`` (compile the next trial while one trains) and
``@D`` (``SWEEPER_XLA_CPU_DEVICES=D``: ``@1`` trains on one core and leaves the other spare, as
an accelerator machine leaves its CPU) and ``:LEVEL`` (``SWEEPER_COMPILE_LEVEL=LEVEL``: ``:default``
against ``:auto``, which picks each program's level from this host's calibration, ``sweeper
plan``). Prints one line per run and writes ``--out`` (JSON) with
the wall times and the speed-up over the first variant.

    .venv/bin/python benchmarks/workers.py --task breakout --trials 8 --workers 1 2
    .venv/bin/python benchmarks/workers.py --task breakout --trials 6 --workers 1@1 1@1+prefetch 1 \
        --out benchmarks/results/prefetch.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run(task: str, trials: int, variant: str, preset: str = "smoke") -> dict:
    variant_only, _, level = variant.partition(":")
    prefetch = variant_only.endswith("+prefetch")
    workers, _, devices = variant_only.removesuffix("+prefetch").partition("@")
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/sweeps.db"
        cmd = [
            str(REPO / ".venv" / "bin" / "sweeper"),
            "baseline",
            "--task",
            task,
            "--preset",
            preset,
            "--trials",
            str(trials),
            "--workers",
            workers,
            "--prefetch" if prefetch else "--no-prefetch",
            "--storage",
            url,
            "--quiet",
        ]
        env = dict(os.environ, SWEEPER_COMPILE_CACHE="off")
        if devices:
            env["SWEEPER_XLA_CPU_DEVICES"] = devices
        if level:
            env["SWEEPER_COMPILE_LEVEL"] = level
        start = time.perf_counter()
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if out.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
    return {
        "variant": variant,
        "workers": int(workers),
        "prefetch": prefetch,
        "xla_cpu_devices": devices or "auto",
        "compile_level": level or os.environ.get("SWEEPER_COMPILE_LEVEL", "auto"),
        "wall_seconds": round(wall, 1),
        "command": " ".join(cmd[1:-3] + ["--quiet"]),
    }


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default="breakout")
    p.add_argument("--trials", type=int, default=8)
    p.add_argument("--preset", default="smoke", help="budget preset of every trial")
    p.add_argument(
        "--workers", nargs="+", default=["1", "2"], help="variants: K[@D][+prefetch][:LEVEL]"
    )
    p.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "workers.json"))
    args = p.parse_args()
    rows = []
    for k in args.workers:
        row = run(args.task, args.trials, k, args.preset)
        row["speedup"] = round(rows[0]["wall_seconds"] / row["wall_seconds"], 2) if rows else 1.0
        rows.append(row)
        print(f"--workers {k}: {row['wall_seconds']:.1f} s ({row['speedup']:.2f}x)", flush=True)
        result = {
            "task": args.task,
            "trials": args.trials,
            "preset": args.preset,
            "cpu_cores": len(os.sched_getaffinity(0)),
            "runs": rows,
        }
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")  # after every run


if __name__ == "__main__":
    main()
