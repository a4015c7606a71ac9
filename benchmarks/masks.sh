#!/usr/bin/env bash
# Jumanji action masks on and off (the library default is off), with the paper's rows at 1M
# transitions per agent (2 seeds, 10 evaluations of 32 episodes, final 128 episodes), and snake
# again with the 64 x 128 batch shape that learns at this budget (benchmarks/README.md, "Snake").
# Results: benchmarks/results/masks/<variant>/learning.json; the table is in benchmarks/README.md.
set -euo pipefail
cd "$(dirname "$0")/.."
out=benchmarks/results/masks
for masks in true false; do
  .venv/bin/python benchmarks/learning.py --tasks game_2048 maze snake --timesteps 1000000 --evals 10 \
    --set action_masks=$masks --out "$out/paper_masks_$masks"
  .venv/bin/python benchmarks/learning.py --tasks snake --timesteps 1000000 --evals 10 --set action_masks=$masks \
    --set num_envs=64 --set rollout_length=128 --out "$out/snake64x128_masks_$masks"
done
