"""Slow learning tests: train the fast recipes to their stage criterion (run with -m slow).

    pytest -m slow tests/test_learning.py

Each takes several minutes on 2 CPU cores; they are not part of the default run.
"""

import pytest

from quad_mj.rl.train import load_config, train


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_fast_profile_solves_stage1(tmp_path, algo):
    """Stage 1 criterion: every eval rollout ends within 0.05 m of the goal, no crash."""
    cfg = load_config([f"algo={algo}", "task=hover", "profile=fast", "seed=0", f"out={tmp_path}",
                       "train.max_minutes=15", "train.progress=false", "eval.record=false"])
    summary = train(cfg)
    assert summary["solved_at"] is not None, summary
