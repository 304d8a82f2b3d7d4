#!/usr/bin/env bash
# The Crazyflie results of docs/crazyflie.md, one training seed after the other:
#   quad-mj train profile=crazyflie_robust seed=S out=RUNS/sS      (the profile's phases; resumable)
#   quad-mj eval checkpoint=RUNS/sS suite=robust                   (the held-out robustness suite)
#   quad-mj crosscheck checkpoint=RUNS/sS sim=l2f ...              (L2F's starts, and hover motors;
#                                                                   skipped without pip install quad_mj[l2f])
# then: python benchmarks/robust_report.py RUNS --recipe crazyflie_robust --json docs/results/crazyflie.json
# Usage: bash experiments/recipes/crazyflie_robust.sh [RUNS=runs/cf_robust] [SEED ...=1 2 3 4 5]
# Each seed takes up to 15 minutes of training on 2 cores; run nothing else beside it if the wall
# times are to be reported.
set -euo pipefail
RUNS=${1:-runs/cf_robust}
shift $(( $# < 1 ? $# : 1 ))
SEEDS=${*:-1 2 3 4 5}
QUAD_MJ=${QUAD_MJ:-quad-mj}
PYTHON=${PYTHON:-python}
for S in $SEEDS; do
  OUT="$RUNS/s$S"
  "$QUAD_MJ" train --quiet profile=crazyflie_robust seed="$S" out="$OUT"
  "$QUAD_MJ" eval checkpoint="$OUT" suite=robust record=false out="$OUT/robust_suite"
  if "$PYTHON" -c "import l2f" 2>/dev/null; then
    "$QUAD_MJ" crosscheck checkpoint="$OUT" sim=l2f episodes=100 record=false out="$OUT/l2f"
    "$QUAD_MJ" crosscheck checkpoint="$OUT" sim=l2f episodes=100 start_motors=hover record=false out="$OUT/l2f_hover"
  else
    echo "crazyflie_robust.sh: no l2f package, crosscheck skipped (pip install 'quad_mj[l2f]')"
  fi
done
