#!/usr/bin/env bash
# A robust policy and its two suites: a thin wrapper of
#   quad-mj train profile=PROFILE seed=SEED out=OUT
# (the phases, each warm-started from the one before, are the profile's `phases`:
# experiments/profile/robust3d.yaml for the Table I airframe, crazyflie_robust.yaml for the
# Crazyflie; OUT holds a copy of the last phase's best policy), then the held-out robustness suite
# and the nominal suite on that policy. The same line continues a killed run.
# Usage: bash experiments/recipes/robust3d_ramp.sh [OUT=runs/robust_ramp/ppo_s0] [SEED=0] [extra overrides...]
#        PROFILE=crazyflie_robust bash experiments/recipes/robust3d_ramp.sh runs/cf_robust/s0 0
set -euo pipefail
OUT=${1:-runs/robust_ramp/ppo_s0}
SEED=${2:-0}
shift $(( $# < 2 ? $# : 2 ))
QUAD_MJ=${QUAD_MJ:-quad-mj}
"$QUAD_MJ" train --quiet profile="${PROFILE:-robust3d}" seed="$SEED" out="$OUT" "$@"
"$QUAD_MJ" eval checkpoint="$OUT" suite=robust out="$OUT/robust_suite"
"$QUAD_MJ" eval checkpoint="$OUT" task=goal3d episodes=100 seed=777 out="$OUT/nominal_suite" record=false
