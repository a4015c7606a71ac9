"""Whole compiled trainer programs on disk: a process meeting one compiled before trains at once.

JAX's persistent compilation cache (``agents.compile_cache``) saves XLA's compile, but a process
must still build the environment, trace and lower every program to look an entry up. This store
keeps one trainer's serialized executables (``jax.experimental.serialize_executable``) under a key
of everything that decides them: the caller's ``parts`` (static config, agents, compile level,
options) and this process's :func:`fingerprint` (the ``agents`` and ``studies`` source, library
versions, ``XLA_FLAGS``, JAX settings, devices); a stale entry is never loaded.

It lives in ``programs/`` inside the compilation cache's directory, is on exactly when that cache
is, and holds at most ``SWEEPER_PROGRAM_STORE_MB`` (least recently used first out). An unreadable
entry is a miss (and removed); a failed write is skipped. Processes that meet a program together
build it once (``building``): the others wait for it, then load it. Entries are this host's and this user's:
never load another's (``deserialize_and_load`` is unsafe on untrusted input). Importing it imports
no JAX (the CLI checks ``max_bytes`` first); its functions do.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import os
import pickle
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from studies.versions import version

if TYPE_CHECKING:
    from jax.stages import Compiled

FORMAT = 1
# the store's size on disk at most (oldest-used entries go first): a TPE sweep meets a new shape per
# trial, and each entry holds a trainer's executables (a few MB; tens for Brax)
MAX_BYTES_ENV_VAR = "SWEEPER_PROGRAM_STORE_MB"
DEFAULT_MAX_BYTES = 2 * 1024**3
# how long a process waits for another one building the same programs before it builds them too
WAIT_SECONDS = 900.0
# the packages whose code or version decides a trainer's programs
_SOURCE_PACKAGES = ("agents", "studies")
_LIBRARIES = ("jax", "jaxlib", "flax", "optax", "gymnax", "brax", "jumanji", "mujoco", "numpy")


@functools.lru_cache(maxsize=1)
def fingerprint() -> str:
    """What, besides a program's own key, decides its executable in this process (hex sha256)."""
    from agents import _xla  # noqa: F401  (the pinned XLA:CPU client, before any JAX work)

    # isort: split
    import jax

    h = hashlib.sha256(f"format {FORMAT}\n".encode())
    for package in _LIBRARIES:
        h.update(f"{package}={version(package) or '-'}\n".encode())
    h.update(f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}\n".encode())
    for name in (
        "jax_enable_x64",
        "jax_default_matmul_precision",
        "jax_default_prng_impl",
        "jax_threefry_partitionable",
    ):
        h.update(f"{name}={getattr(jax.config, name, None)}\n".encode())
    h.update(repr([(d.platform, d.device_kind, d.id) for d in jax.local_devices()]).encode())
    root = Path(__file__).resolve().parents[1]
    for package in _SOURCE_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


_local = threading.local()
_listening = threading.Lock()
_listener_added = False


def _on_event(event: str, **_: object) -> None:
    if event.endswith("/compilation_cache/cache_hits"):
        _local.hits = getattr(_local, "hits", 0) + 1


def cache_hits_here() -> int:
    """Programs this thread has loaded from JAX's persistent cache so far. An executable loaded
    from there must not be stored: on XLA:CPU it serializes without its compiled functions, and the
    entry would fail at its first call ("Function ... not found"); so ``agents.run`` stores a
    trainer only when building it loaded nothing from that cache (measured on jaxlib 0.10.2)."""
    global _listener_added
    with _listening:
        if not _listener_added:
            import jax

            jax.monitoring.register_event_listener(_on_event)
            _listener_added = True
    return getattr(_local, "hits", 0)


def key(*parts: object) -> str:
    """The store's key of the programs that ``parts`` (their reprs must be stable) decide here."""
    return hashlib.sha256((repr(parts) + fingerprint()).encode()).hexdigest()


def directory() -> Path | None:
    """``programs/`` under the compilation cache's directory; None when that cache is off."""
    from agents import compile_cache

    root = compile_cache.enabled_path()
    return None if not root else Path(root) / "programs"


@contextlib.contextmanager
def building(k: str, wait_seconds: float = WAIT_SECONDS) -> Iterator[None]:
    """Hold ``k``'s build lock (a ``flock`` on ``program-locks/<k>`` beside ``programs/``) while
    looking ``k`` up and building it: processes of one machine that meet a program together (a
    command's workers at their first job) build it once, the others wait and then load it. Held
    by a process that has not finished after ``wait_seconds``, or with no store, it is not held:
    the caller builds."""
    folder = directory()
    if folder is None:
        yield
        return
    locks = folder.parent / "program-locks"
    try:
        locks.mkdir(parents=True, exist_ok=True)
        fd = os.open(locks / k, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        yield
        return
    try:
        deadline = time.monotonic() + wait_seconds
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    break  # built elsewhere for too long: build here too
                time.sleep(0.1)
            except OSError:
                break  # a file system without locks: build here
        yield
    finally:
        os.close(fd)  # (the lock goes with it)


def load(k: str) -> list[Compiled] | None:
    """The compiled programs stored under ``k`` (``jax.stages.Compiled``, in the order saved), or
    None: no store, no entry, or an entry that cannot be loaded (then removed)."""
    folder = directory()
    path = None if folder is None else folder / f"{k}.pkl"
    if path is None or not path.is_file():
        return None
    from jax.experimental.serialize_executable import deserialize_and_load

    try:
        with open(path, "rb") as f:
            stored = pickle.load(f)
        programs = [
            deserialize_and_load(blob, in_tree, out_tree) for blob, in_tree, out_tree in stored
        ]
    except Exception:
        path.unlink(missing_ok=True)
        return None
    try:
        os.utime(path)  # used now: the last to be pruned
    except OSError:
        pass
    return programs


def max_bytes(env: Mapping[str, str] | None = None) -> int:
    """The store's size limit: ``SWEEPER_PROGRAM_STORE_MB`` (megabytes, 0 keeps nothing) or 2 GiB.
    ValueError names what is allowed."""
    text = (os.environ if env is None else env).get(MAX_BYTES_ENV_VAR, "").strip()
    if not text:
        return DEFAULT_MAX_BYTES
    try:
        mb = float(text)
    except ValueError:
        mb = -1.0
    if not mb >= 0 or mb == float("inf"):
        raise ValueError(
            f"{MAX_BYTES_ENV_VAR}={text!r} is not allowed; allowed: a number of megabytes >= 0"
        )
    return int(mb * 1024**2)


def prune(folder: Path, limit: int) -> None:
    """Remove the least recently used entries of ``folder`` until the rest fit ``limit`` bytes."""
    entries = []
    for path in folder.glob("*.pkl"):
        try:
            st = path.stat()
        except OSError:
            continue
        entries.append((st.st_mtime, st.st_size, path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries, key=lambda e: e[0]):
        if total <= limit:
            return
        path.unlink(missing_ok=True)
        total -= size


def save(k: str, programs: Sequence) -> bool:
    """Store ``programs`` under ``k`` (written whole, then renamed into place); False where there is
    no store or the programs or the disk refuse it (the caller has its programs either way)."""
    folder = directory()
    if folder is None:
        return False
    from jax.experimental.serialize_executable import serialize

    try:
        blob = pickle.dumps([serialize(p) for p in programs], protocol=pickle.HIGHEST_PROTOCOL)
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".pkl")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(blob)
            os.replace(tmp, folder / f"{k}.pkl")
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        prune(folder, max_bytes())
    except Exception:
        return False
    return (folder / f"{k}.pkl").exists()
