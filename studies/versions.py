"""Installed library versions, read from distribution metadata (nothing is imported).

One helper for every place that records or keys on them: compiled programs
(``agents.program_store``), this host's calibrations (``sweeper.execution.calibrations``) and the
report's reproducibility card (``analysis.card``).
"""

from __future__ import annotations

import platform
from collections.abc import Iterable
from importlib import metadata


def version(package: str) -> str | None:
    """The installed version of ``package`` ('python': this interpreter's), None where it is not
    installed."""
    if package == "python":
        return platform.python_version()
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def versions(packages: Iterable[str]) -> dict[str, str | None]:
    return {p: version(p) for p in packages}


def signature(packages: Iterable[str]) -> str:
    """``name=version,...`` ('-' for a package not installed): a key that changes with any of them."""
    return ",".join(f"{p}={version(p) or '-'}" for p in packages)
