#!/usr/bin/env bash
# The GPU benchmark run, for a machine with one GPU, in under 8 minutes (GPU_BENCH_SECONDS, default 470 s):
#   1. the device: nvidia-smi -L, jax.devices();
#   2. scaling.py on breakout and on hopper with 4, 160 and 400 agents in one program (64 envs x 128 steps,
#      4 epochs x 8 minibatches, MLP 2x256 SiLU): env steps/s and compile time per agent count;
#   3. grid_batching.py: a 40-point outer-LR grid x 4 seeds at the smoke preset on breakout, batched (a) against
#      sequential in one process (b) and one process per configuration (c), (c) measured on 3 processes and
#      extrapolated to 40 (40 processes would take about 40 x (start-up + compile), minutes on their own).
# Results (JSON, and the logs with the markdown tables) go to benchmarks/results/gpu/ (GPU_BENCH_OUT).
#
# Budgets, set for an H100 from rejax's numbers on an A100 (breakout about 5M aggregate env steps/s with 300
# agents, hopper about 1.25M): breakout 393,216 steps per agent (48 iterations; 400 agents x 393k at 5M/s is
# about 31 s), hopper 131,072 (16 iterations; 400 agents at 1.25M/s about 42 s). --row-seconds 40 lowers a
# row's steps when the previous row's throughput says it would train longer (a slower trainer than rejax's).
# Each step runs under `timeout` within what is left of the budget; scaling.py and grid_batching.py write their
# JSON after every row / way, so a step stopped at its limit keeps what it finished.
#
#     bash benchmarks/gpu.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[ -x .venv/bin/python ] || make install
PY=.venv/bin/python
OUT=${GPU_BENCH_OUT:-benchmarks/results/gpu}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
BUDGET=${GPU_BENCH_SECONDS:-470}
FAILED=()

# step NAME CAP_SECONDS COMMAND...: run COMMAND for at most min(CAP, what is left of the budget), log in $OUT/NAME.log
step() {
    local name=$1 cap=$2 left rc=0
    shift 2
    left=$(( BUDGET - SECONDS ))
    (( cap > left )) && cap=$left
    if (( cap < 30 )); then
        echo "== $name: skipped, ${left} s left of the ${BUDGET} s budget" | tee "$OUT/$name.log"
        FAILED+=("$name (skipped)")
        return 0
    fi
    echo "== $name (at most ${cap} s; ${SECONDS} s elapsed): $*"
    timeout --kill-after=10 "$cap" "$@" 2>&1 | tee "$OUT/$name.log" || rc=$?
    if (( rc == 124 || rc == 137 )); then
        echo "== $name: stopped at its ${cap} s limit; the rows it finished are in its JSON"
        FAILED+=("$name (time limit)")
    elif (( rc != 0 )); then
        echo "== $name: failed with exit code $rc (log: $OUT/$name.log)"
        FAILED+=("$name (exit $rc)")
    fi
}

echo "== device"
{
    if command -v nvidia-smi >/dev/null 2>&1; then nvidia-smi -L; else echo "nvidia-smi: not found"; fi
    "$PY" -c 'import jax, jaxlib; print("jax", jax.__version__, "jaxlib", jaxlib.__version__, "backend", jax.default_backend()); print("devices", jax.devices())'
} 2>&1 | tee "$OUT/device.txt"
if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1 && grep -q "backend cpu" "$OUT/device.txt"; then
    echo "error: this machine has an NVIDIA GPU but JAX runs on the CPU: make install installs jaxlib without CUDA" >&2
    echo "(pyproject pins jax/jaxlib 0.10.2); install the CUDA plugin of the same version into .venv, e.g." >&2
    echo "  .venv/bin/pip install 'jax[cuda12]==0.10.2'   (or GPU_BENCH_ALLOW_CPU=1 to run on the CPU anyway)" >&2
    [ "${GPU_BENCH_ALLOW_CPU:-0}" = 1 ] || exit 1
fi

step scaling_breakout 150 "$PY" benchmarks/scaling.py --task breakout --agents 4 160 400 \
    --timesteps 393216 --row-seconds 40 --out "$OUT/scaling_breakout.json"
step scaling_hopper 180 "$PY" benchmarks/scaling.py --task hopper --agents 4 160 400 \
    --timesteps 131072 --row-seconds 40 --out "$OUT/scaling_hopper.json"
step grid_batching 200 "$PY" benchmarks/grid_batching.py --task breakout --points 40 --preset smoke \
    --process-points 3 --out "$OUT/grid_batching_breakout.json"

echo "== done in ${SECONDS} s; results in $OUT:"
ls -l "$OUT"
if (( ${#FAILED[@]} )); then
    echo "incomplete: ${FAILED[*]}"
    exit 1
fi
