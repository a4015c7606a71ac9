#!/usr/bin/env bash
# Side by side on this machine, in one run: our trainer against rejax (the fastest public JAX PPO),
# same task, batch shape and network, training only (compilation and evaluation excluded).
#   breakout: 4 seeds, 64 envs x 128 steps, 4 epochs x 8 minibatches, 2 x 256 SiLU
#   hopper:   the same with Brax's spring backend and 4 x 256 SiLU
# Each is run on one core (ours: SWEEPER_XLA_CPU_DEVICES=1; rejax: its pool pinned the same way) and
# on every core (ours: one XLA device per core, the default; rejax: XLA's own thread pool).
# rejax lives in its own virtual environment (benchmarks/peers/setup_rejax.sh, pinned versions in
# benchmarks/peers/rejax_freeze.txt), never a dependency of this project.
#   bash benchmarks/vs_rejax.sh [breakout_steps] [hopper_steps]     (defaults 1000000 262144)
# Results: benchmarks/results/vs_rejax/*.json and the table printed at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${1:-1000000}; H=${2:-262144}
out=benchmarks/results/vs_rejax
mkdir -p "$out"
bash benchmarks/peers/setup_rejax.sh
ours() {  # name task steps layers devices
  SWEEPER_COMPILE_CACHE=off SWEEPER_XLA_CPU_DEVICES=$5 .venv/bin/python benchmarks/scaling.py --task "$2" --agents 4 \
    --timesteps "$3" --num-layers "$4" --hidden-size 256 --evals 1 --eval-episodes 2 --out "$out/$1.json" | tail -1
}
peer() {  # name task steps hidden threads
  .venv-rejax/bin/python benchmarks/peers/rejax_ppo.py --task "$2" --seeds 4 --timesteps "$3" --hidden "$4" \
    --threads "$5" | tail -1 | tee "$out/$1.json"
}
ours ours_breakout_1core breakout "$B" 2 1
ours ours_breakout_all breakout "$B" 2 auto
peer rejax_breakout_1core breakout "$B" 256,256 1
peer rejax_breakout_all breakout "$B" 256,256 all
ours ours_hopper_1core hopper "$H" 4 1
ours ours_hopper_all hopper "$H" 4 auto
peer rejax_hopper_1core hopper "$H" 256,256,256,256 1
peer rejax_hopper_all hopper "$H" 256,256,256,256 all
.venv/bin/python - "$out" <<'PY'
import json, sys, pathlib
d = pathlib.Path(sys.argv[1])
def rate(name):
    j = json.loads((d / f"{name}.json").read_text())
    return j["rows"][-1]["steps_per_second"] if "rows" in j else j["steps_per_second"]
print("| task | cores | ours env steps/s | rejax env steps/s | ours / rejax |")
print("|---|---|---|---|---|")
for task in ("breakout", "hopper"):
    for cores in ("1core", "all"):
        o, r = rate(f"ours_{task}_{cores}"), rate(f"rejax_{task}_{cores}")
        print(f"| {task} | {'1' if cores == '1core' else 'all'} | {o:,.0f} | {r:,.0f} | {o / r:.2f}x |")
PY
