"""The matrix tools: a cell's held-out criterion (benchmarks/matrix_cell.py) and the report."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path


from quad_mj.rl.config import load_config
from quad_mj.rl.train import train

ROOT = Path(__file__).resolve().parents[1]
TINY = ["env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64", "collector.init_random_frames=128",
        "optim.batch_size=32", "network.hidden_sizes=[16,16]", "replay.size=5000", "eval.every_episodes=8",
        "eval.rollouts=2", "eval.record=false", "logger.tensorboard=false", "train.progress=false",
        "train.max_minutes=null", "train.stop_on_success=false", "train.episodes=8", "train.quiet=true"]


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_cells_are_checked_on_held_out_seeds_and_reported(tmp_path):
    cell, report = load("matrix_cell"), load("matrix_report")
    for task in ("hover", "pitch", "goal3d"):
        run = tmp_path / "matrix" / task / "td3_s0"
        train(load_config(TINY + ["algo=td3", f"task={task}", f"out={run}"]))
        out = cell.check(run)
        saved = json.loads((run / "criterion.json").read_text())
        assert saved == json.loads(json.dumps(out))
        assert saved["stage"] == {"hover": 1, "pitch": 2, "goal3d": 3}[task]
        assert saved["met"] is False and saved["time_to_criterion_s"] is None   # 8 episodes of training
        assert saved["load_average"] is not None
    cells = report.collect(tmp_path / "matrix")
    text = report.table(cells)
    assert text.count("0/1") == 3 and "not run" in text
    docs = tmp_path / "results.md"
    docs.write_text("intro\n<!-- matrix:start -->\nold\n<!-- matrix:end -->\nrest\n")
    report.write_docs(docs, text)
    assert "old" not in docs.read_text() and "0/1" in docs.read_text() and docs.read_text().endswith("rest\n")
    paths = report.heatmaps(cells, tmp_path / "img")
    assert all(p.stat().st_size > 10_000 for p in paths)
