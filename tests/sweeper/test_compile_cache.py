"""The persistent compilation cache: where it lives, and that a second process loads from it."""

import json
import os
import subprocess
import sys

import pytest

from sweeper import runner

_TRAIN_TWICE = r"""
import json, sys
import jax
hits = []
jax.monitoring.register_event_listener(lambda event, **kw: hits.append(event) if event.endswith("cache_hits") else None)
from sweeper import runner
from sweeper.config import resolve
sets = ["num_envs=4", "rollout_length=8", "num_epochs=1", "num_minibatches=2", "num_layers=1", "hidden_size=8"]
cfg = resolve("cartpole", "baseline", "smoke", sets)
res = runner.train([cfg, cfg], [0, 1])
print(json.dumps({"hits": len(hits), "returns": [a.final_return for a in res.agents]}))
"""


def test_default_dir_is_per_host_under_the_xdg_cache():
    path = runner.compile_cache_dir({"XDG_CACHE_HOME": "/x/cache"})
    assert os.path.dirname(path) == "/x/cache/sweeper/xla"
    assert os.path.basename(path) == runner.host_tag()
    assert runner.compile_cache_dir({}).startswith(os.path.expanduser("~/.cache/sweeper/xla/"))


@pytest.mark.parametrize("value", ["off", "OFF", "0", "false", "none"])
def test_off_disables(value):
    assert runner.compile_cache_dir({"SWEEPER_COMPILE_CACHE": value}) is None


def test_explicit_dir_is_made_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert runner.compile_cache_dir({"SWEEPER_COMPILE_CACHE": "xla"}) == str(tmp_path / "xla")


def test_host_tag_depends_on_the_cpu_flags(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("processor: 0\nflags\t: fpu sse avx2\n")
    b.write_text("processor: 0\nflags\t: fpu sse\n")
    assert runner.host_tag(str(a)) != runner.host_tag(str(b))
    assert runner.host_tag(str(a)) == runner.host_tag(str(a))
    assert runner.host_tag(str(tmp_path / "missing"))  # no cpuinfo: still a tag


def test_second_process_loads_the_programs_from_the_cache(tmp_path):
    """First run writes entries and hits nothing; the second hits the cache and trains the same."""
    env = {**os.environ, "SWEEPER_COMPILE_CACHE": str(tmp_path / "xla")}

    def run() -> dict:
        out = subprocess.run([sys.executable, "-c", _TRAIN_TWICE], env=env, capture_output=True,
                             text=True, timeout=600, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first = run()
    assert first["hits"] == 0
    assert os.listdir(tmp_path / "xla")
    second = run()
    assert second["hits"] > 0
    assert second["returns"] == first["returns"]
