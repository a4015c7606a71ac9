#!/usr/bin/env bash
# Peer environment for benchmarks/peers/stoix/stoix_ppo.py: the libraries the paper's own library
# (Stoix, mid-2024) ran on, in their own virtual environment, .venv-stoix/ at the repo root,
# outside the project's dependencies. Stoix itself is not installed and not part of this
# repository: stoix_ppo.py puts a checkout of it ($STOIX_SRC) on sys.path (README.md here).
#
#   bash benchmarks/peers/stoix/setup.sh            # idempotent: skips when already installed
#   STOIX_REINSTALL=1 bash benchmarks/peers/stoix/setup.sh   # reinstall from scratch
#   STOIX_VENV=/tmp/venv bash benchmarks/peers/stoix/setup.sh # another place (a fresh-install check)
#
# Pins (benchmarks/peers/stoix/freeze.txt holds the whole resolved set, used as constraints): the
# releases current at Stoix 083b6d5 (2024-06-23), whose requirements.txt asks for jax>=0.4.10,
# gymnax>=0.0.6, jumanji==1.0.0, hydra-core==1.3.2, protobuf==3.20.2, and distrax, flashbax and
# optax from git (their registry releases of that time are used instead). mujoco 3.1.6 is the
# release brax 0.10.5 was built against (mujoco 4 removed mjtDisableBit, which brax imports).
# pip's output goes to $VENV/setup.log; only failures are printed.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
VENV="${STOIX_VENV:-$ROOT/.venv-stoix}"
FREEZE="$HERE/freeze.txt"
PY="${PYTHON:-python3.11}"
PINS=(jax==0.4.30 jaxlib==0.4.30 flax==0.8.5 optax==0.2.3 chex==0.1.86 distrax==0.1.5
      tensorflow-probability==0.24.0 rlax==0.1.6 gymnax==0.0.8 jumanji==1.0.0 brax==0.10.5
      mujoco==3.1.6 mujoco-mjx==3.1.6 hydra-core==1.3.2 omegaconf==2.3.0 flashbax==0.1.2
      mctx==0.0.5 orbax-checkpoint==0.5.20 numpy==1.26.4 scipy==1.13.1 protobuf==3.20.2
      pandas==2.2.3 tensorboard-logger==0.1.0 colorama rich requests)
CHECK='import importlib.metadata as m, sys
want = dict(p.split("==") for p in sys.argv[1:] if "==" in p)
sys.exit(0 if all(m.version(k) == v for k, v in want.items()) else 1)'
IMPORTS='import jax, flax, optax, distrax, rlax, gymnax, jumanji, brax.envs, hydra, flashbax, mctx, orbax.checkpoint, tensorboard_logger, tensorflow_probability.substrates.jax'

installed() {
    [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "$CHECK" "${PINS[@]}" 2>/dev/null \
        && "$VENV/bin/python" -W ignore -c "$IMPORTS" >/dev/null 2>&1
}

LOG="$VENV/setup.log"
fail() {
    echo "setup.sh: $1 (log: $LOG)" >&2
    grep -v '^WARNING: Location ' "$LOG" | tail -n 30 >&2 || true
    exit 1
}

if [ -z "${STOIX_REINSTALL:-}" ] && installed; then
    echo "Stoix peer environment already installed: $VENV"
    exit 0
fi
[ -n "${STOIX_REINSTALL:-}" ] && rm -rf "$VENV"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV" || { echo "setup.sh: '$PY -m venv $VENV' failed" >&2; exit 1; }
: > "$LOG"
"$VENV/bin/pip" install --disable-pip-version-check -q --upgrade pip >>"$LOG" 2>&1 || fail "pip upgrade failed"
"$VENV/bin/pip" install --disable-pip-version-check -q -c <(grep -v '^#' "$FREEZE") "${PINS[@]}" >>"$LOG" 2>&1 \
    || fail "pip install failed"
installed || fail "installed, but the pinned versions or the imports do not check out"
echo "Stoix peer environment ready: $VENV (versions in ${FREEZE#$ROOT/})"
