#!/usr/bin/env bash
# The Crazyflie results of docs/crazyflie.md, one training seed after the other:
#   quad-mj train profile=PROFILE seed=S out=RUNS/sS               (the profile's phases; resumable;
#                                                                   PROFILE: crazyflie_robust, or
#                                                                   crazyflie_wide for L2F's wide starts)
#   quad-mj eval checkpoint=RUNS/sS suite=robust                   (the held-out robustness suite)
#   quad-mj crosscheck checkpoint=RUNS/sS sim=l2f ...              (L2F's starts, and hover motors;
#                                                                   skipped without pip install quad_mj[l2f])
# then: python benchmarks/robust_report.py RUNS --recipe PROFILE --json docs/results/crazyflie.json
#       (crazyflie_wide: docs/results/crazyflie_wide.json)
# Usage: bash experiments/recipes/crazyflie_robust.sh [RUNS=runs/cf_robust] [SEED ...=1 2 3 4 5]
#        PROFILE=crazyflie_wide CROSSCHECK_SEEDS=1,2,3 bash experiments/recipes/crazyflie_robust.sh runs/cf_wide 1 2 3 4
#        (CROSSCHECK_SEEDS: also fly 100 starts of each of these seeds of L2F's sampler, in RUNS/sS/l2f_seedL)
# Each seed takes up to 15 minutes of training on 2 cores (crazyflie_wide: 31); run nothing else
# beside it if the wall times are to be reported.
set -euo pipefail
RUNS=${1:-runs/cf_robust}
shift $(( $# < 1 ? $# : 1 ))
SEEDS=${*:-1 2 3 4 5}
QUAD_MJ=${QUAD_MJ:-quad-mj}
CROSSCHECK_SEEDS=${CROSSCHECK_SEEDS:-}
PYTHON=${PYTHON:-python}
for S in $SEEDS; do
  OUT="$RUNS/s$S"
  "$QUAD_MJ" train --quiet profile="${PROFILE:-crazyflie_robust}" seed="$S" out="$OUT"
  "$QUAD_MJ" eval checkpoint="$OUT" suite=robust record=false out="$OUT/robust_suite"
  if "$PYTHON" -c "import l2f" 2>/dev/null; then
    "$QUAD_MJ" crosscheck checkpoint="$OUT" sim=l2f episodes=100 record=false out="$OUT/l2f"
    "$QUAD_MJ" crosscheck checkpoint="$OUT" sim=l2f episodes=100 start_motors=hover record=false out="$OUT/l2f_hover"
    for L in ${CROSSCHECK_SEEDS//,/ }; do   # more of L2F's starts: its sampler's seed L
      "$QUAD_MJ" crosscheck checkpoint="$OUT" sim=l2f episodes=100 seed="$L" compare=false record=false out="$OUT/l2f_seed$L"
    done
  else
    echo "crazyflie_robust.sh: no l2f package, crosscheck skipped (pip install 'quad_mj[l2f]')"
  fi
done
