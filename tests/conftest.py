"""Test-wide settings.

The tests are about plumbing and small learning problems, where XLA's compile time dominates:
compile at the lowest backend optimisation level (about 2x faster to compile, e.g. 86 s -> 38 s
for a Brax smoke run here). This must be set before JAX creates its CPU client.

The persistent compilation cache is off, so every test compiles what it runs and leaves nothing
in the user's cache; ``tests/sweeper/test_compile_cache.py`` turns it on in subprocesses.
"""

import os

_FAST_COMPILE = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FAST_COMPILE).strip()
os.environ["SWEEPER_COMPILE_CACHE"] = "off"


def pytest_collection_modifyitems(config, items):
    """Start the slowest tests (Brax smoke runs, which compile physics) first, so the two xdist
    workers finish together instead of one of them ending on a long tail."""
    slow = ("[humanoidstandup]", "[halfcheetah]", "[humanoid]", "[hopper]", "[ant]", "[walker2d]")
    long_modules = ("test_workers.py", "test_sharding.py")  # real training in several processes

    def first(item) -> int:
        if item.nodeid.endswith(slow) and "test_tasks_smoke" in item.nodeid:
            return 0
        return 1 if item.nodeid.split("::")[0].endswith(long_modules) else 2

    items.sort(key=first)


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
