"""Preloaded by the warm server of ``tests/sweeper/warm.py``: what a sweeper command imports, so
that each forked child starts with it. The server's own output goes nowhere (a child's goes to its
file): the CLI's consoles, made at import, see no terminal, as a child's pipe would not."""

import os

_null = os.open(os.devnull, os.O_RDWR)
for _fd in (0, 1, 2):
    os.dup2(_null, _fd)
os.close(_null)

import alembic.migration  # noqa: E402,F401  (optuna's RDB storage, at every open)
import optuna.storages  # noqa: E402,F401
import pandas  # noqa: E402,F401
import sqlalchemy.dialects.postgresql  # noqa: E402
import sqlalchemy.dialects.sqlite  # noqa: E402,F401

import sweeper.commands.app  # noqa: E402
import sweeper.commands.sweep  # noqa: E402
import sweeper.execution.pool  # noqa: E402
import sweeper.stages.protocol  # noqa: E402,F401
