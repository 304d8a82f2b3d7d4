#!/usr/bin/env bash
# Stage 2 (pitch), profile fast_pitch: SAC, TD3, DDPG x {warm start from Stage 1, scratch} x
# seeds 0, 1, 2, PARALLEL runs at a time, each for MINUTES of training.
# Warm starts read runs/stage1_fast/<algo>_s<seed> (experiments/recipes/stage1_fast.sh).
# Usage: bash experiments/recipes/stage2_fast.sh [OUT=runs/stage2] [PARALLEL=2] [MINUTES=30] [STAGE1=runs/stage1_fast]
# Then:  quad-mj plot OUT/warm out=OUT/stage2_warm_curves.png x=wall_time
#        quad-mj plot OUT/scratch out=OUT/stage2_scratch_curves.png x=wall_time
set -euo pipefail
OUT=${1:-runs/stage2}
PARALLEL=${2:-2}
MINUTES=${3:-30}
STAGE1=${4:-runs/stage1_fast}
QUAD_MJ=${QUAD_MJ:-quad-mj}
mkdir -p "$OUT/warm" "$OUT/scratch"
for seed in 0 1 2; do for algo in sac ddpg td3; do for init in warm scratch; do
  echo "$algo $seed $init"; done; done; done |
  xargs -P "$PARALLEL" -L 1 bash -c '
    algo=$1; seed=$2; init=$3; run='"$OUT"'/$init/${algo}_s$seed
    extra=(); [ "$init" = warm ] && extra=(init_from='"$STAGE1"'/${algo}_s$seed)
    "$0" train algo=$algo task=pitch profile=fast_pitch seed=$seed out=$run \
        train.max_minutes='"$MINUTES"' train.progress=false "${extra[@]}" > $run.log 2>&1
    tail -n 1 $run.log' "$QUAD_MJ"
