#!/usr/bin/env bash
# Sim-to-real training with a curriculum on the conditions (docs/sim2real.md): PPO on goal3d with
# the Stage 3 profile (fast3d) in four phases, each warm-started from the one before (init_from),
# then the held-out robustness suite and the nominal suite on the best policy.
#   1. OUT/nominal: the nominal plant, trained on past the Stage 3 criterion;
#   2. OUT/robust:  every training drone under the sim2real conditions, ramped from none (the
#                   nominal plant, exact sensors, no wind) to the full preset over RAMP decisions
#                   (train.conditions_curriculum; latencies are on from the start), observing the
#                   integral of the position error (env.error_integral, growing only within 0.3 m of
#                   the goal: env.error_integral_radius; the actor's input weights for it start as
#                   1.0/s times its position-error ones, a PI prior: train.init_integral_gain),
#                   full-distance goals, a thrust channel of hover x (1 +- 0.8) (a drone of
#                   mass x 1.2 and c_t x 0.9 needs 1.33 x the nominal hover thrust; at +- 0.5 the
#                   channel left it 1.5), 80 % of the roll and pitch and 30 % of the yaw torque
#                   scale (the preset's draws need up to 0.53 and 0.22 of it to hold level,
#                   quad_mj.tasks.sim2real.holding_command; at 0.4 two of the suite's plants could not be
#                   held), the warm-started actor's mean rows scaled so that it first commands
#                   what the nominal one did (train.init_rescale), and PPO's learning rate at 3e-4
#                   (optim.lr; the nominal phase keeps fast3d's 1e-3). docs/sim2real.md, run (J):
#                   95 % of the robustness suite held, 1 % crashed (seed 0, 20 minutes; seeds 1-3:
#                   96 / 98 / 97 % held, none crashed).
#   3. OUT/decide25ms: the same conditions in full, deciding every 25 ms instead of 50 ms
#                   (env.action_repeat=5, the discount per decision optim.gamma=0.995 so that the
#                   discount per second stays fast3d's), FAST_MINUTES (15) more. docs/sim2real.md,
#                   run (K): 100 % held, 0 % crashed, 3.2 cm median (seed 0; seeds 1-3: 98 / 100 /
#                   100 % held, 1 / 0 / 0 % crashed).
#   4. OUT:         the same, deciding every 10 ms (env.action_repeat=2, optim.gamma=0.998),
#                   FAST_MINUTES more. docs/sim2real.md, run (L): 99 % held, 1 % crashed, 2.9 cm
#                   median (seed 0; seeds 1-3: 98 / 100 / 100 % held, none crashed, 2.7 / 2.7 /
#                   2.6 cm median: the target of 90 %, no crash, 3 cm).
# Usage: [FAST_MINUTES=15] bash experiments/recipes/robust3d_ramp.sh [OUT=runs/robust_ramp/ppo_s0] [SEED=0] [MINUTES=20] [RAMP=3000000] [extra overrides...]
set -euo pipefail
OUT=${1:-runs/robust_ramp/ppo_s0}
SEED=${2:-0}
MINUTES=${3:-20}
RAMP=${4:-3000000}
FAST_MINUTES=${FAST_MINUTES:-15}
shift $(( $# < 4 ? $# : 4 ))
source "$(dirname "${BASH_SOURCE[0]}")/robust_phases.sh"
CONDITIONS=(env.sim2real=sim2real env.alpha_thrust=0.8 "network.action_limit=[1.0,0.8,0.8,0.3]" train.curriculum=null
            env.error_integral=0.5 env.error_integral_radius=0.3 optim.lr=3e-4)
WARM=(train.init_rescale=true train.init_integral_gain=1.0 "train.conditions_curriculum={scale_from: 0.0, env_steps: $RAMP}")
mkdir -p "$OUT"
phase "$OUT/nominal" 4 "$@"
phase "$OUT/robust" "$MINUTES" init_from="$OUT/nominal" "${CONDITIONS[@]}" "${WARM[@]}" "$@"
phase "$OUT/decide25ms" "$FAST_MINUTES" init_from="$OUT/robust" "${CONDITIONS[@]}" env.action_repeat=5 optim.gamma=0.995 "$@"
phase "$OUT" "$FAST_MINUTES" init_from="$OUT/decide25ms" "${CONDITIONS[@]}" env.action_repeat=2 optim.gamma=0.998 "$@"
suites "$OUT"
