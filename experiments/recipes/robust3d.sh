#!/usr/bin/env bash
# Sim-to-real training (docs/sim2real.md): PPO on goal3d with the Stage 3 profile (fast3d) and the
# sim2real conditions on every training drone (plants randomized within the documented ranges,
# sensor noise, bias and latency, action latency, motor noise, wind, pushes), a thrust channel of
# hover x (1 +- 0.5) for a +-20 % mass error, an integral of the position error in the
# observation (the offset a memoryless policy keeps), a critic that sees the privileged state, and
# half the roll and pitch torque scale as the action limit (fast3d: a fifth), which a centre-of-mass
# offset and rotor mismatch take a share of (docs/sim2real.md).
# Then the held-out robustness suite and the nominal suite on the best policy.
# Usage: bash experiments/recipes/robust3d.sh [OUT=runs/robust/ppo_s0] [SEED=0] [extra overrides...]
set -euo pipefail
OUT=${1:-runs/robust/ppo_s0}
SEED=${2:-0}
shift $(( $# < 2 ? $# : 2 ))
QUAD_MJ=${QUAD_MJ:-quad-mj}
mkdir -p "$(dirname "$OUT")"
resume=false; [ -f "$OUT/checkpoint.pt" ] && resume=true
"$QUAD_MJ" train --quiet algo=ppo task=goal3d profile=fast3d seed="$SEED" out="$OUT" resume=$resume \
  env.sim2real=sim2real env.alpha_thrust=0.5 env.error_integral=0.5 network.asymmetric_critic=true \
  "network.action_limit=[1.0,0.5,0.5,0.2]" train.stop_on_success=false train.max_minutes=10 "$@"
"$QUAD_MJ" eval checkpoint="$OUT" suite=robust out="$OUT/robust_suite"
"$QUAD_MJ" eval checkpoint="$OUT" task=goal3d episodes=100 seed=777 out="$OUT/nominal_suite" record=false
