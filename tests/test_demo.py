"""The README's main job: a short training run, its evaluation, recordings and figures."""

import json

import matplotlib.image as mpimg
import pytest

from quad_mj.cli import demo


def test_demo_writes_run_metrics_recordings_and_figures(tmp_path):
    assert demo.main([f"out={tmp_path}", "minutes=2", "episodes=5"]) == 0
    config = (tmp_path / "ppo_goal3d" / "config.yaml").read_text()
    assert "task: goal3d" in config and "backend: async" in config   # Stage 3 with its fast3d profile
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert len(metrics["episodes"]) == 5 and "rmse_3d" in metrics["aggregate"]
    assert len(list((tmp_path / "eval").glob("*.rrd"))) == 5
    for png in ("training_curves.png", "flight_report/position.png", "flight_report/trajectory.png"):
        image = mpimg.imread(tmp_path / png)
        assert image.std() > 0.01, png   # not blank
    assert (tmp_path / "ppo_goal3d" / "best_policy.pt").is_file()


def test_demo_rejects_an_unknown_task(tmp_path):
    with pytest.raises(ValueError, match="unknown task 'hoover'; known: hover, pitch, goal3d"):
        demo.main([f"out={tmp_path}", "task=hoover"])
