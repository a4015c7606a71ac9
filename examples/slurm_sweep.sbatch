#!/bin/bash
# A Slurm array job: N array tasks share one PostgreSQL storage and run the paper's whole protocol
# for one task. Every array task runs the same command; the storage's leases split the work, so
# together they stop at exactly 600 baseline trials, every grid point once, and 64 final seeds
# per method (or the targets of the options given).
#
#   sbatch [--array=0-N] [--gpus-per-node=G] [--cpus-per-task=C] examples/slurm_sweep.sbatch TASK [pipeline options...]
#
#   sbatch --array=0-2 examples/slurm_sweep.sbatch cartpole --preset smoke --trials 8 --freeze-at 6 --seeds 4   # try it small, CPU only
#   sbatch --array=0-7 --gpus-per-node=8 --cpus-per-task=16 examples/slurm_sweep.sbatch hopper
#
# The options after TASK go to `sweeper pipeline` (default `--preset paper`; a later --preset or
# --workers wins), with --yes: a batch job cannot answer the question a run priced over an hour
# asks, at any preset, so price it before submitting (`sweeper plan --task TASK [options]`). This
# file asks for nothing a CPU-only node lacks: GPUs and cores are asked for on the command line.
# Training processes: one per allocated GPU (`--workers auto`), else one per allocated core
# (--cpus-per-task, default 1).
#
# SWEEPER_STAGE=final runs `sweeper final` instead of `pipeline`, with the same options: the paper's
# published rows for a task, a suite or all 14 tasks in one array, no tuning (every array task runs
# the same command; the leases split every task's seeds among them):
#
#   SWEEPER_STAGE=final sbatch --array=0-7 --gpus-per-node=1 examples/slurm_sweep.sbatch paper --hparams paper --seeds 64
#
# Submit from the repository's root (or set SWEEPER_REPO): each node needs it with `make install`
# done, on a shared or local file system, and network access to the PostgreSQL server. The log is
# outer-ppo-<job>_<array index>.out in the job's working directory (the submit directory, or
# --chdir): no folder has to exist; a requeued job appends to it. It has one line per finished
# trial, grid point and chunk of final seeds (`--log-format json` for JSON lines).
#
# The password never appears on a command line or in a log: put the URL without it in
# SWEEPER_STORAGE and the password in a pgpass file, ~/.pgpass or $PGPASSFILE (chmod 600), as
# libpq reads it:  db.example.org:5432:sweeps:sweeper:SECRET  (or in a service file, or
# PGPASSWORD). A password in any option or SWEEPER_* variable, in any spelling (USER:PASSWORD@,
# ?password=, sslpassword=, percent-encoded, a libpq keyword string), stops the job at once with
# exit 2, before anything is logged or run.
#
# Preemption: Slurm sends SIGTERM (then SIGKILL after KillWait). On SIGTERM, sweeper releases the
# trials it was training (they become FAIL and their points or seeds free again) and exits 143; a
# requeued or later array task, or any other worker, takes the work again. After a SIGKILL the
# work is reclaimed once the worker's heartbeat is stale (5 minutes; SWEEPER_STALE_SECONDS; at
# once on the same node).
#SBATCH --job-name=outer-ppo
#SBATCH --nodes=1
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --signal=TERM@120
#SBATCH --output=%x-%A_%a.out
#SBATCH --open-mode=append
set -euo pipefail

# Whether $1 holds a password in a spelling libpq or SQLAlchemy reads: USER:PASSWORD@ after ://,
# or a password= / sslpassword= key (URL query or libpq keyword string), in any case, with spaces
# around '=' and percent-encoded (pass%77ord), anywhere in the value.
holds_password() {
  local text=${1//"%00"/ }         # (a bash string holds no NUL)
  text=${text//\\/\\\\}              # keep backslashes literal for printf %b
  printf -v text '%b' "${text//"%"/\\x}"   # percent-decoded
  text=${text,,}
  [[ $text =~ password[[:space:]]*= || $text =~ ://[^:/@]*:[^@]*@ ]]
}

# Refuse a password in any option or SWEEPER_* variable: it would reach the job's log and Slurm's
# records. One line, naming where it is, never the value.
refuse_passwords() {
  local allowed="no password may be given in an option or a SWEEPER_* variable; allowed: the URL without it (postgresql://USER@HOST/DB) and the password in a pgpass file (~/.pgpass or \$PGPASSFILE), a service file or PGPASSWORD"
  local i=0 arg name
  for arg in "$@"; do
    i=$((i + 1))
    if holds_password "$arg"; then echo "error: argument $i holds a password; $allowed" >&2; exit 2; fi
  done
  for name in ${!SWEEPER_*}; do
    if holds_password "${!name}"; then echo "error: $name holds a password; $allowed" >&2; exit 2; fi
  done
}

refuse_passwords "$@"
TASK=${1:?usage: sbatch [--array=0-N] [--gpus-per-node=G] [--cpus-per-task=C] examples/slurm_sweep.sbatch TASK [pipeline options...]}
shift
: "${SWEEPER_STORAGE:?set SWEEPER_STORAGE to the PostgreSQL URL without its password (the password goes in ~/.pgpass or \$PGPASSFILE)}"
export SWEEPER_STORAGE
cd "${SWEEPER_REPO:-${SLURM_SUBMIT_DIR:-.}}"
# the command that runs sweeper (the tests put the instant stand-in trainer here)
read -r -a SWEEPER <<< "${SWEEPER_COMMAND:-.venv/bin/sweeper}"
if [ "${SLURM_GPUS_ON_NODE:-0}" -gt 0 ]; then workers=auto; else workers=${SLURM_CPUS_PER_TASK:-1}; fi
# distinct host names on the database even where nodes report the same one (containers)
export SWEEPER_HOSTNAME="${SLURMD_NODENAME:-$(hostname)}-${SLURM_ARRAY_TASK_ID:-0}"
STAGE=${SWEEPER_STAGE:-pipeline}
case "$STAGE" in
  pipeline|final) ;;
  *) echo "error: SWEEPER_STAGE=$STAGE is not allowed; allowed: pipeline | final" >&2; exit 2;;
esac
echo "$(date -u +%FT%TZ) job ${SLURM_JOB_ID:-?} (array task ${SLURM_ARRAY_TASK_ID:-none}, restart ${SLURM_RESTART_COUNT:-0}) on ${SLURMD_NODENAME:-$(hostname)}: $STAGE --task $TASK $*" >&2
# `srun` forwards Slurm's signals to sweeper
srun --kill-on-bad-exit=1 "${SWEEPER[@]}" "$STAGE" --task "$TASK" --preset paper --yes --workers "$workers" "$@"
