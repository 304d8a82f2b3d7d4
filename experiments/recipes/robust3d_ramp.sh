#!/usr/bin/env bash
# Sim-to-real training with a curriculum on the conditions (docs/sim2real.md): PPO on goal3d with
# the Stage 3 profile (fast3d) in two phases, the second warm-started from the first (init_from),
# then the held-out robustness suite and the nominal suite on the best policy.
#   1. OUT/nominal: the nominal plant, trained on past the Stage 3 criterion;
#   2. OUT:         every training drone under the sim2real conditions, ramped from none (the
#                   nominal plant, exact sensors, no wind) to the full preset over RAMP decisions
#                   (train.conditions_curriculum; latencies are on from the start), observing the
#                   integral of the position error (env.error_integral, growing only within 0.3 m of
#                   the goal: env.error_integral_radius; the actor's input weights for it start as
#                   1.0/s times its position-error ones, a PI prior: train.init_integral_gain),
#                   full-distance goals, a thrust channel of hover x (1 +- 0.8) (a drone of
#                   mass x 1.2 and c_t x 0.9 needs 1.33 x the nominal hover thrust; at +- 0.5 the
#                   channel left it 1.5), 40 % of the roll and pitch and 30 % of the yaw torque
#                   scale, and the warm-started actor's mean rows scaled so that it first
#                   commands what the nominal one did (train.init_rescale), and PPO's learning
#                   rate at 3e-4 (optim.lr; the nominal phase keeps fast3d's 1e-3).
#                   docs/sim2real.md, run (G): 79 % of the robustness suite held, 3 % crashed
#                   (seed 0, 20 minutes; seed 1: 67 % / 5 %); at alpha_T 0.5, run (F): 73 % / 3 % (seed 1: 52 % / 5 %);
#                   at lr 1e-3, run (C): 60 % / 4 % (seed 1: 61 % / 6 %); with the integral's
#                   weights at zero as well, run (B): 46 % / 6 %; with robust3d.sh's alpha_T 0.3
#                   and 30 % torque, and no rescale either, run (A): 15 % / 28 %.
# Usage: bash experiments/recipes/robust3d_ramp.sh [OUT=runs/robust_ramp/ppo_s0] [SEED=0] [MINUTES=20] [RAMP=3000000] [extra overrides...]
set -euo pipefail
OUT=${1:-runs/robust_ramp/ppo_s0}
SEED=${2:-0}
MINUTES=${3:-20}
RAMP=${4:-3000000}
shift $(( $# < 4 ? $# : 4 ))
source "$(dirname "${BASH_SOURCE[0]}")/robust_phases.sh"
ROBUST=(env.sim2real=sim2real env.alpha_thrust=0.8 "network.action_limit=[1.0,0.4,0.4,0.3]" train.init_rescale=true
        train.curriculum=null env.error_integral=0.5 env.error_integral_radius=0.3 train.init_integral_gain=1.0 optim.lr=3e-4
        "train.conditions_curriculum={scale_from: 0.0, env_steps: $RAMP}")
mkdir -p "$OUT"
phase "$OUT/nominal" 4 "$@"
phase "$OUT" "$MINUTES" init_from="$OUT/nominal" "${ROBUST[@]}" "$@"
suites "$OUT"
