#!/usr/bin/env bash
# Jumanji action masks on and off (the library default is off), with the paper's rows at 1M
# transitions per agent (2 seeds, 10 evaluations of 32 episodes, final 128 episodes). Snake's two
# settings at this protocol are in benchmarks/results/snake/ (benchmarks/README.md, "Snake");
# `WITH_SNAKE=1` runs them again here. A task already in a setting's results is not run again.
# Results: benchmarks/results/masks/paper_masks_<setting>/learning.json; the table is in benchmarks/README.md.
set -euo pipefail
cd "$(dirname "$0")/.."
out=benchmarks/results/masks
tasks=(game_2048 maze)
[ "${WITH_SNAKE:-0}" = 1 ] && tasks+=(snake)
for masks in true false; do
  for task in "${tasks[@]}"; do
    file="$out/paper_masks_$masks/learning.json"
    if [ -f "$file" ] && grep -q "\"$task\"" "$file"; then echo "$task, masks=$masks: done already"; continue; fi
    .venv/bin/python benchmarks/learning.py --tasks "$task" --timesteps 1000000 --evals 10 \
      --set action_masks=$masks --out "$out/paper_masks_$masks"
  done
done
