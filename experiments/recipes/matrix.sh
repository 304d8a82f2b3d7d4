#!/usr/bin/env bash
# The algorithm x stage matrix (docs/results.md): DDPG, TD3, SAC, PPO x Stage 1 (hover, profile
# fast), Stage 2 (pitch, fast_pitch), Stage 3 (goal3d, fast3d), seeds 0-4: one command line per
# cell, `quad-mj train algo=A task=T profile=P seed=S`, then the stage criterion on held-out seeds
# (benchmarks/matrix_cell.py -> RUN/criterion.json). PARALLEL cells run at a time (each uses up to
# two processes with collector.backend=async). Resumable: a cell with criterion.json is skipped, a
# cell with a checkpoint resumes.
# Usage: bash experiments/recipes/matrix.sh [OUT=runs/matrix] [PARALLEL=1] [STAGES="hover pitch goal3d"] [ALGOS="ddpg td3 sac ppo"] [SEEDS="0 1 2 3 4"]
# Then:  python benchmarks/matrix_report.py OUT --json docs/results/matrix.json --img docs/img && python docs/results/render.py
set -euo pipefail
OUT=${1:-runs/matrix}
PARALLEL=${2:-1}
STAGES=${3:-"hover pitch goal3d"}
ALGOS=${4:-"ddpg td3 sac ppo"}
SEEDS=${5:-"0 1 2 3 4"}
QUAD_MJ=${QUAD_MJ:-quad-mj}
PYTHON=${PYTHON:-python}
export OUT QUAD_MJ PYTHON
mkdir -p "$OUT"
for task in $STAGES; do for algo in $ALGOS; do for seed in $SEEDS; do echo "$task $algo $seed"; done; done; done |
  xargs -P "$PARALLEL" -L 1 bash -c '
    task=$0; algo=$1; seed=$2
    case $task in hover) profile=fast;; pitch) profile=fast_pitch;; goal3d) profile=fast3d;; esac
    run=$OUT/$task/${algo}_s$seed
    if [ -f "$run/criterion.json" ]; then echo "skip $run (done)"; exit 0; fi
    mkdir -p "$OUT/$task"
    resume=false; [ -f "$run/checkpoint.pt" ] && resume=true
    "$QUAD_MJ" train --quiet algo=$algo task=$task profile=$profile seed=$seed out=$run resume=$resume > "$run.log" 2>&1
    "$PYTHON" benchmarks/matrix_cell.py "$run" | tee -a "$run.log"'
