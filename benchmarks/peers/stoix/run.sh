#!/usr/bin/env bash
# One command for the Stoix peer: install its venv, get Stoix's source at the cited commit, train
# Stoix's ff_ppo and this project's trainer on the paper's row for one task (same budget, same
# seeds), and draw the two side by side. Re-running skips every run whose JSON is already there.
#
#   bash benchmarks/peers/stoix/run.sh breakout                    # 2M steps, seeds 21 22
#   bash benchmarks/peers/stoix/run.sh hopper 1000000 "21 22 23"   # task, timesteps, seeds
#   STOIX_VENV=/tmp/fresh bash benchmarks/peers/stoix/run.sh ...   # a clean venv somewhere else
#
# Source: $STOIX_SRC if set (a directory holding stoix/), else a clone of $STOIX_GIT (default
# https://github.com/EdanToledo/Stoix.git; any clone or mirror of it works) checked out at
# $STOIX_COMMIT (083b6d5, 2024-06-23, the library as the paper used it) into .stoix-src/ at the
# repo root (ignored by git: the project never holds or imports Stoix's code).
# Results: $STOIX_OUT (default benchmarks/results/peers/stoix/<task>/): stoix_s<seed>.json (one
# per seed, stoix_ppo.py), ours.json (sweeper train --out) and <task>.png (../compare.py).
# CPU cost here (2 cores, one run per core): breakout ~26 min per 2M-step Stoix seed, ~13 min ours.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../.." && pwd)"
TASK="${1:?usage: run.sh TASK [TIMESTEPS] [SEEDS]   (TASK: breakout | game_2048 | hopper | any task of studies/reference.py)}"
STEPS="${2:-2000000}"
SEEDS="${3:-21 22}"
VENV="${STOIX_VENV:-$ROOT/.venv-stoix}"
COMMIT="${STOIX_COMMIT:-083b6d5}"
OUT="${STOIX_OUT:-$ROOT/benchmarks/results/peers/stoix/$TASK}"
case "$STEPS" in ''|*[!0-9]*) echo "run.sh: TIMESTEPS must be a whole number of transitions, got '$STEPS'" >&2; exit 2;; esac
set -- $SEEDS
first="$1"; count=$#
[ "$SEEDS" = "$(seq -s ' ' "$first" $((first + count - 1)))" ] \
  || { echo "run.sh: SEEDS must be consecutive (sweeper train trains seeds first..first+n-1), got '$SEEDS'" >&2; exit 2; }
[ -x "$ROOT/.venv/bin/sweeper" ] || { echo "run.sh: the project's venv is missing: run 'make install' first" >&2; exit 2; }

STOIX_VENV="$VENV" bash "$HERE/setup.sh"

SRC="${STOIX_SRC:-$ROOT/.stoix-src}"
if [ ! -d "$SRC/stoix/systems/ppo" ]; then
  [ -n "${STOIX_SRC:-}" ] && { echo "run.sh: STOIX_SRC=$STOIX_SRC holds no stoix/systems/ppo" >&2; exit 2; }
  echo "cloning Stoix at $COMMIT into ${SRC#$ROOT/}"
  rm -rf "$SRC"
  # the package and its requirements only, from the commit's tree (the repository's images are
  # not needed, and a partial mirror may not hold them)
  git clone -q --no-checkout "${STOIX_GIT:-https://github.com/EdanToledo/Stoix.git}" "$SRC" 2>"$ROOT/.stoix-clone.log" \
    || { cat "$ROOT/.stoix-clone.log" >&2; echo "run.sh: cloning Stoix failed (set STOIX_GIT to a clone or mirror)" >&2; exit 1; }
  rm -f "$ROOT/.stoix-clone.log"
  git -C "$SRC" archive "$COMMIT" stoix requirements 2>/dev/null | tar -x -C "$SRC"
  [ -d "$SRC/stoix/systems/ppo" ] || { echo "run.sh: Stoix $COMMIT has no stoix/systems/ppo in $SRC" >&2; exit 1; }
  git -C "$SRC" rev-parse "$COMMIT^{commit}" > "$SRC/COMMIT"
fi

mkdir -p "$OUT"
for seed in $SEEDS; do
  f="$OUT/stoix_s$seed.json"
  if [ -f "$f" ]; then echo "stoix seed $seed: done already"; continue; fi
  echo "stoix seed $seed: $STEPS steps, start $(date -u +%FT%TZ)"
  "$VENV/bin/python" "$HERE/stoix_ppo.py" --task "$TASK" --seed "$seed" --timesteps "$STEPS" \
    --stoix-src "$SRC" --out "$f"
done

if [ -f "$OUT/ours.json" ]; then
  echo "ours: done already"
else
  echo "ours: $count seed(s) from $first, $STEPS steps, start $(date -u +%FT%TZ)"
  "$ROOT/.venv/bin/sweeper" train --task "$TASK" --method baseline --hparams paper --preset paper \
    --timesteps "$STEPS" --seeds "$count" --seed "$first" --no-record --quiet --out "$OUT/ours.json"
fi
"$ROOT/.venv/bin/python" "$HERE/../compare.py" "$OUT" --task "$TASK" --figure "$OUT/$TASK.png" \
  --title "$TASK: Stoix ff_ppo and this project, the paper's row"
