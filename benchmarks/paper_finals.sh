#!/usr/bin/env bash
# Issue 33, items 3-4: the paper's comparison without its tuning, run here. For each (task, method)
# in ROWS: `sweeper final --hparams paper` (the paper's published base row and the method's
# published optimum, studies/reference.py), SEEDS fresh agents at the paper preset (1e7 steps,
# 20 x 128-episode evaluations, 1280 final episodes), priced with `sweeper plan` first; plan and
# actual wall time go to timings.tsv. Resumable across sessions and machines:
#
# * the work storage is data/paper_finals.db; when it is missing and a published export is there
#   (benchmarks/results/paper_finals/finals.db), that export is imported first, so a fresh clone
#   continues where the last published run stopped;
# * a job killed mid-run resumes from its checkpoint (SWEEPER_JOB_CHECKPOINTS, data/job-checkpoints);
# * after every (task, method) the storage is exported to finals.db (through a temporary file), so
#   committing that one file publishes everything finished; `sweeper report --finals paper` on it
#   draws the paper's figures.
#
#   bash benchmarks/paper_finals.sh                         # every row below, in order
#   ROWS="maze:baseline maze:outer-lr" bash benchmarks/paper_finals.sh
#   SEEDS=4 WORKERS=2 bash benchmarks/paper_finals.sh       # the defaults
#   bash benchmarks/paper_finals.sh report                  # only the report of what is stored
#   PRESET=smoke PAPER_FINALS_OUT=/tmp/pf PAPER_FINALS_STORAGE=/tmp/pf.db ROWS=maze:baseline bash benchmarks/paper_finals.sh
#                                                           # a check of the script in minutes
#
# Rows: the issue's five tasks (cheaper Jumanji first), baseline and outer-LR, then outer-Nesterov
# and biased initialisation. On a GPU: WORKERS=auto. A row already in timings.tsv is skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${PAPER_FINALS_OUT:-benchmarks/results/paper_finals}
PRESET=${PRESET:-paper}
WORK=${PAPER_FINALS_STORAGE:-data/paper_finals.db}
SEEDS=${SEEDS:-4}
WORKERS=${WORKERS:-2}
ROWS=${ROWS:-"maze:baseline maze:outer-lr game_2048:baseline game_2048:outer-lr hopper:baseline hopper:outer-lr
walker2d:baseline walker2d:outer-lr halfcheetah:baseline halfcheetah:outer-lr
maze:outer-nesterov game_2048:outer-nesterov hopper:outer-nesterov walker2d:outer-nesterov halfcheetah:outer-nesterov
maze:biased-init game_2048:biased-init hopper:biased-init walker2d:biased-init halfcheetah:biased-init"}
SWEEPER=.venv/bin/sweeper
[ -x "$SWEEPER" ] || { echo "paper_finals.sh: the project's venv is missing: run 'make install' first" >&2; exit 2; }
mkdir -p "$OUT" "$(dirname "$WORK")" data/job-checkpoints
export SWEEPER_JOB_CHECKPOINTS=data/job-checkpoints
STORAGE="sqlite:///$WORK"

publish() {  # the storage as one file a reader can import (through a temporary file)
  rm -f "$OUT/.finals.db.new"
  "$SWEEPER" export "$OUT/.finals.db.new" --storage "$STORAGE" >/dev/null
  mv "$OUT/.finals.db.new" "$OUT/finals.db"
}

report() {
  "$SWEEPER" report --storage "$STORAGE" --finals paper --bounds paper --out "$OUT/report"
}

if [ ! -f "$WORK" ] && [ -f "$OUT/finals.db" ]; then
  echo "importing the published finals ($OUT/finals.db) into $WORK"
  "$SWEEPER" import "$OUT/finals.db" --storage "$STORAGE"
fi
[ "${1:-}" = report ] && { report; exit 0; }

[ -f "$OUT/timings.tsv" ] || printf 'task\tmethod\tseeds\tworkers\tplan_s\tactual_s\tfinished\n' > "$OUT/timings.tsv"
for row in $ROWS; do
  task="${row%%:*}" method="${row##*:}"
  if grep -qP "^$task\t$method\t$SEEDS\t" "$OUT/timings.tsv"; then echo "$task / $method: done already"; continue; fi
  plan=$("$SWEEPER" plan --task "$task" --hparams paper --method "$method" --seeds "$SEEDS" --preset "$PRESET" \
    --workers "$WORKERS" --json | .venv/bin/python -c 'import json, sys; print(round(json.load(sys.stdin)["wall_seconds"]))')
  echo "$task / $method: $SEEDS agents, plan ${plan} s, start $(date -u +%FT%TZ)"
  t0=$SECONDS
  "$SWEEPER" final --task "$task" --hparams paper --method "$method" --seeds "$SEEDS" --preset "$PRESET" \
    --storage "$STORAGE" --workers "$WORKERS" --yes --quiet
  actual=$((SECONDS - t0))
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$task" "$method" "$SEEDS" "$WORKERS" "$plan" "$actual" \
    "$(date -u +%FT%TZ)" >> "$OUT/timings.tsv"
  echo "$task / $method: ${actual} s (plan ${plan} s)"
  publish
done
report
