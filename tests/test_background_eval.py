"""eval.background: the evaluations fly in a worker process while training goes on. Training is
the same to the bit, each logged evaluation is of the weights taken at its row's decision, and the
best policy is the weights that evaluation flew."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from quad_mj.envs.core import privileged_dim
from quad_mj.rl import checkpoint as ckpt
from quad_mj.rl.agents import make_agent
from quad_mj.rl.config import load_config, train_task
from quad_mj.rl.evaluate import evaluate_agent
from quad_mj.rl.train import train

TINY = ["algo=ddpg", "task=hover", "env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64",
        "collector.init_random_frames=128", "optim.batch_size=32", "optim.utd_ratio=0.25",
        "network.hidden_sizes=[16,16]", "replay.size=5000", "eval.every_episodes=16", "eval.rollouts=2",
        "eval.record=false", "logger.tensorboard=false", "train.progress=false", "train.max_minutes=null",
        "train.episodes=2000", "train.quiet=true", "train.threads=1"]
# profile=fast (the default) evaluates DDPG, TD3 and SAC in the worker: each run below says which it wants


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("background")
    train(load_config(TINY + ["eval.background=false", f"out={root / 'inline'}"]))
    summary = train(load_config(TINY + ["eval.background=true", f"out={root / 'background'}"]))
    assert summary["background_evals"] >= 2          # the worker flew some, past its start-up
    return root / "inline", root / "background"


def test_training_is_the_same_to_the_bit(runs):
    inline, background = runs
    a, b = _rows(inline / "train.csv"), _rows(background / "train.csv")
    assert [(r["env_steps"], r["train_return"]) for r in a] == [(r["env_steps"], r["train_return"]) for r in b]
    la = ckpt.safe_torch_load(inline / "checkpoint.pt")["loss"]
    lb = ckpt.safe_torch_load(background / "checkpoint.pt")["loss"]
    assert la.keys() == lb.keys() and all(torch.equal(la[k], lb[k]) for k in la)


def test_each_background_row_is_the_inline_evaluation_at_the_same_decision(runs):
    """The worker flew the weights taken at its row's decision: the trainer's own evaluation at
    that decision returned the same numbers."""
    inline, background = runs
    by_steps = {r["env_steps"]: r for r in _rows(inline / "eval.csv")}
    rows = _rows(background / "eval.csv")
    assert len(rows) >= 2
    matched = [r for r in rows if r["env_steps"] in by_steps]
    assert len(matched) >= 2        # every point the worker took is an evaluation point of the inline run
    for r in matched:
        for key in ("eval_return_mean", "eval_final_error_mean", "eval_success_rate", "eval_crash_rate"):
            assert float(r[key]) == pytest.approx(float(by_steps[r["env_steps"]][key]), rel=1e-6, abs=1e-9), key
    # points skipped while the worker flew: fewer rows than the inline run's
    assert len(rows) <= len(by_steps)


def test_best_policy_is_the_weights_its_evaluation_flew(runs):
    _, background = runs
    best = ckpt.safe_torch_load(background / "best_policy.pt")
    cfg = load_config(TINY + [f"out={background}"])
    task = train_task(cfg)
    agent = make_agent("ddpg", task.observation_dim, task.action_dim, cfg,
                       state_dim=privileged_dim(task, False))
    agent.actor.load_state_dict(best["actor"])
    again = evaluate_agent(agent, task, cfg, None, 0)
    for key in ("eval_return_mean", "eval_final_error_mean"):
        assert again[key] == pytest.approx(best["evaluation"][key], rel=1e-6), key
    row = next(r for r in _rows(background / "eval.csv") if int(r["env_steps"]) == best["counters"]["env_steps"])
    assert float(row["eval_return_mean"]) == pytest.approx(best["evaluation"]["eval_return_mean"], rel=1e-9)
    assert np.isfinite(best["counters"]["wall_time"])


def test_a_failing_worker_raises_its_traceback_in_the_trainer(tmp_path):
    from quad_mj.rl.eval_worker import BackgroundEvaluator

    cfg = load_config(TINY + [f"out={tmp_path / 'run'}"])
    worker = BackgroundEvaluator(cfg, tmp_path)
    try:
        wrong = torch.nn.Linear(3, 2)                      # not the run's actor: its weights cannot load
        worker.submit(wrong, {"episodes": 8, "env_steps": 64, "updates": 4})
        with pytest.raises(RuntimeError, match=r"evaluation worker \(eval.background=true\) failed:(.|\n)*state_dict"):
            worker.poll(timeout=None)
    finally:
        worker.close()
