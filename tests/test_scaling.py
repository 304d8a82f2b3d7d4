"""Scaling: collection in worker processes (torch.distributed, multiprocessing) and Hydra sweeps."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torchrl.data import LazyTensorStorage, ReplayBuffer

from quad_mj.rl.agents import make_agent
from quad_mj.rl.collectors import make_collector
from quad_mj.rl.config import load_config, train_task
from quad_mj.rl.train import train
from quad_mj.rl.updates import OffPolicyLearner
from quad_mj.rl.train_env import TrainEnvFactory

TINY = ["env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64",
        "collector.init_random_frames=128", "optim.batch_size=32", "network.hidden_sizes=[16,16]",
        "replay.size=5000", "train.episodes=8", "eval.every_episodes=4", "eval.rollouts=2",
        "eval.record=false", "logger.tensorboard=false", "train.progress=false", "train.max_minutes=null",
        "eval.background=false"]   # the tests count the evaluations: every point, in the trainer's process


def _set_constant_action(actor, value: float) -> None:
    """Make the deterministic actor output ``value`` on every channel, whatever the input."""
    with torch.no_grad():
        for p in actor.parameters():
            p.zero_()
        last_bias = [p for name, p in actor.named_parameters() if name.endswith("bias")][-1]
        last_bias.fill_(math.atanh(value))


def test_distributed_collection_on_localhost_with_two_workers():
    cfg = load_config(TINY + ["collector.backend=distributed", "collector.workers=2", "task=pitch", "algo=td3"])
    task = train_task(cfg)
    agent = make_agent("td3", task.observation_dim, task.action_dim, cfg)
    env_fn = TrainEnvFactory(cfg, task)
    reference = env_fn().reset()["observation"]           # the in-process batch of 4 drones
    collector = make_collector(cfg, env_fn, agent.collector_policy, 64, 128)
    syncs = []
    push = collector.collector.update_policy_weights_
    collector.collector.update_policy_weights_ = lambda *a, **k: (syncs.append(1), push(*a, **k))
    buffer = ReplayBuffer(storage=LazyTensorStorage(5000), batch_size=32)
    batches, losses = [], {}
    try:
        for i, data in enumerate(collector):
            batches.append(data)
            buffer.extend(data.reshape(-1))
            if i == 1:                                    # random phase over: learn, then sync
                learner = OffPolicyLearner(agent, cfg)
                learner.sample_and_update(buffer, 4)
                losses = learner.stats()
                _set_constant_action(agent.actor, 0.9)
            if i == 3:
                break
    finally:
        collector.shutdown()
    # frames: 64 per batch, as [drones, time] like the in-process collector
    assert [d.numel() for d in batches] == [64] * 4
    assert all(d.batch_size == torch.Size([4, 16]) for d in batches)
    # the workers hold drones 0-1 and 2-3 of the same batch: same first episodes as in-process
    torch.testing.assert_close(batches[0]["observation"][:, 0], reference)
    # ... with their own exploration noise streams
    a = batches[0]["action"]
    assert not torch.equal(a[:2], a[2:])
    # updates on the collected data give finite losses
    assert losses and all(math.isfinite(v) for v in losses.values())
    # the new weights reached the workers before the next batch (noise sigma 0.1 around 0.9):
    # pushed before every batch (on one machine the workers' copies also share memory)
    assert len(syncs) == len(batches)
    assert abs(float(batches[2]["action"].mean()) - 0.9) < 0.05
    assert abs(float(batches[1]["action"].mean())) < 0.2   # the random phase, before the sync


def test_training_with_two_worker_processes(tmp_path):
    cfg = load_config(TINY + ["collector.backend=multisync", "collector.workers=2", "task=hover", "algo=sac",
                              "train.episodes=16", f"out={tmp_path / 'run'}"])
    summary = train(cfg)
    assert summary["episodes"] >= 16 and summary["env_steps"] % 64 == 0 and summary["updates"] > 0
    assert summary["last_losses"] and all(math.isfinite(v) for v in summary["last_losses"].values())
    assert (tmp_path / "run" / "eval.csv").read_text().count("\n") >= 1 + 4


def test_training_with_the_async_collector(tmp_path):
    """One worker process collects the next batch while the trainer learns (both cores busy)."""
    cfg = load_config(TINY + ["collector.backend=async", "task=hover", "algo=td3", "train.episodes=16",
                              f"out={tmp_path / 'run'}"])
    summary = train(cfg)
    assert summary["episodes"] >= 16 and summary["env_steps"] % 64 == 0 and summary["updates"] > 0
    assert (tmp_path / "run" / "eval.csv").read_text().count("\n") >= 1 + 4


def test_ray_collection_with_two_workers(tmp_path):
    """collector.backend=ray with ray installed: a local Ray cluster, two remote collectors of two
    drones each, the weights pushed to them before every batch."""
    pytest.importorskip("ray")
    cfg = load_config(TINY + ["collector.backend=ray", "collector.workers=2", "task=pitch", "algo=td3"])
    task = train_task(cfg)
    agent = make_agent("td3", task.observation_dim, task.action_dim, cfg)
    collector = make_collector(cfg, TrainEnvFactory(cfg, task), agent.collector_policy, 64, 128)
    batches = []
    try:
        for i, data in enumerate(collector):
            batches.append(data)
            if i == 1:
                _set_constant_action(agent.actor, 0.9)
            if i == 3:
                break
    finally:
        collector.shutdown()
    assert [d.numel() for d in batches] == [64] * 4
    assert abs(float(batches[3]["action"].mean()) - 0.9) < 0.05       # the new weights reached them
    assert abs(float(batches[1]["action"].mean())) < 0.2              # random phase before the sync
    summary = train(load_config(TINY + ["collector.backend=ray", "collector.workers=2", "task=hover", "algo=td3",
                                        "train.episodes=16", f"out={tmp_path / 'run'}"]))
    assert summary["episodes"] >= 16 and summary["updates"] > 0


def test_backend_errors_are_clear(monkeypatch):
    cfg = load_config(TINY + ["collector.backend=ray"])
    task = train_task(cfg)
    agent = make_agent("td3", task.observation_dim, task.action_dim, cfg)
    monkeypatch.setitem(sys.modules, "ray", None)        # import ray -> ImportError
    with pytest.raises(ImportError, match=r"pip install 'quad_mj\[distributed\]'"):
        make_collector(cfg, TrainEnvFactory(cfg, task), agent.collector_policy, 64, 0)
    odd = load_config(TINY + ["collector.backend=multisync", "collector.workers=3"])
    with pytest.raises(ValueError, match="multiple of collector.workers"):
        make_collector(odd, TrainEnvFactory(odd, task), agent.collector_policy, 64, 0)
    bad = load_config(TINY + ["collector.backend=threads"])
    with pytest.raises(ValueError, match="collector.backend must be one of"):
        make_collector(bad, TrainEnvFactory(bad, task), agent.collector_policy, 64, 0)


def test_two_seed_local_multirun_is_plotted_together(tmp_path):
    from quad_mj.viz.plots import find_runs, load_run, plot_training

    sweep = tmp_path / "sweeps" / "two_seeds"
    args = [sys.executable, "-m", "quad_mj.cli", "sweep", "seed=0,1", "algo=td3", "task=hover",
            f"hydra.sweep.dir={sweep}", *TINY]
    out = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    runs = find_runs([sweep])
    assert [r.name for r in runs] == ["0_td3_hover_s0", "1_td3_hover_s1"]
    loaded = [load_run(r) for r in runs]
    assert sorted(r["seed"] for r in loaded) == [0, 1]
    assert all(r["train"]["episodes"].size and r["eval"]["episodes"].size for r in loaded)
    assert all(Path(r["config"]["out"]) == run for r, run in zip(loaded, runs))
    png = plot_training([sweep], tmp_path / "sweep.png")
    import matplotlib.image as mpimg
    img = mpimg.imread(png)[..., :3]
    assert img.shape[0] > 100 and float(img.std()) > 0.05
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
