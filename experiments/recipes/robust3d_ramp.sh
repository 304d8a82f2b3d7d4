#!/usr/bin/env bash
# Sim-to-real training with a curriculum on the conditions (docs/sim2real.md): a thin wrapper of
#   quad-mj train profile=robust3d seed=SEED out=OUT
# (the four phases, each warm-started from the one before, are experiments/profile/robust3d.yaml's
# `phases`: OUT/nominal, OUT/robust, OUT/decide25ms, OUT/decide10ms; OUT holds a copy of the last
# one's best policy), then the held-out robustness suite and the nominal suite on that policy.
# The same line continues a killed run: finished phases are skipped, the interrupted one resumes.
# Usage: bash experiments/recipes/robust3d_ramp.sh [OUT=runs/robust_ramp/ppo_s0] [SEED=0] [extra overrides...]
# (the extra overrides apply to every phase, after its own; the phases' time caps and the ramp,
# once the MINUTES and RAMP arguments, are in the profile.)
set -euo pipefail
OUT=${1:-runs/robust_ramp/ppo_s0}
SEED=${2:-0}
shift $(( $# < 2 ? $# : 2 ))
source "$(dirname "${BASH_SOURCE[0]}")/robust_phases.sh"
"$QUAD_MJ" train --quiet profile=robust3d seed="$SEED" out="$OUT" "$@"
suites "$OUT"
