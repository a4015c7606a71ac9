"""How a process's XLA:CPU client uses the cores (agents._xla): one device per core by default."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents._xla import cpu_devices

REPO = Path(__file__).resolve().parents[2]


def test_auto_is_one_device_per_core_unless_placed_on_a_core():
    assert cpu_devices({}, cores=8) == 8
    assert cpu_devices({"SWEEPER_XLA_CPU_DEVICES": "auto"}, cores=2) == 2
    assert cpu_devices({"SWEEPER_XLA_CPU_CORE": "1"}, cores=8) == 1  # a sweep worker on its core
    assert cpu_devices({"SWEEPER_XLA_CPU_DEVICES": "3"}, cores=8) == 3
    assert cpu_devices({"SWEEPER_XLA_CPU_DEVICES": "1"}, cores=8) == 1


def test_an_explicit_xla_flag_wins():
    env = {
        "XLA_FLAGS": "--foo --xla_force_host_platform_device_count=5",
        "SWEEPER_XLA_CPU_DEVICES": "2",
    }
    assert cpu_devices(env, cores=8) == 5


@pytest.mark.parametrize("bad", ["0", "-1", "many", "1.5"])
def test_bad_values_name_what_is_allowed(bad):
    with pytest.raises(ValueError, match="allowed: auto or a positive integer"):
        cpu_devices({"SWEEPER_XLA_CPU_DEVICES": bad}, cores=2)


def _probe(env_updates: dict[str, str]) -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("SWEEPER_XLA_CPU_DEVICES", "SWEEPER_XLA_CPU_CORE")
    }
    env.update(env_updates, PYTHONPATH=str(REPO))
    code = (
        "import json, os, agents.run, jax; "
        "print(json.dumps({'devices': jax.local_device_count(), 'cores': len(os.sched_getaffinity(0))}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.integration
def test_a_process_gets_a_device_per_core_and_a_pinned_one_on_request():
    auto = _probe({})
    assert auto["devices"] == auto["cores"] == len(os.sched_getaffinity(0))
    assert _probe({"SWEEPER_XLA_CPU_DEVICES": "1"})["devices"] == 1
