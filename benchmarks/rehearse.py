"""A rehearsal of the whole study's orchestration with the instant stand-in trainer.

The paper's protocol for every task (default: the 14 paper tasks): 600 TPE trials, freeze at 500,
the three grids (40 / 90 / 100 points), 64 final seeds per method, run by ``--workers`` pipeline
commands on one PostgreSQL server of its own (``tests/postgres.py``), each command going through
the tasks in its own rotated order, so the commands share every task's work. Optional chaos: a
random command SIGKILLed (and replaced) every ``--kill-every`` seconds, and the server restarted
once at ``--restart-at``. Then one clean re-run per task, the exactly-once checks, and the costs:

* coordinator CPU per unit (a baseline trial, a grid point, a final seed), with TPE's ``ask``
  apart (``FAKE_ASK_LOG`` of ``tests/sweeper/fake_trainer.py``);
* ask latency (wall, median) around trials 100, 300 and 600;
* the database's size and rows; ``report`` time and peak memory on it; ``export`` and ``import``
  (into an empty SQLite file) times.

    .venv/bin/python benchmarks/rehearse.py                             # the whole study, 8 commands
    .venv/bin/python benchmarks/rehearse.py --kill-every 60 --restart-at 600
    .venv/bin/python benchmarks/rehearse.py --tasks cartpole --trials 60 --freeze-at 50 --seeds 8 --workers 2

Writes ``benchmarks/results/rehearsal.json`` (``--out``) and prints a table; exit 1 if not exact.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from studies import methods as M  # noqa: E402
from studies.tasks import TASKS  # noqa: E402

# The orchestration goal is per unit: TPE's ask aside and the commands' starts aside (a start is per
# command, ~3 s of CPU for imports and reading a task's state, and the rehearsal's split of the
# work into 8 x 14 + 14 commands is its own choice); coordinator_cpu_ms_per_unit, with the
# starts, and command_startup_cpu_s are reported beside it.
GOALS = {
    "coordinator_cpu_ms_per_unit_less_startup": 20.0,
    "report_s": 120.0,
    "report_peak_gib": 4.0,
    "export_s": 60.0,
    "import_s": 120.0,
}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _group_cpu(pgid: int) -> float:
    """CPU seconds so far of the processes in group ``pgid`` other than its leader: a worker
    script's running pipeline command. SIGKILLed with its shell, that command is never waited
    for by anyone, so its CPU would not reach ``RUSAGE_CHILDREN``: read it just before the kill."""
    tick, total = os.sysconf("SC_CLK_TCK"), 0.0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        pid = int(stat.parent.name)
        if (
            int(fields[2]) == pgid and pid != pgid
        ):  # fields after "(comm)": state ppid pgrp ... utime stime
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def _command(task: str, url: str, a: argparse.Namespace) -> list[str]:
    return [
        sys.executable,
        "-m",
        "tests.sweeper.fake_trainer",
        "pipeline",
        "--task",
        task,
        "--preset",
        "paper",
        "--trials",
        str(a.trials),
        "--freeze-at",
        str(a.freeze_at),
        "--seeds",
        str(a.seeds),
        "--storage",
        url,
        "--quiet",
    ]


def _env(ask_log: Path) -> dict[str, str]:
    return {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "FAKE_ASK_LOG": str(ask_log),
        "SWEEPER_STORAGE": "",
        "SWEEPER_DB_OUTAGE_SECONDS": "300",
    }


def _worker_script(tasks: list[str], url: str, a: argparse.Namespace, done: Path) -> list[str]:
    """One worker command: the pipelines of ``tasks`` one after another (a shell loop), each
    finished task appended to the file ``done``. A worker that replaces a killed one starts at the
    task it was killed in (a Slurm array task requeued does the same: its own task again), so the
    command count, and the CPU of starting commands, does not grow with the kills."""
    finished = set(done.read_text().split()) if done.exists() else set()
    lines = " && ".join(
        f"{' '.join(_command(t, url, a))} && echo {t} >> {done}" for t in tasks if t not in finished
    )
    return ["bash", "-c", lines or "true"]


def rehearse(a: argparse.Namespace) -> dict:
    from tests.postgres import start_server
    from tests.sweeper.workers import check_baseline, check_finals, check_grid

    server = start_server()
    work = Path(tempfile.mkdtemp(prefix="sweeper-rehearsal-"))
    ask_log = work / "asks.log"
    env = _env(ask_log)
    rng = random.Random(a.seed)
    out: dict = {
        "tasks": a.tasks,
        "trials": a.trials,
        "freeze_at": a.freeze_at,
        "seeds": a.seeds,
        "workers": a.workers,
        "kill_every_s": a.kill_every,
        "restart_at_s": a.restart_at,
    }
    try:
        url = server.create_database()
        cpu0, t0 = _children_cpu(), time.monotonic()

        started = []

        def start(i: int) -> subprocess.Popen:
            started.append(i)
            k = i % len(a.tasks)
            order = a.tasks[k:] + a.tasks[:k]
            return subprocess.Popen(
                _worker_script(order, url, a, work / f"worker{i}.done"),
                cwd=ROOT,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=open(work / f"worker{i}.err", "a"),
                start_new_session=True,
            )

        procs = {i: start(i) for i in range(a.workers)}
        kills, restarted, next_kill, killed_cpu = 0, False, a.kill_every or float("inf"), 0.0
        while any(p.poll() is None for p in procs.values()):
            now = time.monotonic() - t0
            if now >= next_kill:
                alive = [i for i, p in procs.items() if p.poll() is None]
                if alive:
                    i = rng.choice(alive)
                    killed_cpu += _group_cpu(procs[i].pid)
                    os.killpg(procs[i].pid, signal.SIGKILL)
                    procs[i].wait()
                    procs[i] = start(i)
                    kills += 1
                next_kill += a.kill_every
            if a.restart_at >= 0 and not restarted and now >= a.restart_at:
                server.restart(down_seconds=3.0)
                restarted = True
            if a.progress and int(now) % a.progress == 0:
                print(
                    f"[{now:7.0f} s] {sum(p.poll() is None for p in procs.values())} commands running, {kills} kills",
                    flush=True,
                )
            time.sleep(1.0)
        failed = {i: p.returncode for i, p in procs.items() if p.returncode != 0}
        wall = time.monotonic() - t0
        rerun_cpu0 = _children_cpu()
        for task in a.tasks:  # one clean re-run per task
            done = subprocess.run(
                _command(task, url, a), cwd=ROOT, env=env, capture_output=True, text=True
            )
            if done.returncode != 0:
                failed[f"rerun {task}"] = done.stderr[-500:]
        cpu = _children_cpu() - cpu0 + killed_cpu
        rerun_cpu = (_children_cpu() - rerun_cpu0) / len(
            a.tasks
        )  # a pipeline command with nothing left to do
        out.update(
            wall_s=round(wall, 1),
            commands_failed=failed,
            kills=kills,
            restarted=restarted,
            killed_commands_cpu_s=round(killed_cpu, 1),
            worker_scripts_started=len(started),
            idle_pipeline_cpu_s=round(rerun_cpu, 2),
        )

        exact, problems = True, []
        for task in a.tasks:
            try:
                check_baseline(url, a.trials, task)
                for method in M.PROTOCOL_OUTER:  # the pipeline's: the paper's three
                    check_grid(url, method, task)
                check_finals(url, list(M.PROTOCOL_METHODS), a.seeds, task)
            except AssertionError as e:
                exact = False
                problems.append(f"{task}: {str(e)[:300]}")
        if (
            failed
        ):  # a command that exited non-zero (not killed: those are replaced) is a finding too
            exact = False
            problems.append(f"commands failed: {', '.join(map(str, failed))}")
        out.update(exact=exact, problems=problems)

        grid_points = sum(len(M.GRIDS[m].points()) for m in M.PROTOCOL_OUTER)
        units = len(a.tasks) * (a.trials + grid_points + a.seeds * len(M.PROTOCOL_METHODS))
        asks = (
            [line.split() for line in ask_log.read_text().splitlines()] if ask_log.exists() else []
        )
        ask_cpu = sum(float(x[3]) for x in asks)
        per_trial: dict[
            tuple[str, str, int], float
        ] = {}  # (pid, study, number): ask + suggest wall
        for x in asks:
            if x[1].endswith("/baseline"):
                key = (x[0], x[1], int(x[2]))
                per_trial[key] = per_trial.get(key, 0.0) + float(x[4])
        baseline_asks = [(number, wall) for (_, _, number), wall in per_trial.items()]

        def latency(n: int) -> float | None:
            near = [w for number, w in baseline_asks if abs(number - (n - 1)) <= max(5, n // 50)]
            return round(statistics.median(near) * 1000, 1) if near else None

        out.update(
            units=units,
            coordinator_cpu_s=round(cpu, 1),
            ask_cpu_s=round(ask_cpu, 1),
            asks=len(per_trial),
            coordinator_cpu_ms_per_unit=round((cpu - ask_cpu) / units * 1000, 2),
            coordinator_cpu_ms_per_unit_with_ask=round(cpu / units * 1000, 2),
            ask_latency_ms={str(n): latency(n) for n in (100, 300, 600) if n <= a.trials},
        )
        # each worker runs every task's pipeline command once, a kill adds one (the task again), and
        # the clean re-runs one per task: what starting and resuming commands costs, apart
        commands = a.workers * len(a.tasks) + kills + len(a.tasks)
        startup = commands * rerun_cpu
        out.update(
            pipeline_commands=commands,
            command_startup_cpu_s=round(startup, 1),
            coordinator_cpu_ms_per_unit_less_startup=round(
                (cpu - ask_cpu - startup) / units * 1000, 2
            ),
        )
        out.update(measure(server, url, work, env))
        out["goals"] = {
            k: {"goal": v, "measured": out.get(k), "met": out.get(k) is not None and out[k] <= v}
            for k, v in GOALS.items()
        }
        return out
    finally:
        server.stop()
        shutil.rmtree(server.data, ignore_errors=True)
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)


def measure(server, url: str, work: Path, env: dict[str, str]) -> dict:
    """The storage's size and rows; ``report``, ``export`` (of the whole storage) and ``import`` (of
    that file into an empty SQLite file): wall seconds, and the report's peak memory."""
    out: dict = {}
    size = server.sql(url, "SELECT pg_database_size(current_database())")[0][0]
    counts = {
        t: server.sql(url, f"SELECT count(*) FROM {t}")[0][0]
        for t in ("runs", "evaluations", "trials")
    }
    out.update(database_mib=round(size / 2**20, 1), rows=counts)

    def timed(*args: str) -> tuple[float, int]:
        cmd = ["/usr/bin/time", "-f", "%M", sys.executable, "-m", "sweeper.commands.app", *args]
        start_t = time.monotonic()
        done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(args[:1])} failed: {done.stderr[-800:]}")
        return time.monotonic() - start_t, int(done.stderr.strip().splitlines()[-1])  # KiB

    for old in ("report", "study.db", "imported.db"):
        shutil.rmtree(work / old, ignore_errors=True) if old == "report" else (work / old).unlink(
            missing_ok=True
        )
    report_s, report_kib = timed("report", "--storage", url, "--out", str(work / "report"))
    shared = work / "study.db"
    export_s, _ = timed("export", str(shared), "--storage", url)
    import_s, _ = timed("import", str(shared), "--storage", f"sqlite:///{work / 'imported.db'}")
    out.update(
        report_s=round(report_s, 1),
        report_peak_gib=round(report_kib / 2**20, 2),
        export_s=round(export_s, 1),
        import_s=round(import_s, 1),
        export_mib=round(shared.stat().st_size / 2**20, 1),
    )
    return out


def measure_from(path: Path, a: argparse.Namespace) -> dict:
    """``measure`` again on the storage a rehearsal left (its ``--keep`` folder's ``imported.db``,
    or any export), loaded into a fresh PostgreSQL server: to measure the report, export and import
    on a quiet machine, or after changing them, without rehearsing the sweeps again."""
    from tests.postgres import start_server

    server = start_server()
    work = Path(tempfile.mkdtemp(prefix="sweeper-measure-"))
    env = _env(work / "asks.log")
    try:
        url = server.create_database()
        done = subprocess.run(
            [sys.executable, "-m", "sweeper.commands.app", "import", str(path), "--storage", url],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            raise RuntimeError(f"loading {path} failed: {done.stderr[-800:]}")
        out = {"measured_from": str(path), **measure(server, url, work, env)}
        out["goals"] = {
            k: {"goal": v, "measured": out.get(k), "met": out.get(k) is not None and out[k] <= v}
            for k, v in GOALS.items()
            if k in out
        }
        return out
    finally:
        server.stop()
        shutil.rmtree(server.data, ignore_errors=True)
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--tasks", nargs="+", default=[t for t, s in TASKS.items() if s.suite != "sanity"]
    )
    p.add_argument("--trials", type=int, default=600)
    p.add_argument("--freeze-at", type=int, default=500)
    p.add_argument("--seeds", type=int, default=64)
    p.add_argument("--workers", type=int, default=8, help="pipeline commands at once")
    p.add_argument(
        "--kill-every", type=float, default=0, help="SIGKILL a random command every S s (0: never)"
    )
    p.add_argument(
        "--restart-at", type=float, default=-1, help="restart the server once at T s (-1: never)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--progress", type=int, default=60, help="a status line every N s (0: none)")
    p.add_argument(
        "--keep", action="store_true", help="keep the work folder (logs, report, exported file)"
    )
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/rehearsal.json")
    p.add_argument(
        "--measure-from",
        type=Path,
        default=None,
        metavar="FILE",
        help="only measure report, export and import on FILE (a kept imported.db, or an export) loaded "
        "into a fresh server; writes --out",
    )
    a = p.parse_args(argv)
    unknown = [t for t in a.tasks if t not in TASKS]
    if unknown:
        p.error(f"unknown task(s) {', '.join(unknown)}; allowed: {', '.join(TASKS)}")
    result = measure_from(a.measure_from, a) if a.measure_from else rehearse(a)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "goals"}, indent=2))
    print("| goal | measured | limit | met |\n|---|---|---|---|")
    for name, g in result["goals"].items():
        print(f"| {name} | {g['measured']} | {g['goal']} | {'yes' if g['met'] else 'NO'} |")
    return 0 if result.get("exact", True) else 1  # (--measure-from checks no counts)


if __name__ == "__main__":
    sys.exit(main())
