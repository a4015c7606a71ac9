"""The order and grouping of ``make test``'s xdist work units, so that two cores finish together.

xdist (``--dist loadgroup``) hands each worker one unit at a time: a test, or every test of an
``xdist_group``. Units start longest first (``order``), as estimated from ``tests/durations.txt``
(a test it does not name counts as ``UNKNOWN_SECONDS``), so that no long unit is left for the end.
The Makefile passes ``--no-loadscope-reorder``: xdist would otherwise start the groups with the
most tests first, whatever their length. Tests that use a module's ``WHOLE_RUN_FIXTURES`` (a
module fixture that runs a whole pipeline or report) are grouped per module (``group_shared``), so
that fixture runs once instead of once per worker. ``pytest --record-durations`` (any -n) rewrites
the durations file from the run, in CPU seconds per test (its own and its waited-for children's),
which unlike wall seconds do not depend on how many workers shared the cores. The file on record
keeps an older wall-time order: ordered by CPU seconds a fresh-clone run was slower (tests that
wait more than they compute started late; benchmarks/README.md).
"""

from __future__ import annotations

import resource
from dataclasses import dataclass
from pathlib import Path

import pytest

DURATIONS = Path(__file__).with_name("durations.txt")
UNKNOWN_SECONDS = 1.0
RECORD_AT_LEAST = 2.0  # seconds: shorter tests are left out of the file (they count as unknown)


@dataclass(frozen=True)
class Durations:
    """CPU seconds per test node id (setup, call and teardown together), from a previous run."""

    seconds: dict[str, float]

    @staticmethod
    def read(path: Path = DURATIONS) -> Durations:
        if not path.exists():
            return Durations({})
        rows = (line.split("\t") for line in path.read_text().splitlines() if line.strip())
        return Durations({nodeid: float(s) for s, nodeid in rows})

    def of(self, nodeid: str) -> float:
        return self.seconds.get(nodeid, UNKNOWN_SECONDS)


def group_of(item: pytest.Item) -> str | None:
    """The item's xdist group name, as xdist joins several of them."""
    names = {
        str(m.args[0] if m.args else m.kwargs.get("name", "default"))
        for m in item.iter_markers("xdist_group")
    }
    return "_".join(sorted(names)) if names else None


def group_shared(items: list[pytest.Item]) -> None:
    """Put every test that uses one of its module's ``WHOLE_RUN_FIXTURES`` and has no group of
    its own into one group per module: the module fixture is built by one worker, once."""
    for item in items:
        module = getattr(item, "module", None)
        shared = set(getattr(module, "WHOLE_RUN_FIXTURES", ()))
        if shared & set(getattr(item, "fixturenames", ())) and group_of(item) is None:
            item.add_marker(pytest.mark.xdist_group(f"shared-fixtures:{module.__name__}"))


def order(items: list[pytest.Item], durations: Durations) -> None:
    """Sort ``items`` so that work units come longest first, each unit's tests together and in
    their collection order."""
    unit_of = [group_of(item) or item.nodeid for item in items]
    total: dict[str, float] = {}
    first: dict[str, int] = {}
    for i, (item, unit) in enumerate(zip(items, unit_of)):
        total[unit] = total.get(unit, 0.0) + durations.of(item.nodeid)
        first.setdefault(unit, i)
    keyed = sorted(range(len(items)), key=lambda i: (-total[unit_of[i]], first[unit_of[i]], i))
    items[:] = [items[i] for i in keyed]


CPU_SECONDS = "cpu_seconds"
"""The user property a test's CPU seconds travel in, from the worker to the controlling process."""


def cpu_seconds() -> float:
    """CPU seconds of this process (all threads) and of its children that were waited for, those
    forked from the warm server (``tests/sweeper/warm.py``) included."""
    from tests.sweeper import warm

    own, children = (
        resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    )
    return (
        own.ru_utime
        + own.ru_stime
        + children.ru_utime
        + children.ru_stime
        + warm.children_cpu_seconds()
    )


class CpuMeter:
    """In the process that runs the tests: each test's CPU seconds (setup to teardown, the
    processes it started and waited for included) into its teardown report. CPU time, unlike
    wall time, does not grow when the xdist workers share the cores."""

    def __init__(self) -> None:
        self.start: dict[str, float] = {}

    def pytest_runtest_setup(self, item: pytest.Item) -> None:
        self.start[item.nodeid] = cpu_seconds()

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_teardown(self, item: pytest.Item):
        yield
        spent = cpu_seconds() - self.start.pop(item.nodeid, cpu_seconds())
        item.user_properties.append((CPU_SECONDS, spent))


class Recorder:
    """Sums each test's CPU seconds (``CpuMeter``; wall seconds where a report has none); writes
    those of at least ``RECORD_AT_LEAST`` into the durations file, in place of what it said of the
    tests that ran."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.wall: dict[str, float] = {}

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        self.wall[report.nodeid] = self.wall.get(report.nodeid, 0.0) + report.duration
        cpu = [v for k, v in report.user_properties if k == CPU_SECONDS]
        if cpu:
            self.seconds[report.nodeid] = float(cpu[-1])
        else:
            self.seconds.setdefault(report.nodeid, self.wall[report.nodeid])

    def pytest_sessionfinish(self, session: pytest.Session) -> None:
        if hasattr(session.config, "workerinput"):
            return  # an xdist worker: the controlling process writes the file
        # the tests this run did not run keep their previous figures
        seconds = {k: v for k, v in Durations.read().seconds.items() if k not in self.seconds}
        seconds.update(self.seconds)
        rows = sorted(seconds.items(), key=lambda kv: (-kv[1], kv[0]))
        DURATIONS.write_text(
            "".join(f"{s:.1f}\t{nodeid}\n" for nodeid, s in rows if s >= RECORD_AT_LEAST)
        )
