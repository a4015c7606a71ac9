#!/usr/bin/env bash
# Peer environment for the marl-eval round trip (tests/sweeper/commands/test_marl_eval_library.py): InstaDeep's
# marl-eval in its own virtual environment, .venv-marl-eval/ at the repo root, outside the
# project's dependencies.
#
#   bash benchmarks/peers/marl_eval/setup.sh                  # idempotent: skips when already installed
#   MARL_EVAL_REINSTALL=1 bash benchmarks/peers/marl_eval/setup.sh   # reinstall from scratch
#   MARL_EVAL_VENV=/tmp/venv bash benchmarks/peers/marl_eval/setup.sh # another place (a fresh-install check)
#
# Why not `pip install id-marl-eval`: its only releases on PyPI (0.0.1 to 0.0.4, the package
# `id-marl-eval`, imported as `marl_eval`) pin pandas==1.4.4, which has no wheel for Python 3.11 and
# does not build there. So marl-eval 0.0.4 is installed with --no-deps, and then what its code
# imports, at the project's versions (constraints.txt) where the project has them:
#   marl_eval.utils.data_processing_utils   numpy, colorama
#   marl_eval.plotting_tools                rliable (scipy, arch, pandas, seaborn), matplotlib,
#                                           colorcet (3.0.0, marl-eval's pin), Jinja2 (LaTeX tables)
# Left out: neptune and tqdm (only json_tools' Neptune download), importlib-metadata<5 (unused on
# 3.11). pandas is the project's 2.x; the data processing does not use pandas at all, the plotting
# only for its tables. pip's output goes to $VENV/setup.log; only failures are printed.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)"
VENV="${MARL_EVAL_VENV:-$ROOT/.venv-marl-eval}"
PY="${PYTHON:-python3.11}"
MARL_EVAL=id-marl-eval==0.0.4
DEPS=(numpy scipy pandas arch seaborn matplotlib rliable==1.2.0 absl-py colorama==0.4.6 colorcet==3.0.0 Jinja2)
CHECK='import importlib.metadata as m, sys
sys.exit(0 if m.version("id-marl-eval") == "0.0.4" and m.version("rliable") == "1.2.0" else 1)'
IMPORTS='import marl_eval.utils.data_processing_utils, marl_eval.plotting_tools.plotting, rliable.library, rliable.metrics'

installed() {
    [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "$CHECK" 2>/dev/null \
        && MPLBACKEND=Agg "$VENV/bin/python" -W ignore -c "$IMPORTS" >/dev/null 2>&1
}

LOG="$VENV/setup.log"
fail() {
    echo "marl_eval/setup.sh: $1 (log: $LOG)" >&2
    grep -v '^WARNING: Location ' "$LOG" | tail -n 30 >&2 || true
    exit 1
}

if [ -z "${MARL_EVAL_REINSTALL:-}" ] && installed; then
    echo "marl-eval peer environment already installed: $VENV"
    exit 0
fi
[ -n "${MARL_EVAL_REINSTALL:-}" ] && rm -rf "$VENV"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV" || { echo "marl_eval/setup.sh: '$PY -m venv $VENV' failed" >&2; exit 1; }
: > "$LOG"
"$VENV/bin/pip" install --disable-pip-version-check -q --upgrade pip >>"$LOG" 2>&1 || fail "pip upgrade failed"
"$VENV/bin/pip" install --disable-pip-version-check -q --no-deps "$MARL_EVAL" >>"$LOG" 2>&1 \
    || fail "pip install --no-deps $MARL_EVAL failed"
"$VENV/bin/pip" install --disable-pip-version-check -q -c "$ROOT/constraints.txt" "${DEPS[@]}" >>"$LOG" 2>&1 \
    || fail "pip install of marl-eval's dependencies failed"
installed || fail "installed, but the versions or '$IMPORTS' do not check out"
echo "marl-eval peer environment ready: $VENV ($MARL_EVAL with --no-deps, $("$VENV/bin/python" -c 'import numpy, pandas; print(f"numpy {numpy.__version__}, pandas {pandas.__version__}")'))"
