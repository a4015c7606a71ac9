"""The persistent compilation cache: where it lives. That a second process loads its programs (whole
from ``agents.program_store``, or from JAX's cache without it) is in tests/agents/test_program_store.py."""

import os

import pytest

from sweeper.execution import caches


def test_default_dir_is_per_host_under_the_xdg_cache():
    path = caches.compile_cache_dir({"XDG_CACHE_HOME": "/x/cache"})
    assert os.path.dirname(path) == "/x/cache/sweeper/xla"
    assert os.path.basename(path) == caches.host_tag()
    assert caches.compile_cache_dir({}).startswith(os.path.expanduser("~/.cache/sweeper/xla/"))


@pytest.mark.parametrize("value", ["off", "OFF", "0", "false", "none"])
def test_off_disables(value):
    assert caches.compile_cache_dir({"SWEEPER_COMPILE_CACHE": value}) is None


def test_explicit_dir_is_made_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert caches.compile_cache_dir({"SWEEPER_COMPILE_CACHE": "xla"}) == str(tmp_path / "xla")


def test_host_tag_depends_on_the_cpu_flags(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("processor: 0\nflags\t: fpu sse avx2\n")
    b.write_text("processor: 0\nflags\t: fpu sse\n")
    assert caches.host_tag(str(a)) != caches.host_tag(str(b))
    assert caches.host_tag(str(a)) == caches.host_tag(str(a))
    assert caches.host_tag(str(tmp_path / "missing"))  # no cpuinfo: still a tag
