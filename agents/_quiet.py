"""Silence the known third-party noise of importing Brax and building its systems, narrowly.

Three messages reach every command that touches Brax, none of them ours and none actionable:

- ``mujoco.mjx`` prints "Failed to import warp: ..." and "Failed to import mujoco_warp: ..." on
  stdout when the optional NVIDIA Warp backend is absent (we never use it);
- Brax warns (UserWarning) that its "System, piplines and environments are not actively being
  maintained" on every MJCF load;
- MuJoCo's C compiler writes "WARNING: compiler attribute 'settotalmass' is deprecated ..." to
  the process's stderr when Brax loads half_cheetah.xml.

``python_stdout()`` and ``native_output()`` drop exactly those lines and pass every other line
through, so our own warnings and errors, and any new third-party message, still show.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import tempfile
import warnings
from collections.abc import Iterator

_NOISE = re.compile(
    r"^(Failed to import (mujoco_)?warp: .*"
    r"|WARNING: compiler attribute 'settotalmass' is deprecated.*"
    r"|\s*)$"
)

warnings.filterwarnings(
    "ignore",
    message=r"Brax System, piplines and environments are not actively",
    category=UserWarning,
)
warnings.filterwarnings(
    "ignore", message=r"JAXopt is no longer maintained", category=DeprecationWarning
)


def _pass_through(text: str, stream) -> None:
    kept = [line for line in text.splitlines() if not _NOISE.match(line)]
    if kept:
        stream.write("\n".join(kept) + "\n")
        stream.flush()


@contextlib.contextmanager
def python_stdout() -> Iterator[None]:
    """Python-level prints inside the block lose the known noise lines; others are re-printed."""
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            yield
    finally:
        _pass_through(buf.getvalue(), sys.stdout)


@contextlib.contextmanager
def _native(stream) -> Iterator[None]:
    try:
        fd = stream.fileno()
    except (
        AttributeError,
        OSError,
        ValueError,
    ):  # no real file behind it (captured): nothing to filter
        yield
        return
    stream.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield
        finally:
            stream.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            _pass_through(tmp.read().decode("utf-8", "replace"), stream)


@contextlib.contextmanager
def native_output() -> Iterator[None]:
    """Like ``python_stdout`` for C code writing to file descriptors 1 and 2 (MuJoCo's compiler)."""
    with _native(sys.stdout), _native(sys.stderr):
        yield
