"""The speed table of issue 13 in one run: env decisions/s (N = 32, 128, 1024, k = 10) and
single-env steps/s, each against raw MuJoCo stepping of the same model; updates/s of each
algorithm against a hand-written PyTorch update of the same networks and batch; end-to-end
training decisions/s of the Stage 2 and Stage 3 recipes against ``mujoco.rollout``.

    .venv/bin/python benchmarks/bench_learner.py                     # ~6 min on 2 cores
    .venv/bin/python benchmarks/bench_learner.py sections=learner repeats=3 out=learner.md

The same as ``quad-mj bench`` (benchmarks/bench.py holds the measurements; this script is its
entry point under benchmarks/, next to bench_updates.py, which breaks the learner's speed-ups
down one by one). Every number is a ratio to a baseline run round-robin in the same process:
numbers from a loaded machine are upper bounds, so note what else ran.
"""

import sys

from bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
