"""Slow learning tests: each cell of the algorithm x stage matrix that the shipped profiles claim
(docs/results.md), one seed, trained with the cell's own command line and checked on held-out
seeds by the matrix's cell check (benchmarks/matrix_cell.py):

    pytest -m slow tests/test_learning.py

* Stage 1 (hover, profile fast): all 5 rollouts of seed 777 end within 0.05 m, no crash;
* Stage 2 (pitch, profile fast_pitch): the Table II flight from (0, 0, 0) beats the paper's
  final error, time to 0.10 m and 3D RMSE;
* Stage 3 (goal3d, profile fast3d): >= 90 % of 100 goals of seed 777 held, no crash.

On a quiet 2-core machine a Stage 1 cell takes seconds to a minute, Stage 2 one to three
minutes, Stage 3 one to two (PPO), six to ten (DDPG) or 15-19 (TD3, SAC); each is capped by its profile's
train.max_minutes.
"""

import importlib.util
import sys
from pathlib import Path

import pytest

from quad_mj.rl.config import load_config
from quad_mj.rl.train import train

ROOT = Path(__file__).resolve().parents[1]
PROFILES = {"hover": "fast", "pitch": "fast_pitch", "goal3d": "fast3d"}
CLAIMED = ([("hover", algo) for algo in ("ddpg", "td3", "sac", "ppo")]
           + [("pitch", algo) for algo in ("ddpg", "td3", "sac", "ppo")]
           + [("goal3d", algo) for algo in ("ddpg", "td3", "sac", "ppo")])
"""The cells that meet their criterion on at least 4 of 5 seeds in docs/results.md."""


def cell_check():
    spec = importlib.util.spec_from_file_location("matrix_cell", ROOT / "benchmarks" / "matrix_cell.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["matrix_cell"] = module
    spec.loader.exec_module(module)
    return module.check


@pytest.mark.slow
@pytest.mark.parametrize("task, algo", CLAIMED, ids=[f"{t}-{a}" for t, a in CLAIMED])
def test_claimed_cell_meets_its_stage_criterion_on_held_out_seeds(tmp_path, task, algo):
    run = tmp_path / f"{algo}_s0"
    summary = train(load_config([f"algo={algo}", f"task={task}", f"profile={PROFILES[task]}", "seed=0",
                                 f"out={run}", "train.quiet=true", "eval.record=false"]))
    verdict = cell_check()(run)
    assert summary["solved_at"] is not None, summary             # met in training ...
    assert verdict["met"], verdict                                # ... and on the held-out check
