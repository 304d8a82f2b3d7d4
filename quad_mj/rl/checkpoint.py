"""Checkpoints: atomic writes, clear errors, resume, warm starts and policy loading.

Run directory layout::

    RUN_DIR/config.yaml           the resolved config of the run
    RUN_DIR/checkpoint.pt         the last checkpoint (everything needed to resume)
    RUN_DIR/best_policy.pt        the actor of the best evaluation so far, with its metadata
    RUN_DIR/train.csv, eval.csv   progress logs; tb/ TensorBoard; flights/ eval recordings

Every file is written to a temporary name in the same directory, flushed to disk and then
renamed over the old one (``os.replace`` is atomic on POSIX), so a run killed at any moment
(SIGKILL included) leaves the previous complete checkpoint in place.
"""

from __future__ import annotations

import io
import os
import random
import tempfile
from pathlib import Path

import numpy as np
import torch

FORMAT_VERSION = 1
CHECKPOINT = "checkpoint.pt"
BEST_POLICY = "best_policy.pt"
MUST_MATCH = ("algo.name", "task", "network.hidden_sizes", "network.activation",
              "env.rotor_speed_observation", "env.action_repeat", "network.action_limit",
              "env.position_error_clip")
DEFAULTS = {"env.action_repeat": 1, "network.action_limit": None, "env.position_error_clip": None}
"""Values of keys that configs written before the key existed imply."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_torch_save(obj, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def safe_torch_load(path: Path) -> dict:
    """torch.load with the errors a user can act on."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated zip, random bytes, pickle errors
        raise ValueError(f"checkpoint {path} is corrupt or truncated ({type(err).__name__}: {err}); "
                         "delete it to start over, or restore it from a copy") from err
    if not isinstance(obj, dict) or obj.get("format") != FORMAT_VERSION:
        raise ValueError(f"{path} is not a quad_mj checkpoint of format {FORMAT_VERSION}")
    return obj


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def _get(cfg: dict, dotted: str):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return DEFAULTS.get(dotted)
        node = node[part]
    return node


def check_compatible(saved_cfg: dict, cfg: dict, path: Path, keys=MUST_MATCH) -> None:
    """Raise ValueError naming every field where a checkpoint's config differs from ``cfg``."""
    diffs = [f"{k}: checkpoint has {_get(saved_cfg, k)!r}, this run has {_get(cfg, k)!r}"
             for k in keys if _get(saved_cfg, k) != _get(cfg, k)]
    if diffs:
        raise ValueError(f"checkpoint {path} does not match this run's config:\n  " + "\n  ".join(diffs)
                         + "\nresume with the run's own config, or start a new run (another out=)")


# ---- replay buffer ---------------------------------------------------------------------------

def buffer_state(buffer) -> dict | None:
    if buffer is None or len(buffer) == 0:
        return None
    n = len(buffer)
    return {"data": buffer.storage[:n].clone(), "writer": buffer.writer.state_dict()}


def load_buffer_state(buffer, state: dict | None) -> None:
    if buffer is None or state is None:
        return
    buffer.extend(state["data"])
    buffer.writer.load_state_dict(state["writer"])


# ---- policies for evaluation -----------------------------------------------------------------

def run_config(run_dir: str | Path) -> dict:
    import yaml
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a quad_mj run directory (no config.yaml)")
    return yaml.safe_load(path.read_text())


def run_task(run_dir: str | Path, task_name: str | None = None):
    """The task a run trained on, with its options (rotor-speed observation, action repeat,
    reward variants); ``task_name`` evaluates the run on another task with the same options."""
    from omegaconf import OmegaConf

    from quad_mj.rl.train import train_task
    cfg = OmegaConf.create(run_config(run_dir))
    if task_name:
        cfg.task = task_name
    return train_task(cfg)


def load_policy(run_dir: str | Path, task=None):
    """The best-eval actor of a run as a numpy policy (N, obs) -> (N, k), deterministic."""
    from omegaconf import OmegaConf
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from quad_mj.rl.agents import make_deterministic_actor, make_stochastic_actor

    run_dir = Path(run_dir)
    path = run_dir / BEST_POLICY
    if not path.is_file():
        path = run_dir / CHECKPOINT
    saved = safe_torch_load(path)
    cfg = OmegaConf.create(saved["config"])
    obs_dim, action_dim = saved["obs_dim"], saved["action_dim"]
    if task is not None and (task.observation_dim != obs_dim or task.action_dim != action_dim):
        raise ValueError(f"run {run_dir} was trained with obs/action dims ({obs_dim}, {action_dim}); "
                         f"task {task.name!r} has ({task.observation_dim}, {task.action_dim})")
    make = make_stochastic_actor if cfg.algo.name in ("sac", "ppo") else make_deterministic_actor
    actor = make(obs_dim, action_dim, cfg)
    actor.load_state_dict(saved["actor"])
    actor.eval()

    def policy(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)},
                            batch_size=[obs.shape[0]])
            return actor(td)["action"].numpy().astype(np.float64)
    return policy
