"""Test-wide settings.

The tests are about plumbing and small learning problems, where XLA's compile time dominates:
compile at the lowest backend optimisation level (about 2x faster to compile, e.g. 86 s -> 38 s
for a Brax smoke run here), and without XLA:CPU's MLIR fusion emitters (a further 37-39% of the
compile's CPU time: freeway's tiny trainer 18.0 -> 11.3 s, hopper's 46.5 -> 28.3 s; they train
14% slower at the default level, which is why the platform keeps them). This must be set before
JAX creates its CPU client.

The persistent compilation cache of the session is a temporary directory that every test process
shares (the xdist workers and the sweeper processes the tests start inherit it) and that is removed
at the end: a program that several tests compile (the tiny cartpole configurations, above all) is
compiled once per session, and nothing is left in the user's cache.
``tests/sweeper/execution/test_caches.py`` checks the cache itself, with a directory of its own.

Each test process (and every sweeper process a test starts) runs XLA:CPU on one pinned core
(``SWEEPER_XLA_CPU_DEVICES=1``): the xdist workers already take one core each. Programs compile at
the level of the flags above (``SWEEPER_COMPILE_LEVEL=default``), never as the user's cached
calibration would choose.
"""

import os
import tempfile

_FAST_COMPILE = (
    "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
    " --xla_cpu_use_fusion_emitters=false"
)
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE).strip()
os.environ.setdefault("SWEEPER_XLA_CPU_DEVICES", "1")
os.environ.setdefault(
    "SWEEPER_COMPILE_LEVEL", "default"
)  # not chosen from the user's calibration (sweeper.execution.levels)
_CACHE_OWNER = "SWEEPER_TEST_CACHE_OWNER"
if not os.environ.get(_CACHE_OWNER):  # the controlling process: make the session's cache
    os.environ["SWEEPER_COMPILE_CACHE"] = tempfile.mkdtemp(prefix="sweeper-test-xla-")
    os.environ[_CACHE_OWNER] = str(os.getpid())


def pytest_unconfigure(config):
    """The controlling process removes the session's compilation cache."""
    if os.environ.get(_CACHE_OWNER) == str(os.getpid()):
        import shutil

        shutil.rmtree(os.environ.get("SWEEPER_COMPILE_CACHE", ""), ignore_errors=True)


def pytest_addoption(parser):
    parser.addoption(
        "--fast",
        action="store_true",
        help="the fast tier (make test-fast): unit tests only, no slow or integration test; "
        "a selected test that starts a process fails",
    )
    parser.addoption(
        "--record-durations",
        action="store_true",
        help="write the run's test durations into tests/durations.txt (the order of make test)",
    )


def pytest_configure(config):
    if config.getoption("--record-durations"):
        from tests import schedule

        config.pluginmanager.register(schedule.Recorder(), "record-durations")
        config.pluginmanager.register(schedule.CpuMeter(), "cpu-meter")
    config.addinivalue_line(
        "markers",
        "integration: starts processes (sweeper commands, PostgreSQL, Slurm, a browser) or runs "
        "whole commands; not in the fast tier",
    )


def _integration(item) -> bool:
    """Whether ``item`` is outside the fast tier: marked slow or integration, on PostgreSQL, or
    using one of its module's ``WHOLE_RUN_FIXTURES``."""
    if item.get_closest_marker("slow") or item.get_closest_marker("integration"):
        return True
    whole_runs = set(getattr(getattr(item, "module", None), "WHOLE_RUN_FIXTURES", ()))
    if whole_runs & set(getattr(item, "fixturenames", ())):
        return True  # a module fixture that runs a whole pipeline or report first
    callspec = getattr(item, "callspec", None)
    params = callspec.params.values() if callspec is not None else ()
    on_postgres = any(isinstance(value, str) and value == "postgresql" for value in params)
    return on_postgres or "postgres" in getattr(item, "fixturenames", ())


def pytest_collection_modifyitems(config, items):
    """In the fast tier, keep only unit tests. Then group the tests of shared module fixtures and
    start the longest work units first (``tests/schedule.py``), so that the xdist workers finish
    together instead of one of them ending on a long tail."""
    from tests import schedule

    if config.getoption("--fast"):
        keep = [item for item in items if not _integration(item)]
        config.hook.pytest_deselected(items=[item for item in items if _integration(item)])
        items[:] = keep
    schedule.group_shared(items)
    schedule.order(items, schedule.Durations.read())


import shutil  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def postgres():
    """A real PostgreSQL server of this test process (``tests/postgres.py``)."""
    from tests.postgres import start_server

    server = start_server()
    yield server
    server.stop()
    shutil.rmtree(server.data, ignore_errors=True)


@pytest.fixture(params=["sqlite", "postgresql"])
def storage_url(request, tmp_path):
    """A new, empty storage: an SQLite file, then a fresh database on the PostgreSQL server."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'sweeps.db'}"
    return request.getfixturevalue("postgres").create_database()


class _StartedAProcess(RuntimeError):
    pass


@pytest.fixture(autouse=True)
def _fast_tier_starts_no_process(request, monkeypatch):
    """In the fast tier a test that starts a process fails, naming the marker it needs."""
    if not request.config.getoption("--fast"):
        return
    import multiprocessing.process
    import subprocess

    def refuse(*args, **kwargs):
        raise _StartedAProcess(
            f"{request.node.nodeid} starts a process: mark it @pytest.mark.integration"
        )

    monkeypatch.setattr(subprocess.Popen, "_execute_child", refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)
