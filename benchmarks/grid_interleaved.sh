#!/usr/bin/env bash
# A CPU's answer to "how many grid points per program": the 40-point outer-lr grid on breakout at
# the smoke budget, three ways interleaved so that the machine's drift falls on all of them:
# (b) one point after another, (a) `--chunk auto` (as `sweeper grid` chooses it), (a) `--chunk 40`
# (the whole grid in one program). REPEATS rounds (default 2). Each run is a fresh process with the
# compilation cache off (benchmarks/grid_batching.py). Results: benchmarks/results/grid_interleaved/.
set -euo pipefail
cd "$(dirname "$0")/.."
out=benchmarks/results/grid_interleaved
mkdir -p "$out"
for rep in $(seq 1 "${REPEATS:-2}"); do
  for way in b auto 40; do
    if [ "$way" = b ]; then args=(--ways b); else args=(--ways a --chunk "$way"); fi
    .venv/bin/python benchmarks/grid_batching.py --points 40 --preset smoke "${args[@]}" --out "$out/${way}_$rep.json" \
      | grep "wall [0-9]" | sed "s/^/round $rep, $way: /"
  done
done
