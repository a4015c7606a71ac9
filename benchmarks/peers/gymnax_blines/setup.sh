#!/usr/bin/env bash
# Peer environment for benchmarks/peers/gymnax_blines/blines_ppo.py: the releases gymnax-blines' PPO
# (as MLGym packages it, data/rlBreakoutMinAtar) runs on unchanged here, in their own virtual
# environment, .venv-blines/ at the repo root, outside the project's dependencies. The PPO's source
# is not installed and not part of this repository: blines_ppo.py puts a checkout of it on sys.path
# (README.md here).
#
#   bash benchmarks/peers/gymnax_blines/setup.sh             # idempotent: skips when installed
#   BLINES_REINSTALL=1 bash benchmarks/peers/gymnax_blines/setup.sh   # reinstall from scratch
#   BLINES_VENV=/tmp/venv bash benchmarks/peers/gymnax_blines/setup.sh  # another place (a fresh check)
#
# Pins: MLGym's requirements.txt names jax, gymnax, flax, optax, tqdm, numpy,
# tensorflow_probability and dotmap without versions; these are releases that run its code
# unchanged on Python 3.11 (gymnax 0.0.8's step returns 5 values, as its policy.py unpacks;
# tensorflow-probability 0.25 is the last to import with jax 0.4). freeze.txt here holds the whole
# resolved set and is used as constraints when present. pip's output goes to $VENV/setup.log; only
# failures are printed.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
VENV="${BLINES_VENV:-$ROOT/.venv-blines}"
FREEZE="$HERE/freeze.txt"
PY="${PYTHON:-python3.11}"
PINS=(jax==0.4.38 jaxlib==0.4.38 flax==0.10.2 optax==0.2.4 gymnax==0.0.8 tensorflow-probability==0.25.0
      dotmap==1.3.30 tqdm pyyaml)
CHECK='import importlib.metadata as m, sys
want = dict(p.split("==") for p in sys.argv[1:] if "==" in p)
sys.exit(0 if all(m.version(k) == v for k, v in want.items()) else 1)'
IMPORTS='import jax, flax, optax, gymnax, dotmap, tqdm, yaml, tensorflow_probability.substrates.jax'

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

if [ -z "${BLINES_REINSTALL:-}" ] && installed; then
    echo "gymnax-blines peer environment already installed: $VENV"
    exit 0
fi
[ -n "${BLINES_REINSTALL:-}" ] && rm -rf "$VENV"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV" || { echo "setup.sh: '$PY -m venv $VENV' failed" >&2; exit 1; }
: > "$LOG"
"$VENV/bin/pip" install --disable-pip-version-check -q --upgrade pip >>"$LOG" 2>&1 || fail "pip upgrade failed"
CONSTRAINTS="$(mktemp)"
trap 'rm -f "$CONSTRAINTS"' EXIT
[ -f "$FREEZE" ] && grep -v '^#' "$FREEZE" > "$CONSTRAINTS"
"$VENV/bin/pip" install --disable-pip-version-check -q -c "$CONSTRAINTS" "${PINS[@]}" >>"$LOG" 2>&1 \
    || fail "pip install failed"
installed || fail "installed, but the pinned versions or the imports do not check out"
if [ ! -f "$FREEZE" ]; then
    { echo "# pip freeze of the gymnax-blines peer venv ($("$VENV/bin/python" --version 2>&1)), made by setup.sh's pins; setup.sh uses it as constraints"
      "$VENV/bin/pip" freeze --disable-pip-version-check 2>>"$LOG"; } > "$FREEZE.tmp" && mv "$FREEZE.tmp" "$FREEZE"
fi
echo "gymnax-blines peer environment ready: $VENV (versions in ${FREEZE#$ROOT/})"
