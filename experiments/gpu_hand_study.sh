#!/usr/bin/env bash
# The full-budget hand study on one GPU: 3 seeds x (ihrl, flat SAC+HER) of hand_gpu_4goals,
# six trials at once through Ray Tune, each with a sixth of the GPU and two CPU cores.
# Needs the project installed with its mujoco and sweep extras and a CUDA build of torch;
# nothing in `make test` runs it. Usage: bash experiments/gpu_hand_study.sh [OUT]
set -euo pipefail
out="${1:-runs/hand_gpu}"
ihrl sweep hand_gpu_4goals --seeds 3 --methods ihrl flat_her --adapt-steps 2000 \
  --engine ray --cpus-per-trial 2 --gpus-per-trial 0.16 \
  --out "$out" --results docs/results/sweep_hand_gpu.json
