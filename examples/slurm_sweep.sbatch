#!/bin/bash
# A Slurm array job: N machines (one array task each, with its GPUs) share one PostgreSQL storage
# and run the paper's whole protocol for one task. Every array task runs the same command; the
# storage's leases split the work, so together they stop at exactly 600 baseline trials, every grid
# point once, and 64 final seeds per method.
#
#   sbatch --array=0-7 examples/slurm_sweep.sbatch hopper
#
# Each node needs: this repository with `make install` done (it installs the PostgreSQL driver too)
# on a shared or local file system, and network access to the PostgreSQL server.
# The password never appears on a command line: put the URL without it in SWEEPER_STORAGE and the
# password in ~/.pgpass (chmod 600), as libpq reads it:  db.example.org:5432:sweeps:sweeper:SECRET
#
# Preemption: Slurm sends SIGTERM (then SIGKILL after KillWait). On SIGTERM, sweeper releases the
# trials it was training (they become FAIL and their points or seeds free again) and exits 143; a
# requeued or later array task, or any other worker, takes the work again. After a SIGKILL the
# work is reclaimed once the worker's heartbeat is stale (5 minutes; SWEEPER_STALE_SECONDS).
#SBATCH --job-name=outer-ppo
#SBATCH --nodes=1
#SBATCH --gpus-per-node=8
#SBATCH --cpus-per-task=16
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --signal=TERM@120
#SBATCH --output=logs/%x-%A_%a.out
set -euo pipefail
TASK=${1:?usage: sbatch --array=0-N examples/slurm_sweep.sbatch TASK}
export SWEEPER_STORAGE=${SWEEPER_STORAGE:-postgresql://sweeper@db.example.org:5432/sweeps}
# distinct host names on the database even where nodes report the same one (containers)
export SWEEPER_HOSTNAME="${SLURMD_NODENAME:-$(hostname)}-${SLURM_ARRAY_TASK_ID:-0}"
cd "${SLURM_SUBMIT_DIR:-.}"
# one training process per GPU of this node; `srun` forwards Slurm's signals to it
srun --kill-on-bad-exit=1 .venv/bin/sweeper pipeline --task "$TASK" --preset paper --workers auto --quiet
