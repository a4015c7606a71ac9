"""A file made by a refused command is removed (``storage.discard_unused``), never one that holds a
study or that another command holds, and a command whose file was removed under it stops."""

from __future__ import annotations

import fcntl
import os

import optuna
import pytest

from sweeper.errors import UsageError
from sweeper.state.leases import sqlite_file_lock
from sweeper.state.storage import discard_unused, new_sqlite_file, open_storage


def test_a_new_file_is_named_and_an_existing_one_is_not(tmp_path):
    url = f"sqlite:///{tmp_path / 'new.db'}"
    assert new_sqlite_file(url) == tmp_path / "new.db"
    with open_storage(url):
        pass
    assert new_sqlite_file(url) is None
    assert new_sqlite_file("sqlite:///:memory:") is None
    assert new_sqlite_file("postgresql://u@localhost/x") is None


def test_an_empty_storage_file_is_removed_with_the_files_beside_it(tmp_path):
    path = tmp_path / "s.db"
    with open_storage(f"sqlite:///{path}"):
        pass
    (tmp_path / "s.db.lock").write_text("123")
    assert discard_unused(path)
    assert list(tmp_path.iterdir()) == []


def test_a_file_holding_a_study_is_kept(tmp_path):
    path = tmp_path / "s.db"
    with open_storage(f"sqlite:///{path}") as st:
        optuna.create_study(study_name="mine", storage=st.optuna)
    assert not discard_unused(path) and path.exists()


def test_a_file_another_command_holds_is_kept(tmp_path):
    path = tmp_path / "s.db"
    with open_storage(f"sqlite:///{path}"):
        pass
    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # as sqlite_file_lock holds it for a running command
        assert not discard_unused(path) and path.exists()
    finally:
        os.close(fd)


def test_a_command_whose_file_was_removed_under_it_stops_at_the_lock(tmp_path):
    path = tmp_path / "s.db"
    url = f"sqlite:///{path}"
    with open_storage(url) as st:
        assert discard_unused(path)  # a refused command's clean-up, between open and lock
        with pytest.raises(UsageError, match="was removed while this command started"):
            with sqlite_file_lock(st.url, st.inode):
                pass
    with open_storage(url) as st, sqlite_file_lock(st.url, st.inode):
        pass  # run again: a new file, and it goes on
