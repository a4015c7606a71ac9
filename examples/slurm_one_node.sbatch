#!/bin/bash
# One Slurm job on one node, no database server: the paper's whole protocol for one task in an
# SQLite file, with one training process per allocated GPU (`--workers auto`), else per allocated
# core (--cpus-per-task, default 1). The one-allocation form of examples/slurm_sweep.sbatch, which
# spreads an array of jobs over many nodes with PostgreSQL.
#
#   sbatch [--gpus-per-node=G] [--cpus-per-task=C] examples/slurm_one_node.sbatch TASK [pipeline options...]
#
#   sbatch --cpus-per-task=2 examples/slurm_one_node.sbatch cartpole --preset smoke --trials 8 --freeze-at 6 --seeds 4   # try it small
#   sbatch --gpus-per-node=4 --cpus-per-task=16 examples/slurm_one_node.sbatch hopper
#
# The options after TASK go to `sweeper pipeline` (default `--preset paper`; a later --preset or
# --workers wins), with --yes: a batch job cannot answer the question a run priced over an hour
# asks, at any preset, so price it before submitting (`sweeper plan --task TASK [options]`);
# SWEEPER_STAGE=final runs `sweeper final` with them instead. The storage is SWEEPER_STORAGE, an
# sqlite:/// URL (default sqlite:///data/sweeps.db under the repository): one command writes it,
# its training processes report to that command, and the file's lock refuses a second command
# meanwhile. Put it where file locks work (a node-local disk, or a shared file system
# with POSIX locks); `sweeper export` / `import` move it elsewhere afterwards. So this recipe refuses
# an array of more than one job and a --storage option: for many nodes, use slurm_sweep.sbatch.
#
# Submit from the repository's root (or set SWEEPER_REPO), with `make install` done. The log is
# outer-ppo-node-<job>.out in the job's working directory; a requeued job appends to it.
# Preemption: on SIGTERM sweeper releases the work it was training and exits 143; the requeued job
# resumes from the storage (the same node's stale leases are taken back at once).
#SBATCH --job-name=outer-ppo-node
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --signal=TERM@120
#SBATCH --output=%x-%j.out
#SBATCH --open-mode=append
set -euo pipefail

usage="usage: sbatch [--gpus-per-node=G] [--cpus-per-task=C] examples/slurm_one_node.sbatch TASK [pipeline options...]"
TASK=${1:?$usage}
shift
if [ "${SLURM_ARRAY_TASK_COUNT:-1}" -gt 1 ]; then
  echo "error: an array of ${SLURM_ARRAY_TASK_COUNT} jobs is not allowed here: one SQLite file takes one command; allowed: one job (no --array), or examples/slurm_sweep.sbatch with PostgreSQL for an array" >&2
  exit 2
fi
for arg in "$@"; do
  case "$arg" in
    --storage|--storage=*) echo "error: --storage is not allowed here; allowed: the sqlite:/// URL in SWEEPER_STORAGE" >&2; exit 2;;
  esac
done
STORAGE=${SWEEPER_STORAGE:-sqlite:///data/sweeps.db}
case "$STORAGE" in
  sqlite:///?*) ;;
  *) echo "error: SWEEPER_STORAGE is not an SQLite URL; allowed: sqlite:///PATH (PostgreSQL: examples/slurm_sweep.sbatch)" >&2; exit 2;;
esac
STAGE=${SWEEPER_STAGE:-pipeline}
case "$STAGE" in
  pipeline|final) ;;
  *) echo "error: SWEEPER_STAGE=$STAGE is not allowed; allowed: pipeline | final" >&2; exit 2;;
esac
cd "${SWEEPER_REPO:-${SLURM_SUBMIT_DIR:-.}}"
# the command that runs sweeper (the tests put the instant stand-in trainer here)
read -r -a SWEEPER <<< "${SWEEPER_COMMAND:-.venv/bin/sweeper}"
if [ "${SLURM_GPUS_ON_NODE:-0}" -gt 0 ]; then workers=auto; else workers=${SLURM_CPUS_PER_TASK:-1}; fi
echo "$(date -u +%FT%TZ) job ${SLURM_JOB_ID:-?} (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURMD_NODENAME:-$(hostname)}: $STAGE --task $TASK --workers $workers $* ($STORAGE)" >&2
# `srun` forwards Slurm's signals to sweeper
srun --kill-on-bad-exit=1 "${SWEEPER[@]}" "$STAGE" --task "$TASK" --preset paper --yes --workers "$workers" --storage "$STORAGE" "$@"
