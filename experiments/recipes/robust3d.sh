#!/usr/bin/env bash
# Sim-to-real training (docs/sim2real.md): PPO on goal3d with the Stage 3 profile (fast3d) in three
# phases, each warm-started from the last (init_from), then the held-out robustness suite and the
# nominal suite on the best policy.
#   1. OUT/nominal: the nominal plant, trained on past the Stage 3 criterion;
#   2. OUT/adapt:   every training drone under the sim2real conditions (plants randomized within
#                   the documented ranges, sensor noise, bias and latency, action latency, motor
#                   noise, wind, pushes), full-distance goals, a thrust channel of hover x (1 +- 0.3)
#                   (env.alpha_thrust: room for a +20 % mass) and 30 % of the roll and pitch torque
#                   scale (network.action_limit; fast3d: 20 %), of which a centre-of-mass offset and
#                   rotor mismatch take a share;
#   3. OUT:         as 2, observing the integral of the position error as well (env.error_integral;
#                   its input weights start at zero, so the policy starts as phase 2 left it).
# From scratch under the conditions every setting tried crashed in every evaluation for 2-10
# minutes (docs/sim2real.md, "What was tried").
# Usage: bash experiments/recipes/robust3d.sh [OUT=runs/robust/ppo_s0] [SEED=0] [extra overrides...]
set -euo pipefail
OUT=${1:-runs/robust/ppo_s0}
SEED=${2:-0}
shift $(( $# < 2 ? $# : 2 ))
source "$(dirname "${BASH_SOURCE[0]}")/robust_phases.sh"
ROBUST=(env.sim2real=sim2real env.alpha_thrust=0.3 "network.action_limit=[1.0,0.3,0.3,0.2]" train.curriculum=null)
mkdir -p "$OUT"
phase "$OUT/nominal" 4 "$@"
phase "$OUT/adapt" 10 init_from="$OUT/nominal" "${ROBUST[@]}" "$@"
phase "$OUT" 12 init_from="$OUT/adapt" "${ROBUST[@]}" env.error_integral=0.5 "$@"
suites "$OUT"
