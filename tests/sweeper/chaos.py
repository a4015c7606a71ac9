"""Chaos run of the exactly-once engine: concurrent whole pipelines, random SIGKILLs and a
PostgreSQL restart, then one clean re-run per task, then the exactly-once checks.

Instant fake trainer (``tests/sweeper/fake_trainer.py``), a PostgreSQL server of its own
(``tests/postgres.py``). The issue's scenario, about 5 minutes on 2 cores:

    .venv/bin/python -m tests.sweeper.chaos --tasks cartpole breakout hopper --commands 6 \\
        --duration 180 --kill-every 15 --restart-at 90

Every ``--kill-every`` seconds one running command, chosen at random, gets SIGKILL and a new one
takes its place, so ``--commands`` keep running until ``--duration``; at ``--restart-at`` the
server goes down for ``--down`` seconds. The commands left are then allowed to finish, each task's
pipeline is run once more alone, and every study must be exact: the baseline's trials, every grid
point once, every final seed once, 4 rows per trial and point. Prints what happened; exit code 0
when everything is exact.
"""

from __future__ import annotations

import argparse
import random
import signal
import sys
import time

from studies import methods as M
from tests.sweeper.workers import check_baseline, check_finals, check_grid, run, spawn

METHODS = ["baseline", *M.PROTOCOL_GRIDS]  # what the pipeline runs


def pipeline_args(task: str, url: str, trials: int, freeze_at: int, seeds: int) -> list[str]:
    return [
        "pipeline",
        "--task",
        task,
        "--preset",
        "smoke",
        "--quiet",
        "--trials",
        str(trials),
        "--freeze-at",
        str(freeze_at),
        "--seeds",
        str(seeds),
        "--chunk",
        "20",
        "--storage",
        url,
    ]


def chaos(
    server,
    url: str,
    tasks: list[str],
    commands: int,
    duration: float,
    kill_every: float,
    restart_at: float,
    down: float,
    trials: int = 6,
    freeze_at: int = 4,
    seeds: int = 8,
    train_seconds: float = 0.3,
    seed: int = 0,
    log=print,
    finish_seconds: float = 300.0,
) -> dict:
    """Run the scenario (module docstring) on ``server`` (a ``tests.postgres.PostgresServer``) and
    database ``url``; returns counts of what happened. Raises AssertionError if not exact."""
    rng = random.Random(seed)
    args = {t: pipeline_args(t, url, trials, freeze_at, seeds) for t in tasks}

    def start(i: int):
        task = tasks[i % len(tasks)]
        return task, spawn(*args[task], FAKE_TRAIN_SECONDS=train_seconds)

    procs = [start(i) for i in range(commands)]
    begun, kills, restarted, finished = time.monotonic(), 0, False, []
    next_kill = begun + kill_every
    while time.monotonic() - begun < duration:
        time.sleep(0.2)
        now = time.monotonic()
        for i, (task, p) in enumerate(procs):
            if p.poll() is not None:  # done (or died): keep the pressure up with a new one
                finished.append((task, p.returncode, p.communicate()[0]))
                procs[i] = start(i)
        if now >= next_kill:
            i = rng.randrange(len(procs))
            procs[i][1].send_signal(signal.SIGKILL)
            procs[i][1].communicate()
            kills += 1
            log(f"[{now - begun:5.1f} s] SIGKILL a {procs[i][0]} pipeline")
            procs[i] = start(i)
            next_kill += kill_every
        if not restarted and now - begun >= restart_at:
            log(f"[{now - begun:5.1f} s] PostgreSQL down for {down:g} s")
            server.restart(down_seconds=down)
            restarted = True
            log(f"[{time.monotonic() - begun:5.1f} s] PostgreSQL up again")
    log(f"[{time.monotonic() - begun:5.1f} s] no more faults; letting {len(procs)} commands finish")
    deadline = time.monotonic() + finish_seconds
    while any(p.poll() is None for _, p in procs) and time.monotonic() < deadline:
        time.sleep(0.5)
    hung = [(t, p) for t, p in procs if p.poll() is None]
    for task, p in hung:
        log(
            f"a {task} pipeline (pid {p.pid}) still runs after {finish_seconds:g} s:\n{_stacks(p.pid)}"
        )
        p.kill()
    for task, p in procs:
        finished.append((task, p.wait(), p.communicate()[0]))
    if hung:
        tails = "; ".join(
            out.strip().splitlines()[-1] for t, c, out in finished[-len(procs) :] if out.strip()
        )
        raise AssertionError(f"{len(hung)} commands hung after the faults ({tails[:2000]})")
    crashed = [(t, c, o) for t, c, o in finished if c not in (0, -signal.SIGKILL)]
    crashes = [
        f"a {task} pipeline exited {code}: " + " | ".join(out.strip().splitlines()[-8:])
        for task, code, out in crashed
    ]
    for line in crashes:
        log(line)
    for task in tasks:
        code, out = run(*args[task], timeout=900)
        assert code == 0, out
        log(f"clean re-run of {task}: exit 0")
    for task in tasks:
        check_baseline(url, trials, task)
        for method in M.PROTOCOL_GRIDS:
            check_grid(url, method, task)
        check_finals(url, METHODS, seeds, task)
    log(
        f"exact: {len(tasks)} tasks' baselines ({trials} trials), grids ({', '.join(M.PROTOCOL_GRIDS)}), finals "
        f"({seeds} seeds x {len(METHODS)} methods)"
    )
    return {
        "kills": kills,
        "restarted": restarted,
        "finished": len(finished),
        "crashed": len(crashed),
        "crashes": crashes,
    }


def _stacks(pid: int) -> str:
    """The Python stacks of process ``pid`` (``py-spy dump``, where it is installed)."""
    import shutil
    import subprocess

    if shutil.which("py-spy") is None:
        return "(install py-spy to see where it waits)"
    return subprocess.run(
        ["py-spy", "dump", "--pid", str(pid)], capture_output=True, text=True
    ).stdout


def main(argv=None) -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--tasks", nargs="+", default=["cartpole", "breakout", "hopper"])
    p.add_argument("--commands", type=int, default=6)
    p.add_argument("--duration", type=float, default=180.0)
    p.add_argument("--kill-every", type=float, default=15.0)
    p.add_argument("--restart-at", type=float, default=90.0)
    p.add_argument("--down", type=float, default=3.0)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    from tests.postgres import start_server

    server = start_server()
    try:
        url = server.create_database()
        t0 = time.monotonic()
        out = chaos(
            server,
            url,
            args.tasks,
            args.commands,
            args.duration,
            args.kill_every,
            args.restart_at,
            args.down,
            seed=args.seed,
        )
        print(f"done in {time.monotonic() - t0:.0f} s: {out}")
    except AssertionError as e:
        print(f"NOT EXACT: {e}", file=sys.stderr)
        sys.exit(1)
    finally:
        server.stop()


if __name__ == "__main__":
    main()
