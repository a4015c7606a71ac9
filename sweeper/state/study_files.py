"""The ``--config`` study file a command was started with, recorded with the studies it opens.

A command given ``--config FILE`` reads it once (``StudyFile.read``) and runs inside
``recording(file)``; every study it opens meanwhile (``studies.open_study``, under the study's
lock) records the file in its ``study_files`` attribute: path, SHA-256, keys and text. A resume
with the same content records nothing; one with another file (an edited target, say: the study's
own options are still checked as ever) records it beside the earlier ones, oldest first, so that
``sweeper status`` and the report show what was asked, and what was asked before.
"""

from __future__ import annotations

import contextlib
import hashlib
import tomllib
from collections.abc import Iterator, Mapping
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna

ATTR = "study_files"
"""The study attribute: a list of ``StudyFile.record()``, oldest first."""
MAX_BYTES = 64 * 1024
"""A study file larger than this is refused: a study records it whole."""


@dataclass(frozen=True)
class StudyFile:
    """A study file as read: ``path`` (absolute), its ``sha256``, its top-level ``keys`` and ``text``."""

    path: str
    sha256: str
    keys: tuple[str, ...]
    text: str

    @classmethod
    def of(cls, path: Path, text: str) -> StudyFile:
        """The file at ``path`` holding ``text`` (TOML, already checked by the caller)."""
        keys = tuple(sorted(tomllib.loads(text)))
        digest = hashlib.sha256(text.encode()).hexdigest()
        return cls(str(path.resolve()), digest, keys, text)

    def record(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "sha256": self.sha256,
            "keys": list(self.keys),
            "text": self.text,
        }

    def summary(self) -> str:
        """One line: the path, the digest's first 12 digits and the keys."""
        return f"{self.path} (sha256 {self.sha256[:12]}; keys: {', '.join(self.keys) or 'none'})"


def recorded(attrs: Mapping[str, Any]) -> tuple[StudyFile, ...]:
    """The study files a study's ``user_attrs`` record, oldest first (a damaged entry left out)."""
    out = []
    for r in attrs.get(ATTR) or []:
        try:
            out.append(
                StudyFile(
                    str(r["path"]), str(r["sha256"]), tuple(map(str, r["keys"])), str(r["text"])
                )
            )
        except (KeyError, TypeError, ValueError):
            continue
    return tuple(out)


_CURRENT: ContextVar[StudyFile | None] = ContextVar("study_file", default=None)


@contextlib.contextmanager
def recording(file: StudyFile | None) -> Iterator[None]:
    """Studies opened inside record ``file`` (None: nothing)."""
    token = _CURRENT.set(file)
    try:
        yield
    finally:
        _CURRENT.reset(token)


def record(study: optuna.Study) -> None:
    """Record the current study file in ``study`` unless it holds one of the same content."""
    file = _CURRENT.get()
    if file is None:
        return
    stored = study.user_attrs.get(ATTR)
    stored = stored if isinstance(stored, list) else []
    if any(isinstance(r, dict) and r.get("sha256") == file.sha256 for r in stored):
        return
    study.set_user_attr(ATTR, [*stored, file.record()])
