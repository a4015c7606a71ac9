#!/usr/bin/env bash
# The paper's tuned rows at the paper's budget (1e7 transitions, 20 x 128-episode evaluations,
# 1280 final episodes), with the library defaults (truncation: drop on Brax, terminate on MinAtar).
# One process at a time on one core; every run checkpoints, so re-running the script resumes.
# Results: benchmarks/results/repro/<task>_<method>.json (curves, finals); see benchmarks/README.md.
# REPRO_TAG=name: write <task>_<method>_<name>.json instead (a rerun beside an earlier one), and
# REPRO_TASKS="breakout:baseline ..." runs only those rows.
set -euo pipefail
cd "$(dirname "$0")/.."
out=benchmarks/results/repro
mkdir -p "$out"
run() {  # task method
  local name="$1_$2${REPRO_TAG:+_$REPRO_TAG}"
  [ -f "$out/$name.json" ] && { echo "$name: done already"; return; }
  echo "$name: start $(date -u +%FT%TZ)"
  /usr/bin/time -f "$name: %e s wall" .venv/bin/sweeper train --task "$1" --method "$2" --hparams paper --preset paper \
    --seeds 2 --seed 21 --no-record --quiet --checkpoint "$out/$name.ckpt.npz" --out "$out/$name.json"
}
for row in ${REPRO_TASKS:-hopper:baseline hopper:outer-lr breakout:baseline}; do
  run "${row%%:*}" "${row##*:}"
done
