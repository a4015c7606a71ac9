"""The types and bounds of the commands' counts, seeds and switches, checked at the boundary: the
CLI's options and the Python API's arguments alike, before a storage is opened or anything is
trained, so that a refused command leaves the storage as it found it.

Each check returns the value as the stages use it (an ``int``, a ``bool``, a ``str``) or raises
:class:`~sweeper.errors.UsageError` with one line naming the option (the CLI's name, also for the
API's keyword), the value and what is allowed. A ``bool`` is never a count; an integral NumPy
value is an integer. Bounds: ``MAX_TRIALS`` (``--trials``, ``--freeze-at``, ``--max-failures``),
1..1,000,000, as TPE reads a study's trials whole at every ask; ``MAX_SEEDS`` (agents per method),
1..100,000, each final seed being a lease row, an agent row and its final evaluation; ``MAX_SEED``
(``--seed``), 0..2^32 - 1, what NumPy's and Optuna's seeded samplers take.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

from sweeper.errors import UsageError

MAX_TRIALS = 1_000_000
MAX_SEEDS = 100_000
MAX_SEED = 2**32 - 1


def _shown(value: Any) -> str:
    """A value as a message shows it: an integer plainly, anything else as Python writes it."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return str(int(value))
    return repr(value)


def integer(value: Any, flag: str, low: int, high: int, what: str = "") -> int:
    """``value`` as an int in ``low..high``; UsageError (one line) for anything else, a bool, a
    float and a numeric string included."""
    if (
        not isinstance(value, numbers.Integral)
        or isinstance(value, bool)
        or not low <= int(value) <= high
    ):
        raise UsageError(
            f"{flag} {_shown(value)} is not allowed; allowed: {low:,}..{high:,} (an integer{what})"
        )
    return int(value)


def count(value: Any, flag: str, high: int, what: str = "") -> int:
    """A positive count: an int in 1..``high``."""
    return integer(value, flag, 1, high, what)


def trials(value: Any, flag: str = "--trials") -> int:
    """A study's target (``--trials``) or a choice among its first trials (``final --trials``,
    ``--freeze-at``): 1..MAX_TRIALS."""
    return count(value, flag, MAX_TRIALS)


def optional_trials(value: Any, flag: str) -> int | None:
    return None if value is None else trials(value, flag)


def seeds(value: Any, flag: str = "--seeds") -> int:
    """Agents per method: 1..MAX_SEEDS."""
    return count(value, flag, MAX_SEEDS, ", agents per method")


def seed(value: Any, flag: str = "--seed") -> int:
    """A seed of the samplers and agents: 0..MAX_SEED."""
    return integer(value, flag, 0, MAX_SEED)


def optional_seed(value: Any, flag: str = "--seed") -> int | None:
    return None if value is None else seed(value, flag)


def switch(value: Any, flag: str) -> bool:
    """A flag: True or False (a string such as 'no' is refused, not taken as true)."""
    if not isinstance(value, bool):
        raise UsageError(f"{flag} {_shown(value)} is not allowed; allowed: True or False")
    return value


def optional_switch(value: Any, flag: str) -> bool | None:
    return None if value is None else switch(value, flag)


def text(value: Any, flag: str, allowed: str = "a name") -> str:
    """A name or a word: a ``str``."""
    if not isinstance(value, str):
        raise UsageError(f"{flag} {_shown(value)} is not allowed; allowed: {allowed} (a string)")
    return value


def optional_text(value: Any, flag: str, allowed: str) -> str | None:
    return None if value is None else text(value, flag, allowed)


def texts(value: Any, flag: str, allowed: str) -> tuple[str, ...]:
    """A repeatable option: one string, or a list or tuple of strings."""
    if isinstance(value, str):
        return (value,)
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        raise UsageError(f"{flag} {_shown(value)} is not allowed; allowed: {allowed}")
    return tuple(value)


def storage(value: Any) -> str | None:
    """``--storage``: a URL (or an SQLite path) as a string, or None for the default."""
    return optional_text(
        value,
        "--storage",
        "a storage URL such as sqlite:///PATH or postgresql://USER@HOST/DB, "
        "or None for the default",
    )


def choice(value: Any, flag: str, allowed: Sequence[str]) -> str:
    """One of ``allowed``."""
    if not isinstance(value, str) or value not in allowed:
        raise UsageError(f"{flag} {_shown(value)} is not allowed; allowed: {' | '.join(allowed)}")
    return value
