"""A real single-node Slurm cluster for the tests: slurmctld and slurmd of the machine's
``slurm-wlm`` (Debian), with munge, started in seconds from a minimal ``slurm.conf`` in a
temporary directory (``SLURM_CONF`` points every Slurm command at it; nothing in /etc changes).

One node (this host, all its CPUs), ``select/cons_tres``, ``proctrack/linuxproc``, ``task/none``,
one partition with ``OverSubscribe=FORCE:4`` so an array of CPU jobs runs at once on 2 cores.
Where the binaries are missing or not run as root, the tests that need it are skipped, except
under CI (``CI`` set), where they fail: ``.ci/run`` installs and starts what they need.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tests.unavailable import unavailable

DAEMONS = ("slurmctld", "slurmd", "munged")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _find(name: str) -> str | None:
    return shutil.which(name) or next(
        (p for p in (f"/usr/sbin/{name}", f"/usr/bin/{name}") if os.path.exists(p)), None
    )


@dataclass
class SlurmCluster:
    root: Path
    conf: Path

    @property
    def env(self) -> dict[str, str]:
        return {**os.environ, "SLURM_CONF": str(self.conf)}

    def run(self, *args: str, check: bool = True, **kw) -> subprocess.CompletedProcess:
        return subprocess.run(
            list(args),
            env=kw.pop("env", self.env),
            capture_output=True,
            text=True,
            check=check,
            **kw,
        )

    def sbatch(self, *args: str, cwd: str | Path, env: dict[str, str] | None = None) -> int:
        out = self.run(
            "sbatch", "--parsable", *args, cwd=cwd, env={**self.env, **(env or {})}
        ).stdout
        return int(out.strip().split(";")[0])

    def states(self, job: int) -> dict[str, str]:
        """{job id or array element (``123_0``): state} from squeue, then sacct-free ``scontrol``."""
        out = self.run("scontrol", "-o", "show", "job", str(job), check=False).stdout
        states = {}
        for line in out.splitlines():
            fields = dict(f.split("=", 1) for f in line.split() if "=" in f)
            key = (
                f"{fields['ArrayJobId']}_{fields['ArrayTaskId']}"
                if fields.get("ArrayTaskId")
                else fields.get("JobId")
            )
            states[key] = fields.get("JobState", "?")
        return states

    def wait_done(self, job: int, timeout: float) -> dict[str, str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            states = self.states(job)
            if states and all(
                s in ("COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY")
                for s in states.values()
            ):
                return states
            time.sleep(1)
        raise AssertionError(f"job {job} not done after {timeout} s: {self.states(job)}")

    def stop(self) -> None:
        for pidfile in ("slurmctld.pid", "slurmd.pid"):
            path = self.root / pidfile
            if path.exists():
                try:
                    os.kill(int(path.read_text().strip()), 15)
                except (ProcessLookupError, ValueError):
                    pass


def _config(root: Path) -> str:
    host = socket.gethostname().split(".")[0]
    return (
        "\n".join(
            [
                "ClusterName=sweepertest",
                f"SlurmctldHost={host}",
                "SlurmUser=root",
                "SlurmdUser=root",
                "AuthType=auth/munge",
                f"StateSaveLocation={root}/state",
                f"SlurmdSpoolDir={root}/spool",
                f"SlurmctldPidFile={root}/slurmctld.pid",
                f"SlurmdPidFile={root}/slurmd.pid",
                f"SlurmctldLogFile={root}/slurmctld.log",
                f"SlurmdLogFile={root}/slurmd.log",
                f"SlurmctldPort={_free_port()}",
                f"SlurmdPort={_free_port()}",
                "SelectType=select/cons_tres",
                "SelectTypeParameters=CR_Core",
                "ProctrackType=proctrack/linuxproc",
                "TaskPlugin=task/none",
                "JobAcctGatherType=jobacct_gather/none",
                "MpiDefault=none",
                "ReturnToService=2",
                "SchedulerType=sched/backfill",
                "SchedulerParameters=bf_interval=1",
                "KillWait=10",
                "MinJobAge=600",
                "AuthInfo=cred_expire=5",  # a requeued job may start again after 5 s (the default waits 120 s)
                f"NodeName={host} CPUs={os.cpu_count()} State=UNKNOWN",
                "PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP OverSubscribe=FORCE:4",
            ]
        )
        + "\n"
    )


def _start_munge() -> None:
    if subprocess.run(["pgrep", "-x", "munged"], capture_output=True).returncode == 0:
        return
    os.makedirs("/run/munge", exist_ok=True)
    shutil.chown("/run/munge", "munge", "munge")
    subprocess.run(
        ["runuser", "-u", "munge", "--", _find("munged")], check=True, capture_output=True
    )


def start_cluster() -> SlurmCluster:
    """Start munge (if not running), slurmctld and slurmd; wait until the node is idle."""
    missing = [d for d in DAEMONS if _find(d) is None] + [
        c for c in ("sbatch", "scontrol", "sinfo") if not shutil.which(c)
    ]
    if missing:
        unavailable(
            f"Slurm not installed ({', '.join(missing)} missing; apt-get install slurm-wlm; .ci/run installs it)"
        )
    if os.geteuid() != 0:
        unavailable("the test cluster's daemons run as root (SlurmdUser=root)")
    root = Path(tempfile.mkdtemp(prefix="sweeper-slurm-"))
    for d in ("state", "spool"):
        (root / d).mkdir()
    conf = root / "slurm.conf"
    conf.write_text(_config(root))
    cluster = SlurmCluster(root, conf)
    _start_munge()
    for daemon in ("slurmctld", "slurmd"):
        subprocess.run([_find(daemon)], env=cluster.env, check=True, capture_output=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        out = cluster.run("sinfo", "-h", "-o", "%T", check=False).stdout.split()
        if out and all(s == "idle" for s in out):
            return cluster
        time.sleep(0.5)
    logs = "".join(
        (root / f).read_text()[-2000:]
        for f in ("slurmctld.log", "slurmd.log")
        if (root / f).exists()
    )
    cluster.stop()
    raise RuntimeError(f"the test Slurm cluster did not come up: {logs}")
