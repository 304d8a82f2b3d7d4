#!/usr/bin/env bash
# What each off-policy option on Stage 3 is worth (docs/results.md, "Off-policy options one at a
# time"): fast3d's per_algo block for ALGO (asymmetric critic, observation normalization, [256, 256]
# LayerNorm critics (SAC: [128, 128] without LayerNorm), 3-step returns) trained in full, with each of its options taken out one at a
# time, and with each option the issue list names but the block leaves off put in (an action
# history, larger batches at a lower update-to-data ratio). Every variant trains MINUTES on one
# torch thread (train.threads=1), PARALLEL at a time, so that all of them share the machine
# alike; then benchmarks/matrix_cell.py checks the Stage 3 criterion on the held-out goals
# (seed 777) and benchmarks/ablation_report.py prints the table. Resumable: a variant with
# criterion.json is skipped. Use a tuning seed (10-14), not a matrix seed (0-4).
# Usage: bash experiments/recipes/offpolicy3d_ablation.sh [OUT=runs/ablation3d] [ALGO=ddpg] [SEED=10] [MINUTES=15] [PARALLEL=2]
set -euo pipefail
OUT=${1:-runs/ablation3d}
ALGO=${2:-ddpg}
SEED=${3:-10}
MINUTES=${4:-15}
PARALLEL=${5:-2}
QUAD_MJ=${QUAD_MJ:-quad-mj}
PYTHON=${PYTHON:-python}
export OUT ALGO SEED MINUTES QUAD_MJ PYTHON
mkdir -p "$OUT"
"$PYTHON" -m quad_mj.rl.ablation "$ALGO" |   # one "name overrides..." line per variant of ALGO
  xargs -P "$PARALLEL" -L 1 bash -c '
    run=$OUT/${ALGO}_s${SEED}_$0
    if [ -f "$run/criterion.json" ]; then echo "skip $run (done)"; exit 0; fi
    resume=false; [ -f "$run/checkpoint.pt" ] && resume=true
    "$QUAD_MJ" train --quiet algo=$ALGO task=goal3d profile=fast3d seed=$SEED out=$run resume=$resume \
      train.threads=1 train.max_minutes=$MINUTES "$@" > "$run.log" 2>&1
    "$PYTHON" benchmarks/matrix_cell.py "$run" | tee -a "$run.log"'
"$PYTHON" benchmarks/ablation_report.py "$OUT"
