#!/usr/bin/env bash
# Peer environment for benchmarks/peers/rejax_ppo.py: rejax 0.1.3 in its own virtual environment,
# .venv-rejax/ at the repo root, outside the project's dependencies.
#
#   bash benchmarks/peers/setup_rejax.sh          # idempotent: skips when already installed
#   REJAX_REINSTALL=1 bash benchmarks/peers/setup_rejax.sh    # reinstall and rewrite the freeze
#   REJAX_VENV=/tmp/venv bash benchmarks/peers/setup_rejax.sh  # another place (checking a fresh install)
#
# Pins: rejax 0.1.3 with the project's jax/jaxlib 0.10.2, and every package the project also has at
# the project's version (constraints.txt), except gymnax: rejax 0.1.3 unpacks 5 values from
# env.step (obs, state, reward, done, info) but gymnax 1.0 returns 6 (terminated and truncated
# apart), so rejax needs gymnax 0.0.9, the last 5-value release. When
# benchmarks/peers/rejax_freeze.txt exists it is the constraint set instead (the exact versions
# of the last install); the install always rewrites it. pip's output goes to
# .venv-rejax/setup.log; only failures are printed.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${REJAX_VENV:-$ROOT/.venv-rejax}"
FREEZE="$ROOT/benchmarks/peers/rejax_freeze.txt"
PY="${PYTHON:-python3.11}"
PINS=(rejax==0.1.3 jax==0.10.2 jaxlib==0.10.2 gymnax==0.0.9 brax==0.14.2)
CHECK='import importlib.metadata as m, sys
want = dict(p.split("==") for p in sys.argv[1:])
have = {k: m.version(k) for k in want}
sys.exit(0 if have == want else 1)'

installed() {
    [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "$CHECK" "${PINS[@]}" 2>/dev/null \
        && "$VENV/bin/python" -c "import rejax, gymnax, brax.envs" >/dev/null 2>&1
}

LOG="$VENV/setup.log"
fail() {
    echo "setup_rejax.sh: $1 (log: $LOG)" >&2
    grep -v '^WARNING: Location ' "$LOG" | tail -n 30 >&2 || true
    exit 1
}
write_freeze() {
    {
        echo "# pip freeze of .venv-rejax/, written by benchmarks/peers/setup_rejax.sh ($("$VENV/bin/python" --version 2>&1))"
        "$VENV/bin/pip" freeze --disable-pip-version-check 2>>"$LOG"
    } > "$FREEZE.tmp" || fail "pip freeze failed"
    mv "$FREEZE.tmp" "$FREEZE"
}

if [ -z "${REJAX_REINSTALL:-}" ] && installed; then
    [ -f "$FREEZE" ] || write_freeze
    echo "rejax peer environment already installed: $VENV"
    exit 0
fi

[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV" || { echo "setup_rejax.sh: '$PY -m venv $VENV' failed" >&2; exit 1; }
: > "$LOG"

CONSTRAINTS="$(mktemp)"
trap 'rm -f "$CONSTRAINTS"' EXIT
if [ -f "$FREEZE" ]; then
    grep -v '^#' "$FREEZE" > "$CONSTRAINTS"
else
    grep -v -i '^gymnax==' "$ROOT/constraints.txt" > "$CONSTRAINTS"
fi

"$VENV/bin/pip" install --disable-pip-version-check -q -c "$CONSTRAINTS" "${PINS[@]}" >>"$LOG" 2>&1 \
    || fail "pip install failed"
installed || fail "installed, but the pinned versions or 'import rejax, gymnax, brax.envs' do not check out"

write_freeze
echo "rejax peer environment ready: $VENV (versions in ${FREEZE#$ROOT/})"
