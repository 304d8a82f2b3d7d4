#!/usr/bin/env bash
# Stage 1 (hover), fast profile: DDPG, TD3, SAC, PPO x seeds 0, 1, 2, two runs at a time.
# Usage: bash experiments/recipes/stage1_fast.sh [OUT=runs/stage1_fast] [PARALLEL=2]
# Then:  quad-mj plot OUT out=OUT/stage1_curves.png
set -euo pipefail
OUT=${1:-runs/stage1_fast}
PARALLEL=${2:-2}
QUAD_MJ=${QUAD_MJ:-quad-mj}
mkdir -p "$OUT"
for seed in 0 1 2; do for algo in sac td3 ddpg ppo; do echo "$algo $seed"; done; done |
  xargs -P "$PARALLEL" -L 1 bash -c '"$0" train algo=$1 task=hover profile=fast seed=$2 \
      out='"$OUT"'/${1}_s${2} train.progress=false > '"$OUT"'/${1}_s${2}.log 2>&1; \
      tail -n 1 '"$OUT"'/${1}_s${2}.log' "$QUAD_MJ"
