"""A ``--workers`` training process (``sweeper.execution.pool``): it trains the jobs it is sent
and answers capacity questions, over a pipe to its coordinator. It imports only the runner (no
storage, no command line), so a spawned worker starts on the trainer's imports alone."""

from __future__ import annotations

import queue
import signal
import sys
import threading
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection

from sweeper import diagnostics
from sweeper.execution import runner


class _Stop(Exception):
    """Out of the trainer's segment loop at an evaluation boundary: the job was told to stop."""

    def __init__(self, segment: int) -> None:
        super().__init__(f"stopped after evaluation {segment}")
        self.segment = segment


def serve(
    conn: Connection,
    train: Callable[..., runner.BatchResult],
    capacity: Callable[..., runner.Capacity] = runner.capacity,
    prepare: Callable[..., float] | None = None,
) -> None:
    """A worker process: train the jobs it is sent, in order, report segments and results, and
    answer capacity questions about its devices, until told to stop. Messages are read as they
    come (a thread), so with ``prepare`` (``--prefetch``) a job sent while another trains has its
    program compiled meanwhile, on that thread's helper (``agents.run`` compiles a program once).
    ``("stop", n)`` stops the n-th job it was sent (0-based) at its next evaluation boundary: it
    answers ``("pruned", segment)`` instead of a result (``Job.watch``), unless that boundary is
    its last evaluation: a job that trained them all answers its result. Its diagnostics go to
    the coordinator as ``("diagnostic", line)``, which hands them to its own sink."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the coordinator decides when to stop
    sending = threading.Lock()  # the prefetch thread's diagnostics and this one's results

    def send(message: tuple) -> None:
        with sending:
            conn.send(message)

    def said(text: str) -> None:
        try:
            send(("diagnostic", text))
        except (BrokenPipeError, ConnectionResetError, EOFError, OSError):
            sys.stderr.write(text + "\n")  # the coordinator is gone: this process's own stderr

    with diagnostics.to(said):
        _jobs(conn, send, train, capacity, prepare)


def _jobs(
    conn: Connection,
    send: Callable[[tuple], None],
    train: Callable[..., runner.BatchResult],
    capacity: Callable[..., runner.Capacity],
    prepare: Callable[..., float] | None,
) -> None:
    """``serve``'s loop: messages in from ``conn``, answers out through ``send``."""
    inbox: queue.Queue = queue.Queue()
    stops: set[int] = set()  # jobs (by the order they were sent) to stop

    def read() -> None:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                message = None
            if message is not None and message[0] == "stop":
                stops.add(message[1])
                continue
            if prepare is not None and message is not None and message[0] == "train":
                threading.Thread(
                    target=_prepare_quietly, args=(prepare, message), daemon=True
                ).start()
            inbox.put(message)
            if message is None:
                return

    threading.Thread(target=read, daemon=True, name="inbox").start()
    sent = -1  # the job training now, by the order the jobs were sent
    while True:
        message = inbox.get()
        if message is None:
            return
        if message[0] == "capacity":
            try:
                send(("capacity", capacity(*message[1:])))
            except Exception as e:
                send(("error", f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=5)}"))
            continue
        _, cfgs, seeds, program_steps = message
        sent += 1

        def on_segment(p: runner.SegmentProgress, job: int = sent) -> None:
            send(("segment", p))
            if job in stops and p.segment < p.segments:  # (a trial's last evaluation is kept)
                raise _Stop(p.segment)  # out of the trainer's segment loop

        try:
            send(("result", train(cfgs, seeds, on_segment, program_steps=program_steps)))
        except _Stop as e:
            send(("pruned", e.segment))
        except Exception as e:
            send(("error", f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=5)}"))


def _prepare_quietly(prepare: Callable[..., float], message: tuple) -> None:
    """Compile a sent job's program ahead of its turn; an error is raised again, where it belongs,
    when the job trains."""
    _, cfgs, seeds, program_steps = message
    try:
        prepare(cfgs, len(seeds), program_steps)
    except Exception:
        pass
