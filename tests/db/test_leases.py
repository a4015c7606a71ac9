"""Workers and leases on SQLite and on a real PostgreSQL server: claims are exclusive, commits
check ownership, reclaims free only running leases, the clock is the server's."""

from __future__ import annotations

import threading
import time

import pytest

from db import LeaseStore, ResultsDB, StorageError


@pytest.fixture
def store(storage_url):
    with ResultsDB.open(storage_url) as rdb:
        yield rdb


def test_server_clock_and_heartbeat(store):
    leases = LeaseStore(store.engine)
    t0 = leases.now()
    assert abs(t0 - time.time()) < 60
    w = leases.register("host-a", 123, 456, "baseline --task hopper")
    row = leases.workers([w])[w]
    assert (row.host, row.pid, row.started, row.stopped) == ("host-a", 123, 456, False)
    time.sleep(0.05)
    leases.heartbeat(w)
    later = leases.workers([w])[w].heartbeat
    assert later > row.heartbeat and later <= leases.now()
    leases.stop(w)
    assert leases.workers([w])[w].stopped


def test_claims_are_exclusive_and_commit_checks_ownership(store, make_record):
    leases = LeaseStore(store.engine)
    a, b = (leases.register("h", i, None, "x") for i in (1, 2))
    assert leases.claim("s/baseline", "final", [1, 2, 3], a) == [1, 2, 3]
    assert leases.claim("s/baseline", "final", [2, 3, 4], b) == [4]
    rec = lambda seed: make_record(  # noqa: E731
        study_name="s/baseline", trial_number=None, phase="final", seed=seed
    )
    key = lambda *items: [("s/baseline", "final", i) for i in items]  # noqa: E731
    # b cannot store a's items; nothing is written
    assert not leases.commit(key(1, 4), b, [rec(1), rec(4)])
    assert store.count_runs() == 0
    assert leases.commit(key(1, 2), a, [rec(1), rec(2)])
    assert store.count_runs() == 2
    states = {(r.item, r.owner, r.state) for r in leases.leases("s/baseline", "final")}
    assert states == {(1, a, "done"), (2, a, "done"), (3, a, "running"), (4, b, "running")}
    # a dead owner's running leases are freed, its done ones never
    freed = leases.reclaim("s/baseline", "final", a)
    assert [r.item for r in freed] == [3]
    assert leases.claim("s/baseline", "final", [1, 2, 3], b) == [3]
    # a reclaimed lease no longer lets its old owner write
    assert not leases.commit(key(3), a, [rec(3)])
    # a take-over is all or nothing
    c = leases.register("h", 3, None, "x")
    assert not leases.transfer(key(3, 1), b, c) and leases.transfer(key(3, 4), b, c)
    assert [r.item for r in leases.release(key(3, 4), c)] == [3, 4]
    assert [r.item for r in leases.leases("s/baseline", "final")] == [1, 2]


def test_concurrent_claims_give_every_item_to_exactly_one_worker(store):
    leases = LeaseStore(store.engine)
    owners = [leases.register("h", i, None, "x") for i in range(4)]
    got: dict[str, list[int]] = {}
    barrier = threading.Barrier(len(owners))

    def worker(owner):
        barrier.wait()
        mine = []
        for start in range(0, 40, 5):
            mine += LeaseStore(store.engine).claim(
                "s/outer-lr", "grid", list(range(start, start + 5)), owner
            )
        got[owner] = mine

    threads = [threading.Thread(target=worker, args=(o,)) for o in owners]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    claimed = sorted(i for items in got.values() for i in items)
    assert claimed == list(range(40))


def test_adopt_done_and_trial_numbers(store):
    leases = LeaseStore(store.engine)
    assert leases.adopt_done("s/outer-lr", "grid", {0: 5, 1: 6}) == 2
    assert leases.adopt_done("s/outer-lr", "grid", {1: 6, 2: 9}) == 1
    w = leases.register("h", 1, None, "x")
    assert leases.claim("s/outer-lr", "grid", [0, 3], w) == [3]
    leases.set_trial_number("s/outer-lr", "grid", 3, w, 11)
    rows = {r.item: (r.state, r.trial_number) for r in leases.leases("s/outer-lr", "grid")}
    assert rows == {0: ("done", 5), 1: ("done", 6), 2: ("done", 9), 3: ("running", 11)}
    with pytest.raises(ValueError, match="allowed: trial, grid, final"):
        leases.leases("s/outer-lr", "points")


def test_done_hosts_counts_the_finished_work_of_each_host(store, make_record):
    """What the report's reproducibility card names as hardware: done leases per study, kind and
    host; running leases do not count, adopted work has no host."""
    leases = LeaseStore(store.engine)
    a, b = leases.register("node-a", 1, None, "x"), leases.register("node-b", 2, None, "x")
    assert leases.claim("s/baseline", "trial", [0, 1, 2], a) == [0, 1, 2]
    assert leases.claim("s/baseline", "final", [7, 8], b) == [7, 8]
    rec = lambda phase, seed, trial: make_record(  # noqa: E731
        study_name="s/baseline",
        trial_number=trial,
        phase=phase,
        seed=seed,
    )
    assert leases.commit(
        [("s/baseline", "trial", 0), ("s/baseline", "trial", 1)],
        a,
        [rec("sweep", 0, 0), rec("sweep", 1, 1)],
    )
    assert leases.commit([("s/baseline", "final", 7)], b, [rec("final", 7, None)])
    leases.adopt_done("s/outer-lr", "grid", {0: 3, 1: 4})
    assert leases.done_hosts() == [
        ("s/baseline", "final", "node-b", 1),
        ("s/baseline", "trial", "node-a", 2),
        ("s/outer-lr", "grid", None, 2),
    ]


def test_study_lock_serialises_sections(store):
    leases = LeaseStore(store.engine)
    inside, overlaps = [], []

    def section(i):
        with LeaseStore(store.engine).study_lock("s/baseline"):
            if inside:
                overlaps.append(i)
            inside.append(i)
            time.sleep(0.05)
            inside.remove(i)

    threads = [threading.Thread(target=section, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert overlaps == []
    with leases.study_lock("other"):  # another study's lock is independent
        pass


def test_unreachable_server_is_a_storage_error(postgres):
    url = postgres.create_database()
    with ResultsDB.open(url) as rdb:
        assert LeaseStore(rdb.engine).label.startswith("postgresql")
    with pytest.raises(StorageError, match="cannot open results database"):
        ResultsDB.open(url.replace(f":{postgres.port}/", ":1/"))
