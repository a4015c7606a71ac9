"""``--workers K``: K training processes fed by one coordinator, the only process that opens the
storage (so an SQLite storage keeps a single writer).

Each worker is a fresh process (multiprocessing's *spawn*: no JAX state is inherited) pinned to
its own CPU core (``SWEEPER_XLA_CPU_CORE``) or, on a GPU machine, to its own GPU
(``CUDA_VISIBLE_DEVICES``). The coordinator sends a job's configurations and seeds to an idle
worker and collects results as each job finishes, so one slow trial never idles the others (a
batch-synchronous sweeper would wait for the whole batch). A worker that dies is noticed at once
through its process sentinel: its job is handed back to the stage (its trial failed, its grid
point or seeds freed) and a new worker takes its place. Workers ignore SIGINT; the coordinator
stops them when it ends, so Ctrl-C and SIGTERM stop everything cleanly.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from agents.results import Capacity, DeviceBudget
from sweeper import diagnostics
from sweeper.config import RunConfig
from sweeper.errors import SweepError, UsageError
from sweeper.execution import runner, worker
from sweeper.execution.jobs import Job, Progress, Pruned, WorkerLost, noop

MAX_WORKERS = 256
CAPACITY_ATTEMPTS = 3  # fresh workers asked for a capacity before the command gives up


def gpu_count() -> int:
    """Visible NVIDIA GPUs (``nvidia-smi -L``), without initialising JAX in this process."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        return len([d for d in visible.split(",") if d.strip() and d.strip() != "-1"])
    if shutil.which("nvidia-smi") is None:
        return 0
    try:
        out = subprocess.run(
            ["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return 0
    return sum(line.startswith("GPU ") for line in out.splitlines())


def parse_workers(text: str | int) -> int:
    """``--workers``: a positive integer, or ``auto`` (one per GPU, else one per usable CPU core)."""
    if isinstance(text, int) or str(text).strip().isdigit():
        k = int(text)
        if not 0 < k <= MAX_WORKERS:
            raise UsageError(f"--workers {k} is not allowed; allowed: 1..{MAX_WORKERS} or auto")
        return k
    if str(text).strip().lower() == "auto":
        return gpu_count() or len(os.sched_getaffinity(0))
    raise UsageError(f"--workers {text!r} is not allowed; allowed: a positive integer or auto")


def _placement(index: int) -> dict[str, str]:
    """Environment of worker ``index``: its GPU where there are GPUs, else its CPU core."""
    gpus = gpu_count()
    if gpus:
        visible = os.environ.get("CUDA_VISIBLE_DEVICES")
        ids = [d.strip() for d in visible.split(",")] if visible else [str(i) for i in range(gpus)]
        return {"CUDA_VISIBLE_DEVICES": ids[index % len(ids)]}
    cores = sorted(os.sched_getaffinity(0))
    return {"SWEEPER_XLA_CPU_CORE": str(cores[index % len(cores)])}


@dataclass
class _Slot:
    index: int
    process: Any
    conn: Connection
    job: Job | None = None  # training now
    queued: Job | None = None  # sent, next in line (--prefetch)
    ended: int = (
        0  # jobs this process has ended: the order (0-based) in which ``job`` was sent to it
    )
    stopping: bool = False  # ``job``'s watch said stop, and the process was told
    segment: int = 0  # ``job``'s last evaluation reported, of ``segments``
    segments: int = 0


class ProcessExecutor:
    """K worker processes (an Executor of ``sweeper.execution.jobs``).

    With ``prefetch``, each worker also holds the next job while one trains and compiles its
    program meanwhile (as ``InlineExecutor`` does in one process): on a machine of several GPUs,
    no GPU idles through a new TPE shape's compilation. The waiting job holds its lease, so an
    interrupt or a dead worker releases it with the running one."""

    def __init__(
        self,
        workers: int,
        progress: Progress = noop,
        train: Callable[..., runner.BatchResult] | None = None,
        capacity: Callable[..., runner.Capacity] | None = None,
        prefetch: bool = False,
        prepare: Callable[..., float] | None = None,
    ) -> None:
        """``train``, ``capacity``, ``prepare``: what the workers call, ``sweeper.execution.runner``'s by
        default (module-level functions: they travel to the workers by name)."""
        self._ctx = mp.get_context("spawn")
        self.progress = progress
        self._train = train or runner.train
        self._capacity = capacity or runner.capacity
        self.prefetch = prefetch
        self._prepare = (prepare or runner.prepare) if prefetch else None
        self._slots = [self._start(i) for i in range(workers)]
        self.replaced = 0

    def _start(self, index: int) -> _Slot:
        """Start worker ``index``. Its placement is in its environment from its first instruction
        (a spawned process copies ours at start), before it imports JAX and pins its XLA pool."""
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(
            target=worker.serve,
            args=(child, self._train, self._capacity, self._prepare),
            name=f"sweeper-worker-{index}",
            daemon=True,
        )
        placement = _placement(index)
        saved = {k: os.environ.get(k) for k in placement}
        os.environ.update(placement)
        try:
            process.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        child.close()
        return _Slot(index, process, parent)

    def free(self) -> int:
        idle = sum(s.job is None for s in self._slots)
        return idle + (
            sum(s.job is not None and s.queued is None for s in self._slots) if self.prefetch else 0
        )

    def running(self) -> list[Job]:
        return [j for s in self._slots for j in (s.job, s.queued) if j is not None]

    def submit(self, job: Job) -> None:
        """To an idle worker, else (``prefetch``) to the first busy one with no job waiting."""
        slot = next((s for s in self._slots if s.job is None), None)
        if slot is None:
            slot = next(s for s in self._slots if s.queued is None and self.prefetch)
            slot.queued = job
        else:
            slot.job = job
            self._started(slot, job)
        self._send(slot, ("train", job.cfgs, job.seeds, job.program_steps))

    def _send(self, slot: _Slot, message: tuple | None) -> bool:
        """Send to a worker (``None``: end its process); False when it is dead already (its pipe
        broken: ``wait`` then sees the dead process and hands its job back). A broken pipe must not
        escape: click would end the command with exit code 1 and no message, taking it for a
        closed stdout."""
        try:
            slot.conn.send(message)
            return True
        except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
            return False

    def _started(self, slot: _Slot, job: Job) -> None:
        """Report that ``slot`` began training ``job`` (its ``job`` now)."""
        self.progress(
            "batch",
            {
                "agents": len(job.seeds),
                "label": job.label,
                "slot": slot.index,
                "segments": runner.static_of(job.cfgs[0]).evals,
            },
        )

    def capacity(self, cfg: RunConfig, agents_per_unit: int) -> runner.Capacity:
        """Asked of an idle worker (every worker has the same kind of device): it compiles the
        one-unit program, which stays in its caches for the job that follows."""
        slot = next((s for s in self._slots if s.job is None), None)
        if slot is None:  # (the stages ask when they start, with every worker idle)
            return Capacity(
                1, agents_per_unit, 0, DeviceBudget("unknown", 1, 0, "no idle worker to ask")
            )
        deaths = []
        for _ in range(
            CAPACITY_ATTEMPTS
        ):  # a worker that dies (starting, or measuring) is replaced and asked again
            self._send(slot, ("capacity", cfg, agents_per_unit))
            while True:
                ready = wait([slot.conn, slot.process.sentinel])
                if slot.conn in ready:
                    try:
                        kind, payload = slot.conn.recv()
                    except (EOFError, OSError):
                        kind, payload = None, None
                    if kind == "diagnostic":
                        diagnostics.emit(payload)
                        continue
                    if kind == "capacity":
                        return payload
                    if kind == "error":
                        raise RuntimeError(f"worker {slot.index}: {payload}")
                if not slot.process.is_alive():
                    deaths.append(slot.process.exitcode)
                    diagnostics.warn(
                        f"worker process {slot.index} died (exit code {deaths[-1]}) while starting or "
                        "measuring its capacity; starting another"
                    )
                    self._replace(slot)
                    break
        raise SweepError(
            f"worker process {slot.index} died {len(deaths)} times while starting or measuring its "
            f"capacity (exit codes {', '.join(map(str, deaths))}); nothing was trained. Check that "
            "`sweeper train` runs on this machine (memory, a device), then re-run the command"
        )

    def wait(self, timeout: float) -> list[tuple[Job, runner.BatchResult | Exception]]:
        busy = [s for s in self._slots if s.job is not None]
        if not busy:
            return []
        ready = wait([s.conn for s in busy] + [s.process.sentinel for s in busy], timeout)
        done: list[tuple[Job, runner.BatchResult | Exception]] = []
        for slot in busy:
            job = slot.job
            assert job is not None  # (busy: every slot here holds a job)
            outcome: runner.BatchResult | Exception | None = None
            if slot.conn in ready:
                try:
                    while slot.conn.poll():
                        kind, payload = slot.conn.recv()
                        if kind == "diagnostic":
                            diagnostics.emit(payload)
                        elif kind == "segment":
                            self.progress(
                                "segment",
                                {
                                    "slot": slot.index,
                                    "segment": payload.segment,
                                    "segments": payload.segments,
                                    "step": payload.step,
                                    "returns": payload.mean_returns,
                                },
                            )
                            self._watch(slot, payload)
                        elif kind == "pruned":  # (a result that beat the stop is a result)
                            outcome = Pruned(job.label, slot.segment, slot.segments)
                            break
                        else:
                            outcome = (
                                payload
                                if kind == "result"
                                else RuntimeError(f"worker {slot.index}: {payload}")
                            )
                            break
                except (EOFError, OSError):
                    outcome = None  # the pipe closed: the process died, seen below
            if outcome is None and not slot.process.is_alive():
                code = slot.process.exitcode
                outcome = WorkerLost(
                    f"worker process {slot.index} died (exit code {code}) while starting or "
                    f"training {job.label}"
                )
                if slot.queued is not None:
                    done.append(
                        (
                            slot.queued,
                            WorkerLost(
                                f"worker process {slot.index} died (exit code {code}) "
                                f"with {slot.queued.label} waiting"
                            ),
                        )
                    )
                    slot.queued = None
                self._replace(slot)
            if outcome is not None:
                done.append((job, outcome))
                slot.job, slot.queued = slot.queued, None  # the worker goes on with the waiting job
                if not isinstance(outcome, WorkerLost):  # (a replaced process has ended none)
                    slot.ended, slot.stopping = slot.ended + 1, False
                if slot.job is not None:
                    self._started(slot, slot.job)
        return done

    def _watch(self, slot: _Slot, p: runner.SegmentProgress) -> None:
        """Show the job's watch an evaluation; the first time it says stop, tell the worker, which
        stops at its next evaluation boundary (it trains on meanwhile: the stop may come one or more
        evaluations late, and those evaluations reach the watch too)."""
        slot.segment, slot.segments = p.segment, p.segments
        job = slot.job
        if job is not None and job.watch is not None and job.watch(p) and not slot.stopping:
            slot.stopping = True
            self._send(slot, ("stop", slot.ended))

    def _replace(self, slot: _Slot) -> None:
        slot.conn.close()
        fresh = self._start(slot.index)
        slot.process, slot.conn = fresh.process, fresh.conn
        slot.ended, slot.stopping = 0, False
        self.replaced += 1

    def close(self) -> None:
        """Stop every worker: idle ones when told, busy ones (an interrupted command) at once."""
        for slot in self._slots:
            try:
                if slot.job is None and slot.queued is None and slot.process.is_alive():
                    self._send(slot, None)
                else:
                    slot.process.terminate()
            except (OSError, ValueError):
                pass
        for slot in self._slots:
            slot.process.join(timeout=10)
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join(timeout=5)
            slot.conn.close()

    def __enter__(self) -> ProcessExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
