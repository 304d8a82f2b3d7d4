#!/usr/bin/env bash
# A robust policy and its two suites: a thin wrapper of
#   quad-mj train profile=PROFILE seed=SEED out=OUT
# (the phases, each warm-started from the one before, are the profile's `phases`:
# experiments/profile/robust3d.yaml for the Table I airframe, robust3d_fast.yaml for its
# 15-minute schedule, crazyflie_robust.yaml for the Crazyflie; OUT holds a copy of the last phase's
# best policy), then the held-out robustness suite and the nominal suite on that policy. The same
# line continues a killed run. For several seeds in RUNS/sS, then:
#   python benchmarks/robust_report.py RUNS --recipe robust3d_fast --json docs/results/robust3d_fast.json
# Usage: bash experiments/recipes/robust3d_ramp.sh [OUT=runs/robust_ramp/ppo_s0] [SEED=0] [extra overrides...]
#        PROFILE=robust3d_fast bash experiments/recipes/robust3d_ramp.sh runs/robust3d_fast/s2 2
set -euo pipefail
OUT=${1:-runs/robust_ramp/ppo_s0}
SEED=${2:-0}
shift $(( $# < 2 ? $# : 2 ))
QUAD_MJ=${QUAD_MJ:-quad-mj}
"$QUAD_MJ" train --quiet profile="${PROFILE:-robust3d}" seed="$SEED" out="$OUT" "$@"
"$QUAD_MJ" eval checkpoint="$OUT" suite=robust record=false out="$OUT/robust_suite"   # record=true: one .rrd per flight
"$QUAD_MJ" eval checkpoint="$OUT" task=goal3d episodes=100 seed=777 out="$OUT/nominal_suite" record=false
