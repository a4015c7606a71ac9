"""Grid batching: what training an outer-LR grid as one batch saves over other ways of running it.

An outer-LR grid of ``--points`` N sigma values (default 40: the whole axis of the sweeper's grid,
``studies.methods.GRIDS['outer-lr']``, sigma 0.1..4.0; fewer points are spread evenly over
it) x ``--seeds`` 4 agents, at ``--preset`` P (default smoke) on ``--task`` T (default breakout),
trained three ways:

  (a) batched, as ``sweeper grid`` trains it: the N x 4 agents in one ``train_batch`` call (or in
      balanced chunks of at most ``--chunk`` points, as ``sweeper.stages.grids.chunk_size`` splits a grid;
      ``--chunk auto``: as many as ``sweeper grid --chunk auto`` chooses, ``sweeper.execution.runner.capacity``),
      in one process;
  (b) sequential in one process: N calls of 4 agents, one per configuration; the program compiles
      once, since only traced values (sigma) differ between the calls;
  (c) one process per configuration: ``sweeper train --task T --method outer-lr --set
      outer_lr=SIGMA --seeds 4 --seed 4i --preset P --no-record --quiet``, one after another
      (``--parallel K``: K at a time), each compiling its own program. ``--process-points M`` runs
      only M of them (spread over the grid) and extrapolates the wall time to N (x N / M), since
      every process trains the same shapes.

Every way runs in fresh processes with the persistent compilation cache off
(``SWEEPER_COMPILE_CACHE=off``, see ``sweeper.execution.caches.compile_cache_dir``), and its wall time is
measured around them: start-up, compilation, training and evaluation, all a user pays. Compile
and training times come from the trainer (``BatchResult``); for (a) and (b) the compile time is
counted once per program actually compiled (``agents.run._compiled`` cache misses).

Hyperparameters: each point is the task's default configuration with its sigma
(``sweeper.config.resolve(task, 'outer-lr', preset, {'outer_lr': sigma})``). ``sweeper grid``
resolves the same way on the frozen base of the baseline study (``{**base, **point}``); the task
defaults stand in for that base here: the base changes which shapes compile, not how the ways
compare. Point i's agents use seeds 4i..4i+3 in all three ways, so their final returns are
compared too (the maximum absolute difference is reported; the vmapped batch size may change the
floating-point results slightly).

    .venv/bin/python benchmarks/grid_batching.py --task breakout --points 40 --preset smoke
    .venv/bin/python benchmarks/grid_batching.py --points 40 --process-points 8   # (c) extrapolated from 8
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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PYTHON = REPO / ".venv" / "bin" / "python"
SWEEPER = REPO / ".venv" / "bin" / "sweeper"
WAYS = ("a", "b", "c")
LABELS = {
    "a": "(a) batched, one process",
    "b": "(b) sequential, one process",
    "c": "(c) one process per configuration",
}


def sigmas(n: int) -> list[float]:
    """N sigma values of the sweeper's outer-LR grid axis, spread evenly over it."""
    from studies.methods import GRIDS

    axis = GRIDS["outer-lr"].values("outer_lr")
    if not 1 <= n <= len(axis):
        sys.exit(f"--points {n}: the outer-lr grid has {len(axis)} values; allowed: 1..{len(axis)}")
    if n == 1:
        return [axis[0]]
    return [axis[round(i * (len(axis) - 1) / (n - 1))] for i in range(n)]


def spread(n: int, m: int) -> list[int]:
    """m indices of range(n), spread evenly (the first and the last included)."""
    m = min(m, n)
    return [0] if m == 1 else sorted({round(i * (n - 1) / (m - 1)) for i in range(m)})


def child_env(extra: dict | None = None) -> dict:
    env = dict(
        os.environ,
        SWEEPER_COMPILE_CACHE="off",
        SWEEPER_COMPILE_LEVEL="default",
        PYTHONUNBUFFERED="1",
    )
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env.update(extra or {})
    return env


# ----------------------------------------------------------------------------------- (a), (b)
def worker(
    way: str, task: str, preset: str, points: list[float], seeds: int, chunk: int | str, out: str
) -> None:
    """Run way (a) or (b) in this (fresh) process and write its breakdown to ``out``."""
    from agents import run as agents_run
    from sweeper.config import resolve
    from sweeper.execution import runner
    from sweeper.execution.chunks import chunk_size

    t0 = time.perf_counter()
    cfgs = [resolve(task, "outer-lr", preset, {"outer_lr": s}) for s in points]
    compiles, compile_s, capacity = 0, 0.0, None
    if (
        way == "a" and chunk == "auto"
    ):  # as `sweeper grid --chunk auto` chooses it (sweeper.execution.runner.capacity)
        t = time.perf_counter()
        got = runner.capacity(cfgs[0], seeds)
        compiles, compile_s = (
            1,
            time.perf_counter() - t,
        )  # the one-point program, reused by one-point jobs
        chunk = min(got.units, len(points))
        capacity = {
            "units": got.units,
            "agent_bytes": got.agent_bytes,
            "budget_bytes": got.budget.bytes_per_device,
            "budget": got.budget.source,
            "devices": got.budget.devices,
            "chunk": chunk,
        }
    chunk = int(chunk)
    if (
        way == "a"
    ):  # balanced chunks of at most `chunk` points, as GridStage.next_job takes them (one worker)
        jobs, start = [], 0
        while start < len(points):
            size = chunk_size(len(points) - start, chunk, 1)
            jobs.append(list(range(start, start + size)))
            start += size
    else:
        jobs = [[i] for i in range(len(points))]
    train_s, eval_s = 0.0, 0.0
    finals: list[list[float | None]] = [[] for _ in points]
    for job in jobs:
        job_cfgs = [cfgs[i] for i in job for _ in range(seeds)]
        job_seeds = [seeds * i + s for i in job for s in range(seeds)]
        misses = agents_run._compiled.cache_info().misses
        r = runner.train(job_cfgs, job_seeds)
        if (
            agents_run._compiled.cache_info().misses > misses
        ):  # a cached program reports its old compile time
            compiles += 1
            compile_s += r.compile_seconds
        train_s += r.train_seconds - r.eval_seconds
        eval_s += r.eval_seconds
        for k, agent in enumerate(r.agents):
            finals[job[k // seeds]].append(agent.final_return)
    import jax

    Path(out).write_text(
        json.dumps(
            {
                "jobs": len(jobs),
                "agents_per_job": sorted({len(j) * seeds for j in jobs}),
                "compiles": compiles,
                "compile_seconds": compile_s,
                "train_seconds": train_s,
                "eval_seconds": eval_s,
                "in_process_seconds": time.perf_counter() - t0,
                "timesteps_per_agent": r.total_timesteps,
                "final_returns": finals,
                "devices": [str(d) for d in jax.devices()],
                "jax": jax.__version__,
                "capacity": capacity,
            }
        )
    )


def run_in_process_way(way: str, args: argparse.Namespace, points: list[float]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "way.json")
        cmd = [
            str(PYTHON),
            str(Path(__file__).resolve()),
            "--worker",
            way,
            "--worker-out",
            out,
            "--task",
            args.task,
            "--preset",
            args.preset,
            "--seeds",
            str(args.seeds),
            "--chunk",
            str(args.chunk),
            "--worker-points",
            ",".join(repr(s) for s in points),
        ]
        start = time.perf_counter()
        proc = subprocess.run(cmd, env=child_env(), capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            sys.exit(f"way ({way}) failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        res = json.loads(Path(out).read_text())
    res.update(
        way=way,
        label=LABELS[way],
        processes=1,
        points_run=len(points),
        wall_seconds=wall,
        train_eval_seconds=res["train_seconds"] + res["eval_seconds"],
    )
    res["other_seconds"] = wall - res["compile_seconds"] - res["train_eval_seconds"]
    return res


# ----------------------------------------------------------------------------------- (c)
def run_processes(args: argparse.Namespace, points: list[float]) -> dict:
    chosen = spread(len(points), args.process_points or len(points))
    extra = (
        {"XLA_PYTHON_CLIENT_PREALLOCATE": "false"} if args.parallel > 1 else {}
    )  # K processes share a GPU
    with tempfile.TemporaryDirectory() as tmp:

        def one(i: int) -> dict:
            out = os.path.join(tmp, f"{i}.json")
            cmd = [
                str(SWEEPER),
                "train",
                "--task",
                args.task,
                "--method",
                "outer-lr",
                "--set",
                f"outer_lr={points[i]!r}",
                "--seeds",
                str(args.seeds),
                "--seed",
                str(args.seeds * i),
                "--preset",
                args.preset,
                "--no-record",
                "--quiet",
                "--out",
                out,
            ]
            start = time.perf_counter()
            proc = subprocess.run(
                cmd, env=child_env(extra), capture_output=True, text=True, cwd=tmp
            )
            wall = time.perf_counter() - start
            if proc.returncode != 0:
                raise RuntimeError(
                    f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
                )
            res = json.loads(Path(out).read_text())
            train_eval = (
                len(res["seeds"]) * res["total_timesteps"] / max(res["steps_per_second"], 1e-9)
            )
            return {
                "point": i,
                "outer_lr": points[i],
                "wall_seconds": wall,
                "compile_seconds": res["compile_seconds"],
                "train_eval_seconds": train_eval,
                "final_returns": res["final_returns"],
                "command": " ".join(["sweeper"] + cmd[1:-2]),
            }

        start = time.perf_counter()
        with ThreadPoolExecutor(max_workers=args.parallel) as pool:
            try:
                procs = list(pool.map(one, chosen))
            except RuntimeError as e:
                sys.exit(str(e))
        wall = time.perf_counter() - start
    scale = len(points) / len(chosen)
    finals: list[list | None] = [None] * len(points)
    for p in procs:
        finals[p["point"]] = p["final_returns"]
    return {
        "way": "c",
        "label": LABELS["c"],
        "processes": len(chosen),
        "parallel": args.parallel,
        "points_run": len(chosen),
        "extrapolated": len(chosen) < len(points),
        "extrapolation_factor": scale,
        "measured_wall_seconds": wall,
        "wall_seconds": wall * scale,
        "compiles": len(points),
        "compile_seconds": sum(p["compile_seconds"] for p in procs) * scale,
        "train_seconds": None,
        "eval_seconds": None,
        "train_eval_seconds": sum(p["train_eval_seconds"] for p in procs) * scale,
        "other_seconds": sum(
            p["wall_seconds"] - p["compile_seconds"] - p["train_eval_seconds"] for p in procs
        )
        * scale,
        "per_process": procs,
        "final_returns": finals,
    }


# ----------------------------------------------------------------------------------- report
def max_diff(x: list, y: list) -> float | None:
    diffs = [
        abs(u - v)
        for px, py in zip(x, y)
        if px is not None and py is not None
        for u, v in zip(px, py)
        if u is not None and v is not None
    ]
    return max(diffs) if diffs else None


def fmt(x: float | None, digits: int = 1) -> str:
    return "-" if x is None else f"{x:,.{digits}f}"


def table(ways: dict) -> str:
    lines = [
        "| way | processes | programs compiled | compile s | train + eval s | other s | wall s | wall / (a) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for w in ways.values():
        train_eval = w["train_eval_seconds"]
        procs = f"{w['processes']}" + (
            f" of {w['points']}, x{w['extrapolation_factor']:.2f}" if w.get("extrapolated") else ""
        )
        if w["way"] == "c" and w.get("parallel", 1) > 1:
            procs += f", {w['parallel']} at a time"
        ratio = w.get("ratio_to_a")
        lines.append(
            f"| {w['label']} | {procs} | {w['compiles']} | {fmt(w['compile_seconds'])} | {fmt(train_eval)} | "
            f"{fmt(w['other_seconds'])} | {fmt(w['wall_seconds'])} | {'-' if ratio is None else f'{ratio:.2f}x'} |"
        )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default="breakout")
    p.add_argument(
        "--points", type=int, default=40, help="grid points (sigma values), at most the grid's 40"
    )
    p.add_argument(
        "--preset", default="smoke", help="budget preset (see README: paper | quick | demo | smoke)"
    )
    p.add_argument("--seeds", type=int, default=4, help="agents per point (the sweeper's 4)")
    p.add_argument(
        "--chunk",
        default=None,
        help="(a): points per compiled program, or auto (as `sweeper grid --chunk auto`; default: all)",
    )
    p.add_argument("--ways", nargs="+", choices=WAYS, default=list(WAYS), help="which ways to run")
    p.add_argument("--skip-processes", action="store_true", help="leave out (c)")
    p.add_argument(
        "--process-points",
        type=int,
        default=None,
        help="(c): run only this many of the processes (spread over the grid) and extrapolate to --points",
    )
    p.add_argument(
        "--parallel",
        type=int,
        default=1,
        help="(c): processes at a time (default 1: one after another)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="JSON output (default benchmarks/results/grid_batching_<task>.json)",
    )
    p.add_argument("--worker", choices=("a", "b"), help=argparse.SUPPRESS)
    p.add_argument("--worker-out", help=argparse.SUPPRESS)
    p.add_argument("--worker-points", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker:
        worker(
            args.worker,
            args.task,
            args.preset,
            [float(s) for s in args.worker_points.split(",")],
            args.seeds,
            args.chunk,
            args.worker_out,
        )
        return
    sys.path.insert(0, str(REPO))
    pts = sigmas(args.points)
    args.chunk = args.chunk or str(len(pts))
    if args.chunk != "auto" and not (args.chunk.isdigit() and int(args.chunk) > 0):
        sys.exit(f"--chunk {args.chunk}: allowed: a positive integer or auto")
    if args.seeds <= 0 or args.parallel <= 0 or (args.process_points or 1) <= 0:
        sys.exit("--seeds, --parallel and --process-points must be positive")
    ways_to_run = [w for w in args.ways if not (w == "c" and args.skip_processes)]
    out = Path(args.out or REPO / "benchmarks" / "results" / f"grid_batching_{args.task}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "task": args.task,
        "preset": args.preset,
        "points": len(pts),
        "outer_lr": pts,
        "seeds_per_point": args.seeds,
        "chunk": args.chunk,
        "hyperparameters": "task defaults + outer_lr (sweeper.config.resolve, method outer-lr)",
        "compile_cache": "off (SWEEPER_COMPILE_CACHE=off)",
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "cpu_cores_usable": len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else None,
        },
        "ways": {},
    }
    print(
        f"{args.task}, preset {args.preset}: {len(pts)} outer-LR points x {args.seeds} seeds; ways {', '.join(ways_to_run)}",
        flush=True,
    )
    for way in ways_to_run:
        res = run_in_process_way(way, args, pts) if way in ("a", "b") else run_processes(args, pts)
        res["points"] = len(pts)
        result["ways"][way] = res
        if "devices" in res:
            result["machine"].update(devices=res["devices"], jax=res["jax"])
        note = (
            f" (measured {res['measured_wall_seconds']:.1f} s for {res['points_run']} processes)"
            if res.get("extrapolated")
            else ""
        )
        print(
            f"{LABELS[way]}: wall {res['wall_seconds']:.1f} s{note}, compile {res['compile_seconds']:.1f} s "
            f"({res['compiles']} program(s))",
            flush=True,
        )
        out.write_text(json.dumps(result, indent=2) + "\n")
    ways = result["ways"]
    if "a" in ways:
        for w in ways.values():
            w["ratio_to_a"] = w["wall_seconds"] / ways["a"]["wall_seconds"]
        result["final_return_max_abs_diff_vs_a"] = {
            k: max_diff(ways["a"]["final_returns"], w["final_returns"])
            for k, w in ways.items()
            if k != "a"
        }
    out.write_text(json.dumps(result, indent=2) + "\n")
    print()
    print(table(ways))
    if "a" in ways:
        print(
            "\n"
            + ", ".join(f"({k})/(a) = {w['ratio_to_a']:.2f}x" for k, w in ways.items() if k != "a")
        )
        print(
            "max |final return - (a)'s| per agent: "
            + ", ".join(
                f"({k}) {fmt(d, 4)}" for k, d in result["final_return_max_abs_diff_vs_a"].items()
            )
        )
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
