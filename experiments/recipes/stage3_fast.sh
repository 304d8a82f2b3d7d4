#!/usr/bin/env bash
# Stage 3 (goal3d): PPO, profile fast3d (stops at the criterion, at most 20 minutes), then the criterion on 100 held-out goals.
# Usage: bash experiments/recipes/stage3_fast.sh [OUT=runs/stage3/ppo_s0] [ALGO=ppo] [SEED=0] [extra overrides...]
set -euo pipefail
OUT=${1:-runs/stage3/ppo_s0}
ALGO=${2:-ppo}
SEED=${3:-0}
shift $(( $# < 3 ? $# : 3 ))
QUAD_MJ=${QUAD_MJ:-quad-mj}
PYTHON=${PYTHON:-python}
mkdir -p "$(dirname "$OUT")"
"$QUAD_MJ" train algo="$ALGO" task=goal3d profile=fast3d seed="$SEED" out="$OUT" "$@"
"$PYTHON" benchmarks/stage3_eval.py "$OUT" --episodes 100 --seed 1000 --json "$OUT/stage3_eval.json"
