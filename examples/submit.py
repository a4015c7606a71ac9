"""The Slurm array of ``examples/slurm_sweep.sbatch``, submitted from Python with submitit.

    .venv/bin/python examples/submit.py cartpole --array 3 -- --preset smoke --trials 8 --freeze-at 6 --seeds 4   # CPU only
    .venv/bin/python examples/submit.py hopper --array 8 --gpus-per-node 8 --cpus-per-task 16

Each of the ``--array`` jobs runs ``sweeper pipeline --task TASK --preset paper --yes OPTIONS...``
(the options after ``--``; a later ``--preset`` wins; ``--yes`` because a job cannot answer the
question a run priced over an hour asks, at any preset: price it first with ``sweeper plan``;
``--stage final`` runs ``sweeper final`` instead, e.g. the paper's rows for all 14 tasks: ``submit.py paper --stage final --array 8 -- --hparams paper``) against the storage in ``SWEEPER_STORAGE`` (the
URL without its password; the password goes in ``~/.pgpass`` or ``$PGPASSFILE``). The storage's
leases split the work, as for the sbatch recipe. Jobs ask for ``--requeue``, and SIGTERM 120 s
before the time limit, which sweeper answers by releasing what it trains. Logs and submitit's
files go to ``--folder`` (default ``submitit/``, made if missing). Waits for the jobs with
``--wait`` and exits non-zero if one failed. ``SWEEPER_COMMAND`` replaces ``.venv/bin/sweeper``
(the tests run the instant stand-in trainer so). Needs ``submitit`` (the ``test`` extra).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import urllib.parse
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # (``db``: the password detection the storage masks with)
    sys.path.insert(0, str(REPO))
NO_PASSWORD = (
    "no password may be given in an option or a SWEEPER_* variable; allowed: the URL without it "
    "(postgresql://USER@HOST/DB) and the password in a pgpass file (~/.pgpass or $PGPASSFILE), a service "
    "file or PGPASSWORD"
)


def _masked(text: str) -> str:
    """``text`` as ``db.storage.mask_password`` masks its secrets, less the value of PGPASSWORD
    (an allowed place for the password, whose value may well equal a user name in a URL)."""
    import db.storage

    saved = os.environ.pop("PGPASSWORD", None)
    try:
        return db.storage.mask_password(text)
    finally:
        if saved is not None:
            os.environ["PGPASSWORD"] = saved


def holds_password(text: str) -> bool:
    """Whether ``text`` holds a password in a spelling libpq or SQLAlchemy reads: what
    ``db.storage.mask_password`` masks (USER:PASSWORD@ after ``://``, a ``password=`` /
    ``sslpassword=`` query key however it is encoded, a libpq keyword string's ``password=``), or,
    as the sbatch recipe's ``holds_password``, a ``password=`` key or ``:PASSWORD@`` anywhere once
    percent-decoded, in any case."""
    decoded = urllib.parse.unquote(text)
    lowered = decoded.lower()
    return (
        _masked(text) != text
        or _masked(decoded) != decoded
        or bool(re.search(r"password\s*=", lowered) or re.search(r"://[^:/@]*:[^@]*@", lowered))
    )


def password_holder(argv: list[str]) -> str | None:
    """Where a password is given, or None: an argument of ``argv`` (every one, before ``--`` as
    after it, before argparse could echo one in an error) or a SWEEPER_* variable."""
    cut = argv.index("--") if "--" in argv else len(argv)
    for i, arg in enumerate(argv):
        if holds_password(arg):
            return f"option {i - cut} after --" if i > cut else f"argument {i + 1}"
    return next(
        (
            name
            for name, value in sorted(os.environ.items())
            if name.startswith("SWEEPER_") and holds_password(value)
        ),
        None,
    )


def pipeline(task: str, options: list[str], stage: str = "pipeline") -> int:
    """One array job: the pipeline command (or ``stage``, ``final``), in the repository (runs on the node)."""
    command = shlex.split(os.environ.get("SWEEPER_COMMAND", ".venv/bin/sweeper"))
    index = os.environ.get("SLURM_ARRAY_TASK_ID", "0")
    node = os.environ.get("SLURMD_NODENAME") or os.uname().nodename
    env = {**os.environ, "SWEEPER_HOSTNAME": f"{node}-{index}"}
    gpus = int(os.environ.get("SLURM_GPUS_ON_NODE", "0") or 0)
    workers = "auto" if gpus > 0 else os.environ.get("SLURM_CPUS_PER_TASK", "1")
    done = subprocess.run(
        [
            *command,
            stage,
            "--task",
            task,
            "--preset",
            "paper",
            "--yes",
            "--workers",
            workers,
            *options,
        ],
        cwd=REPO,
        env=env,
    )
    if done.returncode != 0:
        raise RuntimeError(f"sweeper {stage} --task {task} ended with exit {done.returncode}")
    return done.returncode


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="submit.py TASK [--array N] [--stage pipeline|final] [...] [-- OPTIONS...]",
    )
    p.add_argument("task")
    p.add_argument(
        "--array", type=int, default=1, help="array jobs (each one node's worth of workers)"
    )
    p.add_argument("--gpus-per-node", type=int, default=0)
    p.add_argument("--cpus-per-task", type=int, default=1)
    p.add_argument("--time-min", type=int, default=24 * 60, help="time limit per job, minutes")
    p.add_argument("--partition", default=None)
    p.add_argument("--folder", type=Path, default=Path("submitit"))
    p.add_argument("--wait", action="store_true", help="wait for every job; exit 1 if one failed")
    p.add_argument(
        "--stage",
        choices=("pipeline", "final"),
        default="pipeline",
        help="the sweeper command each job runs (final: e.g. -- --hparams paper, for a suite or paper)",
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    holder = password_holder(argv)
    if holder is not None:  # before anything is parsed, logged or submitted; never shown
        print(f"error: {holder} holds a password; {NO_PASSWORD}", file=sys.stderr)
        return 2
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    options = argv[cut + 1 :]  # after --: options of `sweeper pipeline`
    if args.array < 1:
        p.error(f"--array {args.array} is not allowed; allowed: 1 or more jobs")
    storage = os.environ.get("SWEEPER_STORAGE", "")
    if not storage:
        p.error(
            "set SWEEPER_STORAGE to the PostgreSQL URL without its password (the password goes in ~/.pgpass)"
        )
    try:
        import submitit
    except ImportError:
        p.error(
            "submitit is not installed: make install (it is in the test extra), or pip install submitit"
        )

    executor = submitit.AutoExecutor(folder=args.folder / "%j", cluster="slurm")
    extra = {"requeue": True, "signal": "TERM@120"}
    if args.gpus_per_node:
        extra["gpus_per_node"] = args.gpus_per_node
    executor.update_parameters(
        name="outer-ppo",
        nodes=1,
        tasks_per_node=1,
        cpus_per_task=args.cpus_per_task,
        timeout_min=args.time_min,
        slurm_array_parallelism=args.array,
        slurm_additional_parameters=extra,
        **({"slurm_partition": args.partition} if args.partition else {}),
    )
    jobs = executor.map_array(
        pipeline, [args.task] * args.array, [options] * args.array, [args.stage] * args.array
    )
    print(
        f"submitted {len(jobs)} job(s): {', '.join(j.job_id for j in jobs)}; logs in {args.folder}/"
    )
    if not args.wait:
        return 0
    failed = 0
    for job in jobs:
        try:
            job.result()
        except Exception as e:
            failed += 1
            print(
                f"job {job.job_id} failed: {str(e).strip().splitlines()[-1] if str(e).strip() else e}",
                file=sys.stderr,
            )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
