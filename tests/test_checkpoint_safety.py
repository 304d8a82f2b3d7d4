"""Checkpoints cannot run code: a tampered .pt file is refused by every command that reads one
(eval, export, init_from, resume) with a one-line error naming it, and nothing in it runs."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch

from quad_mj.cli import main as cli_main
from quad_mj.rl import checkpoint as ckpt
from quad_mj.rl.config import load_config
from quad_mj.rl.train import train

TINY = ["algo=td3", "task=hover", "env.num_envs=4", "env.horizon=0.25", "collector.frames_per_batch=64",
        "collector.init_random_frames=128", "optim.batch_size=32", "optim.utd_ratio=0.25",
        "network.hidden_sizes=[16,16]", "replay.size=5000", "eval.every_episodes=8", "eval.rollouts=2",
        "eval.record=false", "logger.tensorboard=false", "train.progress=false", "train.max_minutes=null",
        "train.episodes=16", "train.quiet=true"]


class _Payload:
    """Unpickling it would run ``os.system``: the file it is in must never be loaded."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("safe") / "run"
    train(load_config(TINY + [f"out={out}"]))
    return out


def _tamper(run_dir, tmp_path, names=(ckpt.CHECKPOINT, ckpt.BEST_POLICY)):
    """A copy of ``run_dir`` whose .pt files are pickles that write ``marker`` when loaded."""
    bad = tmp_path / "tampered"
    shutil.copytree(run_dir, bad)
    marker = tmp_path / "it_ran"
    for name in names:
        torch.save({"format": ckpt.FORMAT_VERSION, "config": {}, "loss": _Payload(marker)}, bad / name)
    return bad, marker


def test_a_clean_checkpoint_holds_only_tensors_and_plain_values(run):
    for name in (ckpt.CHECKPOINT, ckpt.BEST_POLICY):
        assert torch.serialization.get_unsafe_globals_in_checkpoint(run / name) == []
        assert ckpt.safe_torch_load(run / name)["format"] == ckpt.FORMAT_VERSION


@pytest.mark.parametrize("command", ["eval", "export", "init_from", "resume"])
def test_a_tampered_checkpoint_is_refused_and_runs_nothing(run, tmp_path, capsys, command):
    bad, marker = _tamper(run, tmp_path)
    argv = {"eval": ["eval", f"checkpoint={bad}", "episodes=1", f"out={tmp_path / 'e'}", "record=false"],
            "export": ["export", f"checkpoint={bad}", "format=c", f"out={tmp_path / 'p.c'}"],
            "init_from": ["train", *TINY, f"init_from={bad}", f"out={tmp_path / 'warm'}"],
            "resume": ["train", *TINY, f"out={bad}", "resume=true"]}[command]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert not marker.exists(), "the tampered file ran"
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "refused" in err and str(bad) in err and "posix.system" in err


def test_a_format_1_checkpoint_loads_through_the_safe_path(run, tmp_path):
    """quad_mj 0.1 saved the numpy RNG state as an array and the replay buffer as a TensorDict:
    those types, and no others, are allowed for such a file, and it resumes."""
    import numpy as np
    from tensordict import TensorDict

    old = tmp_path / "old"
    shutil.copytree(run, old)
    saved = ckpt.safe_torch_load(old / ckpt.CHECKPOINT)
    name, keys, *rest = saved["rng"]["numpy"]
    saved["rng"]["numpy"] = (name, np.asarray(keys, dtype=np.uint32), *rest)
    data = saved["buffer"]["data"]
    saved["buffer"] = {"data": TensorDict(data, batch_size=[saved["buffer"]["size"]]),
                       "writer": saved["buffer"]["writer"]}
    saved["format"] = 1
    torch.save(saved, old / ckpt.CHECKPOINT)            # as 0.1 wrote it: numpy and TensorDict pickled
    assert set(torch.serialization.get_unsafe_globals_in_checkpoint(old / ckpt.CHECKPOINT)) >= {
        "numpy.ndarray", "tensordict._td.TensorDict"}
    loaded = ckpt.safe_torch_load(old / ckpt.CHECKPOINT)
    assert loaded["format"] == 1 and len(loaded["buffer"]["data"]) == saved["buffer"]["data"].batch_size[0]
    summary = train(load_config(TINY + [f"out={old}", "resume=true", "train.episodes=24"]))
    assert summary["episodes"] >= 24


def test_a_truncated_checkpoint_says_so(run, tmp_path):
    bad = tmp_path / "cut.pt"
    bad.write_bytes((run / ckpt.CHECKPOINT).read_bytes()[:1000])
    with pytest.raises(ValueError, match="corrupt or truncated"):
        ckpt.safe_torch_load(bad)


def test_a_checkpoint_whose_observation_layout_differs_is_refused_naming_the_fields(tmp_path):
    """Four rotor speeds and one earlier action are both four numbers: the size alone cannot tell them apart."""
    from quad_mj.rl.checkpoint import load_actor, run_task
    run = Path(__file__).parent / "data" / "crazyflie_policy"
    task = run_task(run)
    load_actor(run, task)                                   # its own layout loads
    assert task.rotor_speed_observation and task.action_history == 0
    other = task.with_options(rotor_speed_observation=False, action_history=1)
    assert other.observation_dim == task.observation_dim
    with pytest.raises(ValueError, match=r"rotor_speed \(4\).*action_history \(4\)"):
        load_actor(run, other)
