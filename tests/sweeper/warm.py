"""Sweeper processes for the tests, forked from a warm server instead of started cold.

A sweeper process spends most of a short command importing (sqlalchemy, optuna, alembic, typer,
rich, the CLI): about 1.2 CPU seconds before its first line of work. The tests start hundreds of
them, so ``start`` forks each from one server process per test process (multiprocessing's
*forkserver*) that has imported those modules already (``tests/sweeper/warm_server.py``). The
child is a process of its own: its own pid, environment, working directory and signals, its
output (stdout and stderr together) in a file, its exit code its ``SystemExit``'s or minus the
signal that ended it. JAX is never imported in the server (its XLA setup reads the environment at
import), so a child imports it fresh, as a cold process would. ``SWEEPER_TEST_COLD=1`` starts
every process cold (``subprocess.Popen``), to compare.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import tempfile

COLD = os.environ.get("SWEEPER_TEST_COLD") == "1"
SERVER = "tests.sweeper.warm_server"


def _run(module: str, args: list[str], env: dict[str, str], cwd: str, out: str) -> None:
    """In the forked child: become ``python -m module args`` (``python module args`` for a path
    ending in ``.py``) in ``env`` and ``cwd``, its output to ``out``."""
    try:
        _become(module, args, env, cwd, out)
    finally:  # this process's CPU seconds and its children's, for ``children_cpu_seconds``
        import resource

        spent = sum(
            u.ru_utime + u.ru_stime
            for u in map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        )
        with open(out + ".cpu", "w") as f:
            f.write(repr(spent))


def _become(module: str, args: list[str], env: dict[str, str], cwd: str, out: str) -> None:
    import importlib.util
    import runpy

    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    fd = os.open(out, os.O_WRONLY | os.O_APPEND)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    sys.stdout = open(1, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
    sys.stderr = open(2, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
    sys.stdout.reconfigure(write_through=True)
    sys.stderr.reconfigure(write_through=True)
    if module.endswith(".py"):  # a script: ``python path args``
        sys.argv = [module, *args]
        sys.path.insert(0, os.path.dirname(os.path.abspath(module)))
        runpy.run_path(module, run_name="__main__")
        return
    spec = importlib.util.find_spec(module)
    sys.argv = [spec.origin if spec is not None else module, *args]
    sys.modules.pop(module, None)  # run as __main__ only, as ``python -m`` does
    runpy.run_module(module, run_name="__main__", alter_sys=True)


class WarmProcess:
    """What ``subprocess.Popen(..., stdout=PIPE, stderr=STDOUT, text=True)`` gives its callers
    (``pid``, ``poll``, ``wait``, ``communicate``, ``returncode``, signals), for a forked child."""

    def __init__(self, args: list[str], process: multiprocessing.process.BaseProcess, out: str):
        self.args, self._process, self._out = args, process, out
        self.pid = process.pid

    @property
    def returncode(self) -> int | None:
        return self._process.exitcode

    def poll(self) -> int | None:
        if self._process.exitcode is not None:
            self._count_cpu()
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        if self._process.exitcode is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0)
        self._count_cpu()
        return self._process.exitcode

    def _count_cpu(self) -> None:
        global _children_cpu
        try:
            with open(self._out + ".cpu") as f:
                _children_cpu += float(f.read())
            os.unlink(self._out + ".cpu")
        except (OSError, ValueError):
            pass  # counted already, or ended by a signal

    def communicate(self, timeout: float | None = None) -> tuple[str, None]:
        self.wait(timeout)
        with open(self._out, encoding="utf-8", errors="replace") as f:
            text = f.read()
        os.unlink(self._out)
        return text, None

    def send_signal(self, sig: int) -> None:
        if self._process.exitcode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(15)

    def kill(self) -> None:
        self.send_signal(9)


_context: multiprocessing.context.BaseContext | None = None
_children_cpu = 0.0


def children_cpu_seconds() -> float:
    """CPU seconds of the forked children waited for so far (theirs and their own children's),
    which ``resource.RUSAGE_CHILDREN`` of this process never sees (the server reaps them)."""
    return _children_cpu


def start(module: str, args: list[str], env: dict[str, str], cwd: str, cold: bool = COLD):
    """``python -m module args`` (``python module args`` for a path ending in ``.py``) with ``env``
    in ``cwd``: a ``WarmProcess`` forked from the warm server (a ``subprocess.Popen`` with
    ``SWEEPER_TEST_COLD=1`` or ``cold``)."""
    global _context
    if cold:
        command = [module] if module.endswith(".py") else ["-m", module]
        return subprocess.Popen(
            [sys.executable, *command, *args],
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
    if _context is None:
        _context = multiprocessing.get_context("forkserver")
        _context.set_forkserver_preload([SERVER])
    fd, out = tempfile.mkstemp(prefix="sweeper-test-out-", suffix=".txt")
    os.close(fd)
    process = _context.Process(target=_run, args=(module, list(args), dict(env), str(cwd), out))
    process.start()
    # not joined at this process's exit, as a Popen is not (a test may leave one running)
    multiprocessing.process._children.discard(process)  # type: ignore[attr-defined]
    return WarmProcess([module, *args], process, out)


def run(module: str, args: list[str], env: dict[str, str], cwd: str, timeout: float = 240):
    """``start`` and wait: (exit code, output)."""
    process = start(module, args, env, cwd)
    text, _ = process.communicate(timeout=timeout)
    return process.returncode, text
