"""Slow learning tests: train the fast recipes to their stage criterion (run with -m slow).

    pytest -m slow tests/test_learning.py

Each takes several minutes (Stage 3: half an hour) on 2 CPU cores; they are not part of the
default run.
"""

import pytest

from quad_mj.rl.config import load_config
from quad_mj.rl.train import train


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_fast_profile_solves_stage1(tmp_path, algo):
    """Stage 1 criterion: every eval rollout ends within 0.05 m of the goal, no crash."""
    cfg = load_config([f"algo={algo}", "task=hover", "profile=fast", "seed=0", f"out={tmp_path}",
                       "train.max_minutes=15", "train.progress=false", "eval.record=false"])
    summary = train(cfg)
    assert summary["solved_at"] is not None, summary


STAGE2_ALGO = "td3"
STAGE3_ALGO = "ppo"


@pytest.mark.slow
def test_fast_pitch_recipe_beats_table2(tmp_path):
    """Stage 2 criterion: the best policy's Table II flight from (0, 0, 0) ends closer than
    0.054 m, reaches 0.10 m before 13.305 s and has a 3D RMSE below 0.562 m (the paper's SAC)."""
    from quad_mj.evaluation import beats_table2, nominal_pitch_flight
    from quad_mj.rl.checkpoint import load_policy, run_task

    cfg = load_config([f"algo={STAGE2_ALGO}", "task=pitch", "profile=fast_pitch", "seed=0",
                       f"out={tmp_path}", "train.max_minutes=10", "train.progress=false",
                       "eval.record=false"])
    summary = train(cfg)
    task = run_task(tmp_path)
    metrics = nominal_pitch_flight(load_policy(tmp_path, task), task)
    verdict = beats_table2(metrics)
    assert verdict["all"], (verdict, {k: metrics[k] for k in ("final_error", "t_reach_0_10", "rmse_3d")},
                            summary)


@pytest.mark.slow
def test_fast3d_recipe_reaches_and_holds_random_goals(tmp_path):
    """Stage 3 criterion: >= 90 % of 100 random goals (seed 1000, not a training seed) reached
    and held within 0.10 m over the last second of a 10 s flight, and no crash."""
    from quad_mj.evaluation import goal_reaching
    from quad_mj.rl.checkpoint import load_policy, run_task

    cfg = load_config([f"algo={STAGE3_ALGO}", "task=goal3d", "profile=fast3d", "seed=0",
                       f"out={tmp_path}", "train.max_minutes=30", "train.progress=false",
                       "eval.record=false"])
    train(cfg)
    task = run_task(tmp_path)
    result = goal_reaching(load_policy(tmp_path, task), task, 100, seed=1000)
    assert result["crash_rate"] == 0.0 and result["success_rate"] >= 0.9, \
        {k: v for k, v in result.items() if k != "flights"}
