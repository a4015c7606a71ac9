#!/usr/bin/env bash
# Issue 32, items 3 and 4: the activation (the piece of gymnax-blines' PPO that moved this trainer off
# breakout's plateau, benchmarks/README.md "Breakout against gymnax-blines") on the paper's rows, ReLU
# against SiLU (the default before), each run explicit about its activation whatever the default is.
# One process per run on the cores it is given (SWEEPER_XLA_CPU_CORE=N pins it to one); every run
# checkpoints, so re-running resumes; a run whose JSON is there is skipped.
#
#   bash benchmarks/activation.sh                       # every run below, in order
#   bash benchmarks/activation.sh breakout-2M-relu ...  # just those
#
# Runs (RUN: task, budget, seeds, activation -> output):
#   breakout-2M-relu, breakout-2M-silu-23   the paper's breakout row at 2M (the silu seeds 21-22 are
#                                           peers/stoix/breakout/ours.json, the defaults of 2026-12-17)
#   stoix-breakout-relu                     Stoix 083b6d5's ff_ppo with ReLU torsos, same row, 2M, seeds 21-22
#   {asterix,freeway,space_invaders}-2M-{relu,silu}   the other MinAtar rows at 2M, seeds 21-22
#   hopper-1M-silu-23, hopper-1M-relu, game_2048-1M-relu   the other suites at 1M (4 seeds; beside
#                                           peers/stoix/<task>/ours*.json, the silu runs of 2026-12-17)
#   breakout-1e7-relu                       the paper's breakout row at 1e7, seeds 21-22 (beside
#                                           repro/breakout_baseline_library-defaults.json, silu)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$(pwd)"
stoix="benchmarks/results/peers/stoix"
act="benchmarks/results/activation"
mkdir -p "$act"

train() {  # out task timesteps seeds first activation
  local out="$1" task="$2" steps="$3" seeds="$4" first="$5" activation="$6"
  [ -f "$out" ] && { echo "$(basename "$out"): done already"; return; }
  echo "$out: start $(date -u +%FT%TZ)"
  local t0=$SECONDS
  .venv/bin/sweeper train --task "$task" --method baseline --hparams paper --preset paper --timesteps "$steps" \
    --seeds "$seeds" --seed "$first" --set activation="$activation" --no-record --quiet \
    --checkpoint "$out.ckpt.npz" --out "$out"
  rm -f "$out.ckpt.npz"
  echo "$out: $((SECONDS - t0)) s"
}

run() {
  case "$1" in
    breakout-2M-relu) train "$stoix/breakout/ours_relu.json" breakout 2000000 4 21 relu ;;
    breakout-2M-silu-23) train "$stoix/breakout/ours_s23.json" breakout 2000000 2 23 silu ;;
    stoix-breakout-relu)
      STOIX_SETS="--set network.actor_network.pre_torso.activation=relu --set network.critic_network.pre_torso.activation=relu"
      for seed in 21 22; do
        f="$stoix/breakout/stoix_relu_s$seed.json"
        [ -f "$f" ] && { echo "$(basename "$f"): done already"; continue; }
        echo "$f: start $(date -u +%FT%TZ)"
        .venv-stoix/bin/python benchmarks/peers/stoix/stoix_ppo.py --task breakout --seed "$seed" --timesteps 2000000 \
          --stoix-src "${STOIX_SRC:-$ROOT/.stoix-src}" $STOIX_SETS --out "$f"
      done ;;
    asterix-2M-relu|freeway-2M-relu|space_invaders-2M-relu|asterix-2M-silu|freeway-2M-silu|space_invaders-2M-silu)
      local task="${1%%-2M-*}" a="${1##*-2M-}"
      train "$act/${task}_2M_$a.json" "$task" 2000000 2 21 "$a" ;;
    hopper-1M-silu-23) train "$stoix/hopper/ours_s23.json" hopper 1000000 2 23 silu ;;
    hopper-1M-relu) train "$stoix/hopper/ours_relu.json" hopper 1000000 4 21 relu ;;
    game_2048-1M-relu) train "$stoix/game_2048/ours_relu.json" game_2048 1000000 4 21 relu ;;
    breakout-1e7-relu) train "benchmarks/results/repro/breakout_baseline_relu.json" breakout 10000000 2 21 relu ;;
    *) echo "activation.sh: unknown run '$1' (see the list at the top of this file)" >&2; exit 2 ;;
  esac
}

ALL="breakout-2M-relu breakout-2M-silu-23 stoix-breakout-relu asterix-2M-relu asterix-2M-silu freeway-2M-relu
freeway-2M-silu space_invaders-2M-relu space_invaders-2M-silu hopper-1M-silu-23 hopper-1M-relu game_2048-1M-relu
breakout-1e7-relu"
for r in ${@:-$ALL}; do run "$r"; done
