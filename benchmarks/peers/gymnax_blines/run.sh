#!/usr/bin/env bash
# One command for the gymnax-blines peer: install its venv, get its source (MLGym's packaging of
# gymnax-blines' PPO for Breakout-MinAtar), train N peer seeds for S steps, train this project's
# trainer on the same seeds and budget at the peer's hyperparameters (as matching.args, at today's
# defaults, and as before issue 32), and draw them side by side. Re-running skips every run whose JSON is
# already there.
#
#   bash benchmarks/peers/gymnax_blines/run.sh                          # 1M steps, seeds 21-24
#   bash benchmarks/peers/gymnax_blines/run.sh 2000000 "21 22"          # timesteps, seeds
#   BLINES_VENV=/tmp/fresh bash benchmarks/peers/gymnax_blines/run.sh   # a clean venv elsewhere
#
# Source: $BLINES_SRC if set (MLGym's data/rlBreakoutMinAtar/src), else that folder of a clone of
# $BLINES_GIT (default https://github.com/facebookresearch/MLGym.git; any clone or mirror works) at
# $BLINES_COMMIT (9d40c1b, 2025-08-10; the folder is unchanged since MLGym's first commit), into
# .blines-src/ at the repo root (ignored by git: the project never holds or imports the peer's code).
# Results: $BLINES_OUT (default benchmarks/results/peers/gymnax_blines/breakout/): blines_s<seed>.json
# (blines_ppo.py), ours_match.json, ours_relu.json, ours_ours.json (sweeper train --out via bisection.py)
# and breakout.png (../compare.py). The bisection's other arms: bisection.py.
# CPU cost here (one core each): about 4.5 min per 1M-step peer seed, 9 min per arm of 4 seeds of ours.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
STEPS="${1:-1000000}"
SEEDS="${2:-21 22 23 24}"
VENV="${BLINES_VENV:-$ROOT/.venv-blines}"
COMMIT="${BLINES_COMMIT:-9d40c1b5035202018cd7091fb4e83a9c68b377c0}"
OUT="${BLINES_OUT:-$ROOT/benchmarks/results/peers/gymnax_blines/breakout}"
PKG=data/rlBreakoutMinAtar/src
case "$STEPS" in ''|*[!0-9]*) echo "run.sh: TIMESTEPS must be a whole number of transitions, got '$STEPS'" >&2; exit 2;; esac
set -- $SEEDS
[ $# -gt 0 ] || { echo "run.sh: SEEDS must name at least one seed" >&2; exit 2; }
first="$1"; count=$#
[ "$SEEDS" = "$(seq -s ' ' "$first" $((first + count - 1)))" ] \
  || { echo "run.sh: SEEDS must be consecutive (sweeper train trains seeds first..first+n-1), got '$SEEDS'" >&2; exit 2; }
[ -x "$ROOT/.venv/bin/sweeper" ] || { echo "run.sh: the project's venv is missing: run 'make install' first" >&2; exit 2; }

BLINES_VENV="$VENV" bash "$HERE/setup.sh"

SRC="${BLINES_SRC:-$ROOT/.blines-src/$PKG}"
if [ ! -f "$SRC/policy.py" ]; then
  [ -n "${BLINES_SRC:-}" ] && { echo "run.sh: BLINES_SRC=$BLINES_SRC holds no policy.py" >&2; exit 2; }
  CLONE="$ROOT/.blines-src"
  echo "cloning MLGym at ${COMMIT:0:7} into ${CLONE#$ROOT/} ($PKG only)"
  rm -rf "$CLONE"
  git clone -q --no-checkout "${BLINES_GIT:-https://github.com/facebookresearch/MLGym.git}" "$CLONE" 2>"$ROOT/.blines-clone.log" \
    || { cat "$ROOT/.blines-clone.log" >&2; echo "run.sh: cloning MLGym failed (set BLINES_GIT to a clone or mirror)" >&2; exit 1; }
  rm -f "$ROOT/.blines-clone.log"
  # the package's folder only (a partial mirror may lack objects elsewhere in the tree, which git
  # archive reports after writing what it has: the check below decides)
  { git -C "$CLONE" archive "$COMMIT" "$PKG" 2>/dev/null || true; } | tar -x -C "$CLONE"
  [ -f "$SRC/policy.py" ] || { echo "run.sh: MLGym $COMMIT has no $PKG/policy.py" >&2; exit 1; }
  git -C "$CLONE" rev-parse "$COMMIT^{commit}" > "$CLONE/COMMIT"
fi

mkdir -p "$OUT"
for seed in $SEEDS; do
  f="$OUT/blines_s$seed.json"
  if [ -f "$f" ]; then echo "gymnax-blines seed $seed: done already"; continue; fi
  echo "gymnax-blines seed $seed: $STEPS steps, start $(date -u +%FT%TZ)"
  "$VENV/bin/python" "$HERE/blines_ppo.py" --seed "$seed" --timesteps "$STEPS" --evals 20 --src "$SRC" \
    --out "$f" 2>"$OUT/blines_s$seed.log"
  rm -f "$OUT/blines_s$seed.log"
done

# match: matching.args (gymnax-blines' PPO as this trainer's options); relu: today's defaults; ours: before issue 32
"$ROOT/.venv/bin/python" "$HERE/bisection.py" --arms match relu ours --timesteps "$STEPS" --seeds "$count" \
  --seed "$first" --out "$OUT"
"$ROOT/.venv/bin/python" "$HERE/../compare.py" "$OUT" --task breakout --figure "$OUT/breakout.png" \
  --only blines ours_match ours_relu ours_ours \
  --title "breakout: gymnax-blines' PPO and this trainer at its hyperparameters"
